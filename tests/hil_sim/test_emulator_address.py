"""The emulator's 0.6 discovery and addressing (Address, 0x06) and its broadcast id, as ODrive's DBC says.

ODrive's 0.6.10 DBC describes Address: a frame on the drive's own node id or
on 0x3F reaches it; an RTR (or empty) frame asks for its node id and serial
number; a data frame with its serial number (or 0, a wildcard) gives it the
node id; a drive already on that node id with another serial number goes
unaddressed (0x3F) and answers Address only, after a random delay. Lockstep
on a virtual bus; the host's frames are written the way ODrive's
``can_enumerate.py`` writes them.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import can
import pytest

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import EmulatorConfig, EmulatorNode
from hil_sim.emulator.odrive.telemetry import ADDRESS_JITTER_S
from link.drives_config import DrivesConfig
from link.odrive import AxisState, get_codec

BROADCAST, ADDRESS, HEARTBEAT, REBOOT, CLEAR_ERRORS, ESTOP = 0x3F, 0x06, 0x01, 0x16, 0x18, 0x02
SERIALS = (0xD1F700000001, 0xD1F700000002)  # the default [emulator] serial_numbers


class Bench:
    def __init__(self, **emu: object) -> None:
        channel = uuid.uuid4().hex
        self.emu_bus = can.Bus(interface="virtual", channel=channel)
        self.bus = can.Bus(interface="virtual", channel=channel)
        cfg = EmulatorConfig(closed_loop_entry_delay_s=0.0, **emu)  # type: ignore[arg-type]
        self.node = EmulatorNode(self.emu_bus, cfg, DrivesConfig(), RobotConfig(), 1)
        self.t = 0.0

    def close(self) -> None:
        self.emu_bus.shutdown()
        self.bus.shutdown()

    def step(self, dt: float, *frames: can.Message) -> list[can.Message]:
        for m in frames:
            self.bus.send(m)
        self.t += dt
        self.node.advance(self.t)
        out = []
        while (m := self.bus.recv(timeout=0)) is not None:
            out.append(m)
        return out


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = Bench()
    yield b
    b.close()


def _discover() -> can.Message:
    return can.Message(arbitration_id=BROADCAST << 5 | ADDRESS, is_extended_id=False, is_remote_frame=True)


def _assign(serial: int, node_id: int) -> can.Message:
    # can_enumerate.py: node id, then the serial number's 6 bytes little-endian (7 bytes, no connection id)
    return can.Message(arbitration_id=BROADCAST << 5 | ADDRESS, is_extended_id=False,
                       data=bytes([node_id]) + serial.to_bytes(6, "little"))


def _addresses(frames: list[can.Message]) -> set[tuple[int, int, int]]:
    """(arbitration node id, node id, serial) of every Address answer."""
    return {(m.arbitration_id >> 5, m.data[0], int.from_bytes(m.data[1:7], "little"))
            for m in frames if m.arbitration_id & 0x1F == ADDRESS and not m.is_remote_frame}


def test_discovery_on_the_broadcast_id_is_answered_by_both_drives_with_node_id_and_serial(bench: Bench) -> None:
    got = bench.step(0.05, _discover())
    assert _addresses(got) == {(0, 0, SERIALS[0]), (1, 1, SERIALS[1])}
    # an RTR on one drive's own id: that drive only
    one = can.Message(arbitration_id=1 << 5 | ADDRESS, is_extended_id=False, is_remote_frame=True)
    assert _addresses(bench.step(0.05, one)) == {(1, 1, SERIALS[1])}


def test_address_with_a_serial_moves_that_drive_and_unaddresses_the_one_on_that_id(bench: Bench) -> None:
    # Give the right drive node 0 (the left's): the right takes it, the left goes unaddressed (0x3F)
    # and stops sending its own frames.
    bench.step(0.05, _assign(SERIALS[1], 0))
    assert bench.node.node_ids == [BROADCAST, 0]
    later = bench.step(0.3)
    heartbeats = {m.arbitration_id >> 5 for m in later if m.arbitration_id & 0x1F == HEARTBEAT}
    assert heartbeats == {0}
    # discovery: the addressed one at once, the unaddressed one within the random delay
    got = bench.step(ADDRESS_JITTER_S + 0.01, _discover())
    assert _addresses(got) == {(0, 0, SERIALS[1]), (BROADCAST, BROADCAST, SERIALS[0])}
    # the unaddressed drive answers nothing else (a request on the broadcast id)
    req = get_codec().request(BROADCAST, "Get_Encoder_Estimates")
    assert {m.arbitration_id >> 5 for m in bench.step(0.05, req) if m.arbitration_id & 0x1F == 0x09} == {0}
    # and takes a node id again by its serial number
    bench.step(0.05, _assign(SERIALS[0], 5))
    assert bench.node.node_ids == [5, 0]


def test_address_with_serial_zero_is_a_wildcard_and_a_mismatch_elsewhere_is_ignored(bench: Bench) -> None:
    to_left = can.Message(arbitration_id=0 << 5 | ADDRESS, is_extended_id=False,
                          data=bytes([7]) + bytes(6))  # on the left's own id: only it hears it
    bench.step(0.05, to_left)
    assert bench.node.node_ids == [7, 1]
    bench.step(0.05, _assign(0x123456, 9))  # nobody's serial, nobody on node 9
    assert bench.node.node_ids == [7, 1]


def test_reboot_clear_errors_and_estop_on_the_broadcast_id_reach_every_drive(bench: Bench) -> None:
    codec = get_codec()
    bench.step(0.05, codec.set_axis_state(0, AxisState.CLOSED_LOOP_CONTROL),
               codec.set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL))
    assert all(d.armed for d in bench.node.drives)
    bench.step(0.05, can.Message(arbitration_id=BROADCAST << 5 | ESTOP, is_extended_id=False))
    assert [d.armed for d in bench.node.drives] == [False, False]
    assert all(d.axis_error == 0x02000000 for d in bench.node.drives)  # ESTOP_REQUESTED
    bench.step(0.05, can.Message(arbitration_id=BROADCAST << 5 | CLEAR_ERRORS, data=b"\x00", is_extended_id=False))
    assert all(d.axis_error == 0 for d in bench.node.drives)
    bench.step(0.05, can.Message(arbitration_id=BROADCAST << 5 | REBOOT, data=b"\x00", is_extended_id=False))
    assert bench.node.stats.reboots == [1, 1]


def test_the_0_5_6_profile_has_no_address_and_no_broadcast() -> None:
    channel = uuid.uuid4().hex
    emu_bus = can.Bus(interface="virtual", channel=channel)
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        node = EmulatorNode(emu_bus, EmulatorConfig(), DrivesConfig(profile="odrive-0.5.6"), RobotConfig(), 1)
        bus.send(_discover())
        bus.send(can.Message(arbitration_id=BROADCAST << 5 | ESTOP, is_extended_id=False))
        node.advance(0.05)
        got = []
        while (m := bus.recv(timeout=0)) is not None:
            got.append(m)
        assert not _addresses(got)
        assert all(d.axis_error == 0 for d in node.drives)  # 0x3F is nobody's node id here
    finally:
        emu_bus.shutdown()
        bus.shutdown()
