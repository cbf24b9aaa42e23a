"""A third-party CANopen master drives the emulated CiA 402 drives: canopen's own CiA 402 node class
(``canopen.profiles.p402.BaseNode402``), written as its users write it (our EDS, ``network.connect``),
takes an axis to OPERATION ENABLED, sets a target velocity and reads it back from the TPDO, then a fault
and a fault reset, on python-can's virtual bus with the emulator in a thread (across processes, the robot's
own master drives them: test_cia402_two_process.py).

On a bus that hands a node its own frames back (python-can's udp_multicast: the kernel loops multicast back
to the sender), canopen's RPDO map would receive its own RPDO, take the interval between two of them for a
transmission period, call itself periodic, and BaseNode402 would then stop sending the controlword on a
change; a user there unsubscribes the master's own RPDOs after ``setup_402_state_machine()``
(docs/deploy.md)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator.cia402 import Cia402Emulator
from hil_sim.emulator.emulator_config import EmulatorConfig
from link.bus import open_bus
from link.cia402 import Cia402Setup, default_eds

TARGET = 4096  # increments/s: half a motor revolution per second at 8192 per revolution


def _until(what: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if what():
            return True
        time.sleep(0.01)
    return what()


def _tolerant(node: BaseNode402) -> BaseNode402:
    """canopen's time-outs, as a user on a loaded machine sets them (its defaults are 0.2 to 0.8 s)."""
    node.TIMEOUT_SWITCH_STATE_FINAL = 10.0
    node.TIMEOUT_SWITCH_STATE_SINGLE = 3.0
    node.TIMEOUT_CHECK_TPDO = 2.0
    node.TIMEOUT_SWITCH_OP_MODE = 3.0
    node.TIMEOUT_RESET_FAULT = 1.0
    node.sdo.RESPONSE_TIMEOUT = 3.0
    return node


def _enable_and_spin(network: canopen.Network, node: BaseNode402) -> None:
    """What a canopen user writes to run a 402 axis in profile velocity mode."""
    node.nmt.state = "PRE-OPERATIONAL"
    node.setup_402_state_machine()  # reads the PDO mapping by SDO
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.01)
    node.op_mode = "PROFILED VELOCITY"
    assert node.op_mode == "PROFILED VELOCITY"
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    node.rpdo_pointers[0x60FF].raw = TARGET
    node.rpdo_pointers[0x60FF].pdo_parent.transmit()
    # The velocity actual from TPDO2, once the lag (10 ms) and the acceleration limit have settled.
    assert _until(lambda: node.tpdo_values.get(0x606C) == TARGET), node.tpdo_values


def _emcy_seen(node: BaseNode402, code: int) -> bool:
    """An EMCY of ``code`` is in canopen's log (``emcy.wait`` sees only those arriving after it is called,
    and the drive may answer first)."""
    return any(e.code == code for e in node.emcy.log)


def _reset(node: BaseNode402) -> None:
    node.reset_from_fault()
    assert node.state == "OPERATION ENABLED" and not node.is_faulted()


@pytest.fixture
def drives_in_a_thread() -> Iterator[tuple[str, Cia402Emulator]]:
    channel = f"cia402-canopen-{time.monotonic_ns()}"
    bus = open_bus(f"virtual:{channel}")
    emu = Cia402Emulator(bus, EmulatorConfig(), Cia402Setup(), RobotConfig(), 1)
    stop = threading.Event()
    thread = threading.Thread(target=emu.run_realtime, args=(stop,), name="cia402-emulator")
    thread.start()
    try:
        yield channel, emu
    finally:
        stop.set()
        thread.join(timeout=10.0)
        bus.shutdown()


def test_basenode402_on_the_virtual_bus_enables_spins_faults_and_resets(
        drives_in_a_thread: tuple[str, Cia402Emulator]) -> None:
    channel, emu = drives_in_a_thread
    network = canopen.Network()
    node = _tolerant(BaseNode402(1, default_eds()))
    network.add_node(node)
    network.connect(interface="virtual", channel=channel)
    try:
        assert node.sdo[0x1008].raw == "difftrack emulated CiA 402 drive"  # a segmented upload
        _enable_and_spin(network, node)
        emu.call_soon(lambda e: e.raise_fault(0, 0x2310))
        assert _until(lambda: _emcy_seen(node, 0x2310)) and _until(lambda: node.is_faulted())
        assert node.sdo[0x603F].raw == 0x2310
        _reset(node)
        assert node.emcy.active == []  # the drive sent the error reset EMCY
    finally:
        network.sync.stop()
        network.disconnect()
