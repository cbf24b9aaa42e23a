"""The emulator as an ODrive 0.6 for any client: position control, telemetry, Reboot, SDO, watchdog setting.

Lockstep on a virtual bus: the test is the host, frames built with our
codec (the third-party client's view is tests/hil_sim/test_emulator_odrive_can.py).
"""

from __future__ import annotations

import dataclasses
import math
import uuid
from collections.abc import Iterator

import can
import pytest

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import EmulatorConfig, EmulatorNode
from link.drives_config import DrivesConfig
from link.odrive import AxisState, Cmd, ControlMode, Decoded, InputMode, get_codec, sdo

CODEC = get_codec("odrive-0.6")
CODEC_056 = get_codec("odrive-0.5.6")
LEFT, RIGHT = 0, 1
TABLE = sdo.find_table("0.6.10", "6.2.0")
assert TABLE is not None


class Host:
    """An emulator and a host on one virtual channel."""

    def __init__(self, emu: EmulatorConfig | None = None, profile: str = "odrive-0.6") -> None:
        channel = uuid.uuid4().hex
        # preserve_timestamps: frames keep the node's time as their stamp
        self.emu_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.codec = get_codec(profile)
        cfg = emu if emu is not None else EmulatorConfig(closed_loop_entry_delay_s=0.0)
        self.node = EmulatorNode(self.emu_bus, cfg, DrivesConfig(profile=profile), RobotConfig(), 1)
        self.got: list[Decoded] = []
        self.times: list[tuple[float, Decoded]] = []

    def close(self) -> None:
        self.emu_bus.shutdown()
        self.bus.shutdown()

    def step(self, t_s: float, *msgs: can.Message) -> list[Decoded]:
        """Send ``msgs``, advance to ``t_s``, return what came back meanwhile (decoded)."""
        for m in msgs:
            self.bus.send(m)
        self.node.advance(t_s)
        out = []
        while (m := self.bus.recv(timeout=0)) is not None:
            d = self.codec.decode(m)
            if d is not None:
                out.append(d)
                self.times.append((m.timestamp, d))
        self.got.extend(out)
        return out

    def ask(self, t_s: float, node: int, cmd: Cmd) -> dict[str, float]:
        replies = [d for d in self.step(t_s, self.codec.request(node, cmd)) if d.cmd == cmd and d.node_id == node]
        assert replies, f"no {cmd} from node {node}"
        return dict(replies[-1].values)

    def arm(self, t_s: float, node: int, control: int, input_mode: int) -> None:
        self.step(t_s, self.codec.set_controller_mode(node, control, input_mode),
                  self.codec.set_axis_state(node, AxisState.CLOSED_LOOP_CONTROL))
        assert self.node.drives[node].armed


@pytest.fixture
def host() -> Iterator[Host]:
    h = Host()
    yield h
    h.close()


# ------------------------------------------------------------------ position control
def test_set_input_pos_in_position_control_moves_the_wheel_there_and_sets_trajectory_done(host):
    # POSITION + PASSTHROUGH, target 1.5 turns: pos_gain 20 (turns/s)/turn within the 2 turns/s
    # limit reaches it in ~1 s; after 3 s it is there to the encoder's count.
    host.arm(0.0, LEFT, ControlMode.POSITION_CONTROL, InputMode.PASSTHROUGH)
    for k in range(1, 301):  # setpoints every 10 ms feed the watchdog
        host.step(0.01 * k, host.codec.set_input_pos(LEFT, 1.5))
    pos = host.ask(3.02, LEFT, Cmd.GET_ENCODER_ESTIMATES)["pos_estimate"]
    assert pos == pytest.approx(1.5, abs=2 / 8192)
    hb = [d for d in host.got if d.cmd is Cmd.HEARTBEAT and d.node_id == LEFT][-1]
    assert hb.values["trajectory_done_flag"] == 1 and hb.values["axis_state"] == 8
    assert host.node.drives[0].watchdog_trips == 0  # Set_Input_Pos fed the watchdog


