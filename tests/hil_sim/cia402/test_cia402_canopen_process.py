"""canopen's own CiA 402 node class against ``difftrack emulator --drives cia402`` in its own process, on the
interface-local udp bus on a port of this test's own: the recipe a canopen user writes for a 402 axis with a
comms watchdog (RPDO1 sent periodically by canopen, its deadline monitored by the drive), no project code on
the master's side but the EDS's path and the bus's multicast group.

BaseNode402 waits for the heartbeat, reads the PDO mapping by SDO, takes the axis to OPERATION ENABLED in
profile velocity mode, sets a target velocity and reads it back from TPDO2; then the master's RPDO1 stops,
the drive's deadline lapses (a fault with EMCY 0x8250, CiA 301's "RPDO timeout"), and ``reset_from_fault``
brings it back. With RPDO1 periodic, canopen ignores its own RPDO that udp loops back to the sender (it is
transmitting it), so no unsubscribing is needed (test_cia402_canopen_client.py, the on-change recipe).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402

from link.bus import UDP_GROUP
from link.cia402 import default_eds

pytestmark = pytest.mark.wall

TARGET = 4096  # increments/s: half a motor revolution per second at the EDS's 8192 per revolution
DEADLINE_MS = 100  # RPDO1's deadline (0x1400 sub 5): five of the master's 20 ms periods


def _until(what: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if what():
            return True
        time.sleep(0.01)
    return what()


@pytest.fixture
def emulator(free_udp_port: int) -> Iterator[int]:
    proc = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "emulator", "--drives", "cia402",
                             "--bus", f"udp:{free_udp_port}", "--duration", "120"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield free_udp_port
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert "serving two emulated CiA 402 drives" in err, err


def _node() -> BaseNode402:
    node = BaseNode402(1, default_eds())
    # canopen's time-outs widened for a loaded two-core machine (its defaults are 0.2 to 0.8 s)
    node.TIMEOUT_SWITCH_STATE_FINAL = 10.0
    node.TIMEOUT_SWITCH_STATE_SINGLE = 3.0
    node.TIMEOUT_CHECK_TPDO = 2.0
    node.TIMEOUT_SWITCH_OP_MODE = 3.0
    node.TIMEOUT_RESET_FAULT = 1.0
    node.sdo.RESPONSE_TIMEOUT = 3.0
    return node


def test_basenode402_drives_the_emulator_process_trips_its_rpdo_deadline_and_resets(emulator: int) -> None:
    network = canopen.Network()
    node = network.add_node(_node())
    assert isinstance(node, BaseNode402)
    network.connect(interface="udp_multicast", channel=UDP_GROUP, port=emulator)
    try:
        node.nmt.wait_for_heartbeat(60.0)  # the emulator's process may still be starting
        assert node.sdo[0x1008].raw == "difftrack emulated CiA 402 drive"
        node.nmt.state = "PRE-OPERATIONAL"
        node.setup_402_state_machine()
        node.sdo[0x1400][5].raw = DEADLINE_MS
        rpdo = node.rpdo_pointers[0x6040].pdo_parent
        assert rpdo is not None and 0x60FF in node.rpdo_pointers  # controlword and target velocity: RPDO1
        rpdo.start(0.02)
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.01)
        node.op_mode = "PROFILED VELOCITY"
        node.state = "OPERATION ENABLED"
        assert (node.op_mode, node.state) == ("PROFILED VELOCITY", "OPERATION ENABLED")
        node.rpdo_pointers[0x60FF].raw = TARGET
        assert _until(lambda: node.tpdo_values.get(0x606C) == TARGET), node.tpdo_values

        rpdo.stop()  # the master falls silent; SYNC goes on
        assert _until(lambda: node.is_faulted())
        assert _until(lambda: any(e.code == 0x8250 for e in node.emcy.log)), node.emcy.log
        assert node.sdo[0x603F].raw == 0x8250

        node.rpdo_pointers[0x60FF].raw = 0
        rpdo.start(0.02)
        node.reset_from_fault()
        assert node.state == "OPERATION ENABLED" and not node.is_faulted()
        assert node.emcy.active == []  # the drive sent the error reset EMCY
    finally:
        network.sync.stop()
        network.disconnect()
