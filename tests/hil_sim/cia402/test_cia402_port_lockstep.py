"""The robot's CiA 402 port against the emulated drives in lockstep: bring-up, arming, the failsafe
inputs each fault gives, malformed frames, repeatability."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from cia402_rig import Rig, T

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE
from firmware_model.supervisor import DriveAction
from hil_sim.emulator.fault_config import FaultConfig
from link.cia402 import profile as p
from link.cia402.axis import Cia402Fault
from link.cia402.profile import NmtState, State402

A = DriveAction


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    r = Rig(tmp_path)
    yield r
    r.close()


def test_bringup_ends_within_the_first_cycle_at_time_zero(rig: Rig) -> None:
    fb = rig.cycle()
    assert [a.bringup.state for a in rig.port.drives.axes] == ["done", "done"]
    for node in rig.emu.nodes:
        s = node.store
        assert node.nmt == NmtState.OPERATIONAL
        assert (s.get(p.MODES_OF_OPERATION), s.get(p.PRODUCER_HEARTBEAT_TIME), s.get(p.RPDO1_COMM, 5)) == (3, 100, 250)
        assert s.get(p.TPDO1_MAPPING, 0) == 3 and s.get(p.TPDO2_MAPPING, 1) == 0x6064_0020
    # The first SYNC was answered inside the same cycle: a statusword and an encoder sample at t = 0.
    assert all(f.encoder_time_s == 0.0 and f.axis_state == AXIS_STATE_IDLE for f in fb)


def test_disarmed_drives_wait_in_ready_to_switch_on(rig: Rig) -> None:
    rig.run(3)
    assert [n.drive.state for n in rig.emu.nodes] == [State402.READY_TO_SWITCH_ON] * 2


def test_arming_is_confirmed_by_the_next_cycles_statusword_and_the_wheels_follow(rig: Rig) -> None:
    rig.cycle()
    rig.cycle(A.REQUEST_ARM, (0.0, 0.0))  # t = 0.05: RPDO controlword 0x000F
    fb = rig.cycle(A.STREAM, (2.0, 2.0))  # t = 0.10: OPERATION ENABLED after the 20 ms entry delay
    assert all(f.closed_loop_confirmed and f.axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL for f in fb)
    assert all(f.arm_request_time_s == 0.05 for f in fb)
    fb = rig.run(10, A.STREAM, (2.0, 2.0))
    # 2 rad/s held for 0.5 s after the lag (tau 10 ms) and acceleration limit: the encoder says so.
    assert all(f.wheel_speed_radps == pytest.approx(2.0, abs=2e-3) for f in fb)
    assert all(f.encoder_time_s == pytest.approx(rig.t - T) for f in fb)


def test_an_emcy_fault_is_the_drive_error_and_a_fault_reset_clears_it(rig: Rig) -> None:
    rig.armed(1.0)
    rig.emu.raise_fault(0, 0x2310)
    fb = rig.cycle(A.STREAM, (1.0, 1.0))
    assert fb[0].axis_error == 0x2310 and fb[0].axis_state == AXIS_STATE_IDLE and fb[1].axis_error == 0
    assert rig.port.drives.faults(rig.t)[0] == Cia402Fault.DRIVE_ERROR | Cia402Fault.NOT_ENABLED
    rig.cycle(A.DISARM)
    rig.cycle(A.CLEAR_ERRORS)
    fb = rig.run(2)
    assert fb[0].axis_error == 0 and rig.emu.nodes[0].drive.state is State402.READY_TO_SWITCH_ON


def test_an_injected_persistent_fault_survives_a_reset_until_its_window_ends(tmp_path: Path) -> None:
    r = Rig(tmp_path, faults=FaultConfig(error_raise_start_s=0.5, error_raise_duration_s=1.0))
    try:
        r.armed(1.0)
        r.run(6, A.STREAM, (1.0, 1.0))  # past 0.5 s
        assert r.cycle(A.DISARM)[0].axis_error == 0x2310  # [faults] error_raise_bits 0: the default code
        r.cycle(A.CLEAR_ERRORS)
        assert r.run(2)[0].axis_error == 0x2310  # the cause persists
        r.run(int(1.0 / T))  # past 1.5 s
        r.cycle(A.CLEAR_ERRORS)
        assert r.run(2)[0].axis_error == 0
    finally:
        r.close()


def test_estop_is_the_quick_stop(rig: Rig) -> None:
    # 12 rad/s = 1.91 motor turns/s: braking at 20 turns/s^2 takes 95 ms, more than a cycle.
    rig.armed(12.0)
    rig.run(6, A.STREAM, (12.0, 12.0))
    rig.cycle(A.ESTOP)  # RPDO controlword 0x0002, handled at this cycle's time
    fb = rig.cycle()
    assert rig.port.drives.left.view.state is State402.QUICK_STOP_ACTIVE and fb[0].axis_state == AXIS_STATE_IDLE
    assert 0.0 < fb[0].wheel_speed_radps < 12.0
    fb = rig.run(10)
    # Braked at the acceleration limit, then SWITCH ON DISABLED (quick stop option code 2).
    assert [n.drive.state for n in rig.emu.nodes] == [State402.SWITCH_ON_DISABLED] * 2
    assert all(abs(f.wheel_speed_radps) < 1e-2 and f.axis_state == AXIS_STATE_IDLE for f in fb)


def test_heartbeat_loss_ages_the_heartbeat_while_the_pdos_go_on(tmp_path: Path) -> None:
    r = Rig(tmp_path, faults=FaultConfig(heartbeat_stop_start_s=0.5, heartbeat_stop_wheel="left"))
    try:
        r.armed(1.0)
        fb = r.run(14, A.STREAM, (1.0, 1.0))  # to t = 1.0
        assert fb[0].heartbeat_time_s == pytest.approx(0.4)  # the 0.5 s heartbeat was the first muted
        assert fb[1].heartbeat_time_s == pytest.approx(0.9)
        assert fb[0].encoder_time_s == pytest.approx(r.t - T)  # PDOs go on
    finally:
        r.close()


def test_a_rebooted_drive_is_brought_up_again_but_not_re_enabled(rig: Rig) -> None:
    rig.armed(1.0)
    rig.emu.reboot(0)  # off the bus for 1 s
    fb = rig.run(int(0.9 / T), A.STREAM, (1.0, 1.0))
    assert fb[0].axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL  # the last statusword before it went quiet ...
    assert rig.t - (fb[0].heartbeat_time_s or 0.0) > 0.8  # ... but the heartbeat has aged
    fb = rig.run(int(0.6 / T), A.STREAM, (1.0, 1.0))
    axis = rig.port.drives.left
    assert (axis.restarts, axis.bringup.runs, axis.bringup.state, axis.view.bootups) == (1, 2, "done", 2)
    assert rig.emu.nodes[0].nmt == NmtState.OPERATIONAL
    assert rig.emu.nodes[0].drive.state is State402.READY_TO_SWITCH_ON  # shutdown held: not re-enabled
    # The counter restarted at 0 at the reboot; the wheel then coasted from 1 rad/s = 0.159 turns/s at
    # 10 turns/s^2: 0.159^2 / 20 = 0.00127 turns = 10.4 increments, 10 whole ones = 10 * 2 pi / 8192 rad.
    assert fb[0].axis_state == AXIS_STATE_IDLE
    assert fb[0].wheel_angle_rad == pytest.approx(10 * 2 * math.pi / 8192)


def test_nmt_stop_faults_an_enabled_drive_and_the_master_restarts_it(tmp_path: Path) -> None:
    r = Rig(tmp_path, faults=FaultConfig(cia402_nmt_stop_at_s=0.5))
    try:
        r.armed(1.0)
        r.run(6, A.STREAM, (1.0, 1.0))  # to 0.5
        node = r.emu.nodes[0]
        assert node.nmt == NmtState.STOPPED and node.drive.error_code == p.EMCY_COMMUNICATION
        fb = r.cycle(A.STREAM, (1.0, 1.0))
        # STOPPED sends no EMCY and no PDO: the heartbeat says STOPPED, so the drive is not enabled.
        assert fb[0].axis_state == AXIS_STATE_IDLE and fb[0].axis_error == 0
        assert r.port.drives.faults(r.t)[0] == Cia402Fault.NOT_ENABLED
        fb = r.run(int(1.5 / T), A.STREAM, (1.0, 1.0))
        assert node.nmt == NmtState.OPERATIONAL and r.port.drives.left.restarts == 1
        assert fb[0].axis_error == p.EMCY_COMMUNICATION  # back on the PDOs: FAULT, error code 0x8100
    finally:
        r.close()


def test_a_drive_left_without_rpdos_faults_on_its_deadline(rig: Rig) -> None:
    rig.armed(1.0)
    for _ in range(7):  # 0.35 s of sense without act: no RPDO (deadline 250 ms)
        rig.sense()
        rig.t = round(rig.t + T, 9)
    fb = rig.sense()
    assert fb[0].axis_error == p.EMCY_RPDO_TIMEOUT and rig.emu.summary()["watchdog_trips"] == [1, 1]


def test_node_bus_off_and_recovery(tmp_path: Path) -> None:
    r = Rig(tmp_path, faults=FaultConfig(cia402_bus_off_start_s=0.5, cia402_bus_off_duration_s=0.3))
    try:
        r.armed(1.0)
        fb = r.run(9, A.STREAM, (1.0, 1.0))  # to 0.75: bus-off since 0.5
        assert r.t - T - (fb[0].encoder_time_s or 0.0) >= 0.2  # no TPDO since
        fb = r.run(4, A.STREAM, (1.0, 1.0))
        assert fb[0].axis_error in (p.EMCY_RECOVERED_FROM_BUS_OFF, p.EMCY_COMMUNICATION)
        assert r.emu.nodes[0].drive.state is State402.FAULT
    finally:
        r.close()


def test_malformed_frames_are_counted_and_dropped(rig: Rig) -> None:
    rig.armed(1.0)
    rig.send(0x281, b"\x01\x02\x03")          # TPDO2 of node 1, 3 of 8 bytes
    rig.send(0x081, b"\x10\x23")              # EMCY of 2 bytes
    rig.send(0x701, b"")                      # heartbeat without its state byte
    rig.send(0x701, b"\x25")                  # heartbeat of no NMT state (0x25)
    rig.send(0x581, b"\x60\x00")              # SDO answer of 2 bytes
    rig.send(0x000, b"", error=True)          # an error frame
    fb = rig.cycle(A.STREAM, (1.0, 1.0))
    c = rig.port.drives.counters()
    assert c["frames_rejected"] >= 4 and c["error_frames"] == 1
    assert fb[0].axis_error == 0 and fb[0].axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL
    assert rig.port.drives.left.node.nmt.state == "OPERATIONAL"  # canopen never took the bad state


class _LoseNextSync(can.BusABC):
    """The port's bus, losing the next SYNC it sends once :attr:`armed` (the drives never see it)."""

    def __init__(self, bus: can.BusABC) -> None:
        self.inner, self.armed, self.lost = bus, False, 0
        super().__init__(channel="lose-sync")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.armed and msg.arbitration_id == p.SYNC_COB_ID:
            self.armed, self.lost = False, self.lost + 1
            return
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout), False

    def shutdown(self) -> None:
        self.inner.shutdown()
        super().shutdown()