def test_trap_traj_respects_the_trajectory_speed_limit(host):
    # TRAP_TRAJ with Set_Traj_Vel_Limit 0.5 turns/s: the wheel never exceeds it on a 2 turn move
    host.step(0.0, host.codec.encode(LEFT, Cmd.SET_TRAJ_VEL_LIMIT, {"traj_vel_limit": 0.5}))
    host.arm(0.0, LEFT, ControlMode.POSITION_CONTROL, InputMode.TRAP_TRAJ)
    peak = 0.0
    for k in range(1, 201):
        host.step(0.01 * k, host.codec.set_input_pos(LEFT, 2.0))
        peak = max(peak, abs(host.node.drives[0].vel_turns_per_s))
    assert 0.45 < peak <= 0.5 + 1e-9
    hb = [d for d in host.got if d.cmd is Cmd.HEARTBEAT and d.node_id == LEFT][-1]
    assert hb.values["trajectory_done_flag"] == 0  # 2 s at 0.5 turns/s: not there yet


def test_set_absolute_position_re_zeroes_the_estimate_not_the_wheel(host):
    # ~0.45 turns at 1 turn/s, then the estimate is set to 10 turns while the wheel slows down:
    # 20 ms later it reads 10 plus at most 1 turn/s x 0.02 s, and the true position kept going
    host.arm(0.0, LEFT, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
    for k in range(1, 51):
        host.step(0.01 * k, host.codec.set_input_vel(LEFT, 1.0))
    true_before = host.node.drives[0].pos_turns
    host.step(0.51, host.codec.set_input_vel(LEFT, 0.0),
              host.codec.encode(LEFT, Cmd.SET_ABSOLUTE_POSITION, {"position": 10.0}))
    est = host.ask(0.52, LEFT, Cmd.GET_ENCODER_ESTIMATES)["pos_estimate"]
    assert 10.0 <= est <= 10.02
    assert host.node.drives[0].pos_turns >= true_before > 0.4  # the wheel itself did not jump


# ------------------------------------------------------------------ telemetry getters
def test_telemetry_getters_answer_with_values_from_the_motor_model(host):
    # Accelerating at the 20 turns/s^2 limit towards 2 turns/s: torque = 0.03 x 20 + 0.02 x v,
    # iq = torque / 0.083; powers: electrical = vbus x ibus > mechanical = torque x 2 pi v.
    host.arm(0.0, LEFT, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
    host.step(0.01, host.codec.set_input_vel(LEFT, 2.0))
    host.step(0.05, host.codec.set_input_vel(LEFT, 2.0))
    d = host.node.drives[0]
    iq = host.ask(0.05, LEFT, Cmd.GET_IQ)
    torques = host.ask(0.05, LEFT, Cmd.GET_TORQUES)
    powers = host.ask(0.05, LEFT, Cmd.GET_POWERS)
    temps = host.ask(0.05, LEFT, Cmd.GET_TEMPERATURE)
    expected_torque = 0.03 * d.accel_turns_per_s2 + 0.02 * d.vel_turns_per_s
    assert torques["torque_estimate"] == pytest.approx(expected_torque, rel=1e-6)
    assert 0.5 < torques["torque_estimate"] < 0.83  # near the 20 turns/s^2 limit, below Kt x 10 A
    assert iq["iq_measured"] == pytest.approx(torques["torque_estimate"] / 0.083, rel=1e-6)
    assert 0.0 < iq["iq_setpoint"] <= 10.0 + 1e-6
    assert powers["mechanical_power"] == pytest.approx(expected_torque * 2 * math.pi * d.vel_turns_per_s, rel=1e-5)
    assert powers["electrical_power"] > powers["mechanical_power"] > 0.0
    assert 25.0 <= temps["motor_temperature"] < 30.0 and 25.0 <= temps["fet_temperature"] < 30.0


def test_getters_of_an_idle_drive_report_zero_current_and_ambient(host):
    iq = host.ask(0.1, RIGHT, Cmd.GET_IQ)
    assert iq == {"iq_setpoint": 0.0, "iq_measured": 0.0}
    assert host.ask(0.1, RIGHT, Cmd.GET_TEMPERATURE)["motor_temperature"] == pytest.approx(25.0)


# ------------------------------------------------------------------ reboot
def test_reboot_is_a_heartbeat_gap_then_a_fresh_drive(host):
    # reboot_duration_s = 1.0 s off the bus: no heartbeat of node 0 in (0.3, 1.3); then IDLE,
    # error 0, the position estimate back at 0 although the wheel had turned, setpoints ignored
    host.arm(0.0, LEFT, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
    for k in range(1, 31):
        host.step(0.01 * k, host.codec.set_input_vel(LEFT, 1.0))
    host.got.clear()
    host.step(0.3, host.codec.reboot(LEFT))  # armed: ignored (a Reboot needs IDLE, ODrive's DBC says)
    assert host.node.summary()["reboots"] == [0, 0]
    host.step(0.3, host.codec.set_axis_state(LEFT, AxisState.IDLE), host.codec.reboot(LEFT))
    for k in range(31, 160):
        host.step(0.01 * k, host.codec.set_input_vel(LEFT, 1.0))
    hb_times = [round(t, 3) for t in _times(host, Cmd.HEARTBEAT, LEFT)]
    assert not [t for t in hb_times if 0.3 < t < 1.3]
    assert min(t for t in hb_times if t >= 1.3) == pytest.approx(1.3)
    assert host.node.drives[0].state == 1 and host.node.drives[0].axis_error == 0
    # the estimate restarted at 0 at the reboot; the unpowered wheel then coasted from
    # 1 turn/s at idle_decel 10 turns/s^2: v^2 / 2a = 0.05 turns more
    assert host.ask(1.7, LEFT, Cmd.GET_ENCODER_ESTIMATES)["pos_estimate"] == pytest.approx(0.05, abs=2e-3)
    assert host.node.summary()["reboots"] == [1, 0]
    # the right drive never stopped beating
    assert [t for t in _times(host, Cmd.HEARTBEAT, RIGHT) if 0.3 < t < 1.3]


def _times(host: Host, cmd: Cmd, node: int) -> list[float]:
    """Send times (the node's time, in each frame's timestamp) of ``cmd`` from ``node``."""
    return [t for t, d in host.times if d.cmd is cmd and d.node_id == node]



def test_reboot_0_5_6_restarts_the_whole_board_and_has_no_action_byte():
    h = Host(profile="odrive-0.5.6")
    try:
        h.step(0.1, h.codec.reboot(RIGHT))
        assert h.node.summary()["reboots"] == [1, 1]  # a v3.x board carries both axes
    finally:
        h.close()


# ------------------------------------------------------------------ SDO, the drive's own settings
def _sdo_read(host: Host, t_s: float, node: int, path: str) -> sdo.Value:
    ep = TABLE.get(path)
    replies = [d for d in host.step(t_s, sdo.read_frame(host.codec, node, ep))
               if d.cmd is Cmd.TX_SDO and d.node_id == node]
    assert len(replies) == 1
    return sdo.reply_value(ep, replies[0])


def test_sdo_reads_the_bench_defaults_of_the_shipped_endpoints(host):
    assert _sdo_read(host, 0.01, LEFT, sdo.WATCHDOG_ENABLE) is True
    assert _sdo_read(host, 0.02, LEFT, sdo.WATCHDOG_TIMEOUT) == pytest.approx(0.25)
    assert _sdo_read(host, 0.03, RIGHT, sdo.NODE_ID) == 1
    assert _sdo_read(host, 0.04, LEFT, sdo.HEARTBEAT_RATE_MS) == 100
    assert _sdo_read(host, 0.05, LEFT, sdo.ENCODER_RATE_MS) == 10


def test_factory_drive_has_its_watchdog_off_and_an_armed_wheel_runs_on_without_setpoints():
    # [emulator] watchdog_enabled = false: a factory drive; the last setpoint holds forever
    h = Host(EmulatorConfig(closed_loop_entry_delay_s=0.0, watchdog_enabled=False))
    try:
        assert _sdo_read(h, 0.0, LEFT, sdo.WATCHDOG_ENABLE) is False
        h.arm(0.0, LEFT, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
        h.step(0.01, h.codec.set_input_vel(LEFT, 1.0))
        h.step(2.0)
        assert h.node.drives[0].armed and h.node.drives[0].vel_turns_per_s == pytest.approx(1.0)
    finally:
        h.close()


def test_sdo_write_of_the_encoder_rate_changes_that_drive_s_stream_and_is_lost_at_a_reboot(host):
    # encoder 10 ms -> 100 ms on the left drive only; a reboot without save brings 10 ms back
    ep = TABLE.get(sdo.ENCODER_RATE_MS)
    host.step(0.0, sdo.write_frame(host.codec, LEFT, ep, 100))
    host.times.clear()
    host.step(1.0)
    left = _times(host, Cmd.GET_ENCODER_ESTIMATES, LEFT)
    right = _times(host, Cmd.GET_ENCODER_ESTIMATES, RIGHT)
    assert len(left) == 10 and len(right) == 100  # in (0, 1.0]: 0.1 ... 1.0 vs 0.01 ... 1.0
    assert _sdo_read(host, 1.0, LEFT, sdo.ENCODER_RATE_MS) == 100
    host.step(1.0, host.codec.reboot(LEFT))
    host.step(2.1)
    assert _sdo_read(host, 2.1, LEFT, sdo.ENCODER_RATE_MS) == 10


def test_save_configuration_keeps_the_watchdog_setting_across_a_reboot(host):
    # write enable=false and timeout 0.5 s, save (the drive reboots), read back after the gap
    host.step(0.0, sdo.write_frame(host.codec, LEFT, TABLE.get(sdo.WATCHDOG_ENABLE), False),
              sdo.write_frame(host.codec, LEFT, TABLE.get(sdo.WATCHDOG_TIMEOUT), 0.5),
              sdo.call_frame(host.codec, LEFT, TABLE.get(sdo.SAVE_CONFIGURATION)))
    assert host.node.summary()["reboots"] == [1, 0]
    assert not [d for d in host.step(0.3, sdo.read_frame(host.codec, LEFT, TABLE.get(sdo.WATCHDOG_TIMEOUT)))
                if d.cmd is Cmd.TX_SDO]  # off the bus while it reboots
    host.step(1.1)
    assert _sdo_read(host, 1.1, LEFT, sdo.WATCHDOG_ENABLE) is False
    assert _sdo_read(host, 1.11, LEFT, sdo.WATCHDOG_TIMEOUT) == pytest.approx(0.5)
    host.step(1.12, host.codec.reboot(LEFT, 2))  # erase_configuration: factory settings again
    host.step(2.2)
    assert _sdo_read(host, 2.2, LEFT, sdo.WATCHDOG_ENABLE) is True


def test_sdo_node_id_write_moves_the_drive_to_the_new_id(host):
    host.step(0.0, sdo.write_frame(host.codec, RIGHT, TABLE.get(sdo.NODE_ID), 5))
    host.times.clear()
    host.step(0.25)
    assert _times(host, Cmd.HEARTBEAT, 5) and not _times(host, Cmd.HEARTBEAT, RIGHT)
    assert _sdo_read(host, 0.3, 5, sdo.NODE_ID) == 5


def test_short_rx_sdo_read_as_odrive_s_example_sends_it_is_answered(host):
    # ODrive's can_param_access.py sends a read as 4 bytes: opcode, endpoint id, reserved
    ep = TABLE.get(sdo.HEARTBEAT_RATE_MS)
    short = can.Message(arbitration_id=LEFT << 5 | 0x04, is_extended_id=False,
                        data=bytes([0]) + ep.endpoint_id.to_bytes(2, "little") + b"\0")
    replies = [d for d in host.step(0.01, short) if d.cmd is Cmd.TX_SDO]
    assert len(replies) == 1 and sdo.reply_value(ep, replies[0]) == 100


def test_unknown_endpoint_and_an_emulated_firmware_without_a_table_are_ignored():
    h = Host(dataclasses.replace(EmulatorConfig(), fw_version=(0, 6, 11)))
    try:
        ep = TABLE.get(sdo.NODE_ID)
        assert not [d for d in h.step(0.01, sdo.read_frame(h.codec, LEFT, ep)) if d.cmd is Cmd.TX_SDO]
        assert h.node.summary()["sdo"] == {"reads": 0, "writes": 0, "unknown": 1, "refused": 0}
    finally:
        h.close()