def test_a_sync_no_drive_answered_is_sent_again_within_the_cycle(tmp_path: Path) -> None:
    wrapper: list[_LoseNextSync] = []

    def wrap(bus: can.BusABC) -> can.BusABC:
        wrapper.append(_LoseNextSync(bus))
        return wrapper[0]

    r = Rig(tmp_path, wrap_bus=wrap)
    try:
        r.armed(1.0)
        syncs = r.port.drives.syncs
        wrapper[0].armed = True
        fb = r.cycle(A.STREAM, (1.0, 1.0))
        # The first SYNC lost, the second answered: both drives' readings are this cycle's.
        assert wrapper[0].lost == 1 and r.port.drives.syncs == syncs + 2
        assert all(f.encoder_time_s == pytest.approx(r.t - T) for f in fb)
    finally:
        r.close()


def test_another_masters_rpdo_is_a_foreign_command(rig: Rig) -> None:
    rig.armed(0.0)
    rig.send(0x201, bytes.fromhex("0f0000100000"))
    fb = rig.cycle(A.STREAM, (0.0, 0.0))
    assert fb[0].foreign_command_time_s == pytest.approx(rig.t - T) and fb[1].foreign_command_time_s is None


def test_non_finite_commands_send_zero_and_are_counted(rig: Rig) -> None:
    rig.armed(0.0)
    rig.cycle(A.STREAM, (float("nan"), 1.0))
    assert rig.port.drives.setpoints_invalid == 1 and rig.emu.nodes[0].drive.target == 0


def test_lockstep_is_repeatable_bit_for_bit(tmp_path: Path) -> None:
    logs = []
    for i in range(2):
        out = tmp_path / str(i)
        out.mkdir()
        r = Rig(out, faults=FaultConfig(error_raise_start_s=0.4), channel="cia402-repeat")
        try:
            r.armed(1.5)
            r.run(12, A.STREAM, (1.5, -1.0))
            r.cycle(A.DISARM)
            r.cycle(A.CLEAR_ERRORS)
            r.run(3)
        finally:
            r.close()
        logs.append((out / "can.log").read_bytes())
    assert logs[0] == logs[1] and len(logs[0]) > 1000
