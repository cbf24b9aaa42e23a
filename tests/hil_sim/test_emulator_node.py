"""EmulatorNode on python-can's virtual bus in simulated time: frames in, frames out, physics."""

from __future__ import annotations

import dataclasses
import math
import struct
import threading
import time
import uuid
from collections.abc import Callable, Iterator

import can
import pytest

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import EmulatorConfig, EmulatorNode, FaultConfig
from link.drives_config import DrivesConfig
from link.odrive import Cmd, Decoded, get_codec

ROBOT = RobotConfig(wheel_radius_m=0.05, track_width_m=0.30)
LEFT, RIGHT = 0, 1  # the default node ids


class Rig:
    """An emulator and a host on one virtual channel, both owned by the test."""

    def __init__(self, *, profile: str = "odrive-0.6", emu: EmulatorConfig | None = None,
                 drives: DrivesConfig | None = None, faults: FaultConfig | None = None, seed: int = 1,
                 hook: Callable[[float, can.Message, bool], None] | None = None,
                 watchdog_s: float | None = None) -> None:
        channel = f"emu-{uuid.uuid4().hex}"
        self.emu_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.host = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.codec = get_codec(profile)
        self.drives_cfg = drives if drives is not None else DrivesConfig(profile=profile)
        # The drives' own watchdog: off unless the test asks for one (watchdog_s).
        emu = dataclasses.replace(emu if emu is not None else EmulatorConfig(),
                                  watchdog_enabled=watchdog_s is not None,
                                  watchdog_timeout_s=0.25 if watchdog_s is None else watchdog_s)
        self.node = EmulatorNode(self.emu_bus, emu, self.drives_cfg, ROBOT, seed, fault_cfg=faults,
                                 frame_hook=hook)
        self.received: list[can.Message] = []

    def send(self, *msgs: can.Message) -> None:
        for m in msgs:
            self.host.send(m)

    def advance(self, t_s: float) -> list[can.Message]:
        """Advance the emulator to t_s and return the frames the host got meanwhile."""
        self.node.advance(t_s)
        got = []
        while (m := self.host.recv(timeout=0)) is not None:
            got.append(m)
        self.received.extend(got)
        return got

    def decoded(self, msgs: list[can.Message], cmd: Cmd, node_id: int) -> list[tuple[float, Decoded]]:
        out = []
        for m in msgs:
            d = self.codec.decode(m)
            if d is not None and d.cmd == cmd and d.node_id == node_id:
                out.append((m.timestamp, d))
        return out

    def arm(self, *node_ids: int) -> None:
        for nid in node_ids or (LEFT, RIGHT):
            self.send(self.codec.clear_errors(nid), self.codec.set_controller_mode(nid, 2, 1),
                      self.codec.set_axis_state(nid, 8))

    def close(self) -> None:
        self.emu_bus.shutdown()
        self.host.shutdown()


@pytest.fixture
def rig() -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def factory(**kwargs: object) -> Rig:
        r = Rig(**kwargs)  # type: ignore[arg-type]
        made.append(r)
        return r

    yield factory
    for r in made:
        r.close()


def stream(r: Rig, t0: float, t1: float, period_s: float, vel: tuple[float, float]) -> None:
    """Send Set_Input_Vel to both drives every period from t0 (inclusive) to t1 (exclusive), lockstep."""
    k = 0
    while (t := t0 + k * period_s) < t1 - 1e-9:
        r.advance(t)
        r.send(r.codec.set_input_vel(LEFT, vel[0]), r.codec.set_input_vel(RIGHT, vel[1]))
        k += 1
    r.advance(t1)


# ---------------------------------------------------------------- cyclic frames

def test_default_cycles_send_heartbeat_every_100ms_and_encoder_every_10ms(rig: Callable[..., Rig]) -> None:
    r = rig()
    got = r.advance(1.0)
    hb = r.decoded(got, Cmd.HEARTBEAT, LEFT)
    enc = r.decoded(got, Cmd.GET_ENCODER_ESTIMATES, RIGHT)
    # Due at 0, 0.1, ..., 1.0 (11) and at 0, 0.01, ..., 1.0 (101), stamped at their due times.
    assert [round(t, 9) for t, _ in hb] == [round(0.1 * k, 9) for k in range(11)]
    assert len(enc) == 101 and enc[-1][0] == pytest.approx(1.0)
    assert hb[0][1].values["axis_state"] == 1 and hb[0][1].values["axis_error"] == 0


@pytest.mark.parametrize("profile, err_cmd", [("odrive-0.6", Cmd.GET_ERROR), ("odrive-0.5.6", Cmd.GET_MOTOR_ERROR)])
def test_cyclic_periods_are_configurable_and_can_be_off(rig: Callable[..., Rig], profile: str, err_cmd: Cmd) -> None:
    r = rig(profile=profile, emu=EmulatorConfig(heartbeat_period_s=0.05, encoder_period_s=None,
                                                bus_voltage_period_s=0.5, error_period_s=0.25))
    got = r.advance(1.0)
    assert len(r.decoded(got, err_cmd, LEFT)) == 5  # 0, 0.25, ..., 1.0
    assert len(r.decoded(got, Cmd.HEARTBEAT, LEFT)) == 21  # 0, 0.05, ..., 1.0
    assert r.decoded(got, Cmd.GET_ENCODER_ESTIMATES, LEFT) == []
    assert len(r.decoded(got, Cmd.GET_BUS_VOLTAGE_CURRENT, RIGHT)) == 3  # 0, 0.5, 1.0


def test_advancing_in_small_steps_sends_the_same_frames_as_one_step(rig: Callable[..., Rig]) -> None:
    a, b = rig(), rig()
    one = a.advance(0.5)
    many: list[can.Message] = []
    for k in range(1, 51):
        many += b.advance(0.01 * k)
    assert [(m.arbitration_id, m.timestamp, bytes(m.data)) for m in one] == \
           [(m.arbitration_id, m.timestamp, bytes(m.data)) for m in many]


# ---------------------------------------------------------------- requests

@pytest.mark.parametrize("profile", ["odrive-0.6", "odrive-0.5.6"])
def test_rtr_requests_are_answered(rig: Callable[..., Rig], profile: str) -> None:
    r = rig(profile=profile, emu=EmulatorConfig(heartbeat_period_s=None, encoder_period_s=None,
                                                battery_voltage_v=24.0, bus_current_idle_a=0.05,
                                                battery_resistance_ohm=0.1))
    r.advance(0.0)
    err_cmd = Cmd.GET_ERROR if profile == "odrive-0.6" else Cmd.GET_MOTOR_ERROR
    r.send(r.codec.request(LEFT, Cmd.GET_ENCODER_ESTIMATES), r.codec.request(RIGHT, Cmd.GET_BUS_VOLTAGE_CURRENT),
           r.codec.request(LEFT, err_cmd))
    got = r.advance(0.001)
    assert len(got) == 3
    assert r.decoded(got, Cmd.GET_ENCODER_ESTIMATES, LEFT)[0][1].values == {"pos_estimate": 0.0, "vel_estimate": 0.0}
    bus = r.decoded(got, Cmd.GET_BUS_VOLTAGE_CURRENT, RIGHT)[0][1].values
    # Idle drives draw 0.05 A each: 24 V - 0.1 ohm * 0.1 A = 23.99 V. 0.6 reports the drive's
    # own current (0.05 A), 0.5.6 the board's (both axes: 0.1 A).
    assert bus["bus_voltage"] == pytest.approx(23.99, abs=1e-5)
    assert bus["bus_current"] == pytest.approx(0.05 if profile == "odrive-0.6" else 0.1, abs=1e-6)
    assert len(r.decoded(got, err_cmd, LEFT)) == 1
    assert r.node.stats.requests_answered == 3


@pytest.mark.parametrize("profile", ["odrive-0.6", "odrive-0.5.6"])
def test_empty_data_frame_is_a_request(rig: Callable[..., Rig], profile: str) -> None:
    r = rig(profile=profile, emu=EmulatorConfig(heartbeat_period_s=None, encoder_period_s=None))
    r.advance(0.0)
    r.send(can.Message(arbitration_id=LEFT << 5 | 0x09, data=b"", is_extended_id=False))
    got = r.advance(0.001)
    assert len(r.decoded(got, Cmd.GET_ENCODER_ESTIMATES, LEFT)) == 1


def test_get_version_reports_the_configured_versions(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(heartbeat_period_s=None, encoder_period_s=None, hw_version=(4, 4, 58),
                               fw_version=(0, 6, 10)))
    r.advance(0.0)
    r.send(r.codec.request(RIGHT, Cmd.GET_VERSION))
    (_, d), = r.decoded(r.advance(0.001), Cmd.GET_VERSION, RIGHT)
    assert (d.values["hw_version_major"], d.values["hw_version_minor"], d.values["hw_version_variant"]) == (4, 4, 58)
    assert (d.values["fw_version_major"], d.values["fw_version_minor"], d.values["fw_version_revision"]) == (0, 6, 10)


def test_heartbeat_request_is_not_answered(rig: Callable[..., Rig]) -> None:
    # Neither firmware line answers a heartbeat RTR (the 0.5.x dispatcher ignores it).
    r = rig(emu=EmulatorConfig(heartbeat_period_s=None, encoder_period_s=None))
    r.advance(0.0)
    r.send(can.Message(arbitration_id=LEFT << 5 | 0x01, is_remote_frame=True, dlc=8, is_extended_id=False))
    assert r.advance(0.01) == []
    assert r.node.stats.frames_rejected == 1


# ---------------------------------------------------------------- state machine over the bus

def test_arming_shows_closed_loop_after_the_entry_delay(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(heartbeat_period_s=0.01, encoder_period_s=None, closed_loop_entry_delay_s=0.05))
    r.advance(0.0)
    r.arm(LEFT)
    got = r.advance(0.1)
    states = {round(t, 9): d.values["axis_state"] for t, d in r.decoded(got, Cmd.HEARTBEAT, LEFT)}
    # Requested at t = 0: IDLE (1) through 0.04, CLOSED_LOOP (8) from 0.05.
    assert states[0.04] == 1 and states[0.05] == 8 and states[0.1] == 8
    assert all(d.values["axis_state"] == 1 for _, d in r.decoded(got, Cmd.HEARTBEAT, RIGHT))


def test_estop_latches_and_clear_errors_allows_rearming(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm(LEFT)
    r.advance(0.1)
    r.send(r.codec.estop(LEFT))
    r.advance(0.2)
    r.send(r.codec.set_axis_state(LEFT, 8))  # refused: ESTOP_REQUESTED is latched
    got = r.advance(0.5)
    last = r.decoded(got, Cmd.HEARTBEAT, LEFT)[-1][1].values
    assert last["axis_state"] == 1 and last["axis_error"] == 0x02000000
    assert last["procedure_result"] == 13  # INVALID_STATE
    r.send(r.codec.clear_errors(LEFT), r.codec.set_axis_state(LEFT, 8))
    last = r.decoded(r.advance(0.6), Cmd.HEARTBEAT, LEFT)[-1][1].values
    assert last["axis_state"] == 8 and last["axis_error"] == 0


@pytest.mark.parametrize("profile, both_cleared", [("odrive-0.6", False), ("odrive-0.5.6", True)])
def test_clear_errors_scope_follows_the_profile(rig: Callable[..., Rig], profile: str, both_cleared: bool) -> None:
    r = rig(profile=profile)
    r.advance(0.0)
    r.send(r.codec.estop(LEFT), r.codec.estop(RIGHT))
    r.advance(0.01)
    r.send(r.codec.clear_errors(LEFT))
    r.advance(0.02)
    left, right = r.node.drives
    # 0.6: one axis per board, Clear_Errors clears the addressed one; 0.5.6 clears the whole board.
    assert left.axis_error == 0
    assert (right.axis_error == 0) is both_cleared


def test_set_limits_clamps_the_wheel_speed(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm()
    r.send(r.codec.set_limits(LEFT, 1.0, 10.0))
    stream(r, 0.0, 1.0, 0.01, (3.0, 0.5))
    left, right = r.node.drives
    assert left.vel_turns_per_s == pytest.approx(1.0, abs=1e-9) and left.armed
    assert right.vel_turns_per_s == pytest.approx(0.5, abs=1e-9)


def test_overspeed_after_lowering_the_limit_disarms_with_the_profile_error(rig: Callable[..., Rig]) -> None:
    r = rig(profile="odrive-0.5.6", emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm(LEFT)
    stream(r, 0.0, 1.0, 0.01, (2.0, 0.0))
    r.send(r.codec.set_limits(LEFT, 1.0, 10.0))  # 2.0 > 1.2 * 1.0
    got = r.advance(1.2)
    last = r.decoded(got, Cmd.HEARTBEAT, LEFT)[-1][1].values
    assert last["axis_state"] == 1 and last["axis_error"] == 0x200 and last["controller_error_flag"] == 1


# ---------------------------------------------------------------- watchdog over the bus

@pytest.mark.parametrize("profile, bit", [("odrive-0.6", 0x01000000), ("odrive-0.5.6", 0x800)])
def test_watchdog_stops_the_wheels_when_setpoints_stop(rig: Callable[..., Rig], profile: str, bit: int) -> None:
    emu = EmulatorConfig(closed_loop_entry_delay_s=0.0, idle_decel_turns_per_s2=10.0)
    r = rig(profile=profile, emu=emu, drives=DrivesConfig(profile=profile), watchdog_s=0.25)
    r.advance(0.0)
    r.arm()
    stream(r, 0.0, 1.0, 0.01, (1.0, 1.0))  # last setpoint handled at t = 0.99
    assert r.node.wheel_speeds_radps[0] == pytest.approx(2 * math.pi, rel=1e-6)
    r.advance(0.99 + 0.249)
    assert all(d.armed for d in r.node.drives)  # not yet: 0.249 s < 0.25 s
    r.advance(0.99 + 0.25)
    assert all(not d.armed and d.axis_error == bit for d in r.node.drives)
    # Coasting from 1 turn/s at 10 turns/s^2 takes 0.1 s more.
    r.advance(0.99 + 0.25 + 0.1)
    assert r.node.wheel_speeds_radps == (0.0, 0.0)
    r.advance(1.5)
    hb = r.decoded(r.received, Cmd.HEARTBEAT, LEFT)[-1][1].values
    assert hb["axis_state"] == 1 and hb["axis_error"] == bit
    assert r.node.summary()["watchdog_trips"] == [1, 1]


def test_watchdog_setpoints_only_is_not_kept_alive_by_polling(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0, watchdog_feed_policy="setpoints_only"),
            watchdog_s=0.1)
    r.advance(0.0)
    r.arm(LEFT)
    for k in range(1, 50):  # poll every 10 ms for 0.5 s, no setpoints
        r.advance(0.01 * k)
        r.send(r.codec.request(LEFT, Cmd.GET_ENCODER_ESTIMATES))
    assert r.node.drives[0].watchdog_trips == 1


def test_watchdog_by_default_is_kept_alive_by_polling_as_odrive_firmware(rig: Callable[..., Rig]) -> None:
    # The default policy is the firmware's (any_frame_to_node): every frame to the axis feeds it.
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0), watchdog_s=0.1)
    r.advance(0.0)
    r.arm(LEFT)
    for k in range(1, 50):
        r.advance(0.01 * k)
        r.send(r.codec.request(LEFT, Cmd.GET_ENCODER_ESTIMATES))
    assert r.node.drives[0].watchdog_trips == 0 and r.node.drives[0].armed


# ---------------------------------------------------------------- encoder and conversion

def test_encoder_frames_carry_quantised_float32_turns(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0, counts_per_turn=4096))
    r.advance(0.0)
    r.arm(LEFT)
    stream(r, 0.0, 0.777, 0.01, (0.321, 0.0))
    got = r.advance(0.78)
    pos = r.decoded(got, Cmd.GET_ENCODER_ESTIMATES, LEFT)[-1][1].values["pos_estimate"]
    # Whole counts of 1/4096 turn, exactly representable in float32 at this size.
    assert pos * 4096 == round(pos * 4096)
    assert abs(pos - r.node.drives[0].pos_turns) <= 0.5 / 4096
    assert pos > 0.1


def test_direction_sign_and_gear_ratio_map_motor_to_wheel(rig: Callable[..., Rig]) -> None:
    drives = DrivesConfig(direction_left=-1, gear_ratio=2.0)
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0, vel_lag_tau_s=None, accel_limit_turns_per_s2=None),
            drives=drives)
    r.advance(0.0)
    r.arm()
    stream(r, 0.0, 1.0, 0.01, (-1.0, 1.0))
    # Motor 1 turn/s through a 2:1 gear is 0.5 wheel turn/s = pi rad/s; the left motor is mirrored.
    wl, wr = r.node.wheel_speeds_radps
    assert wl == pytest.approx(math.pi) and wr == pytest.approx(math.pi)
    x, y, theta = r.node.pose
    # Straight ahead: pi rad/s * 0.05 m = 0.05 pi m/s for 1 s (no lag, no acceleration limit:
    # the speed jumps to the setpoint the moment the first one is handled).
    assert x == pytest.approx(0.05 * math.pi, abs=1e-12) and y == 0.0 and theta == 0.0


def test_equal_commands_drive_straight_and_opposite_ones_spin(rig: Callable[..., Rig]) -> None:
    straight, spin = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0)), \
        rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    for r, vel in ((straight, (1.0, 1.0)), (spin, (-0.5, 0.5))):
        r.advance(0.0)
        r.arm()
        stream(r, 0.0, 2.0, 0.01, vel)
    x, y, theta = straight.node.pose
    assert x > 0.5 and y == 0.0 and theta == 0.0
    x, y, theta = spin.node.pose
    # Wheels at +-0.5 turn/s = +-pi rad/s, +-0.05 pi m/s: w = 0.1 pi / 0.3 rad/s, 2 pi / 3 rad in 2 s,
    # a little less for the spin-up (lag and acceleration limit, about 0.03 s).
    assert x == pytest.approx(0.0, abs=1e-12) and y == pytest.approx(0.0, abs=1e-12)
    assert 2 * math.pi / 3 * (1 - 0.03 / 2) < theta < 2 * math.pi / 3


def test_command_intervals_are_measured_per_drive(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm()
    stream(r, 0.0, 0.5, 0.02, (0.1, 0.1))
    left, right = r.node.stats.command_intervals_s
    # 25 setpoints per drive at t = 0, 0.02, ..., 0.48: 24 intervals of 0.02 s.
    assert len(left) == 24 and len(right) == 24
    assert all(dt == pytest.approx(0.02) for dt in left + right)
    assert r.node.summary()["set_input_vel_frames"] == [25, 25]


# ---------------------------------------------------------------- bad input, hook, battery

def test_malformed_and_foreign_frames_are_counted_never_raised(rig: Callable[..., Rig]) -> None:
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm(LEFT)
    r.send(r.codec.set_input_vel(LEFT, 0.5))
    nan = can.Message(arbitration_id=LEFT << 5 | 0x0D, data=struct.pack("<ff", math.nan, 0.0),
                      is_extended_id=False)
    rtr = can.Message(arbitration_id=LEFT << 5 | 0x0D, is_remote_frame=True, dlc=8, is_extended_id=False)
    other_node = can.Message(arbitration_id=9 << 5 | 0x0D, data=bytes(8), is_extended_id=False)
    extended = can.Message(arbitration_id=0x1ABCDE, data=bytes(8), is_extended_id=True)
    r.send(nan, rtr, other_node, extended)
    r.advance(0.1)
    s = r.node.stats
    assert s.frames_rejected == 2 and s.frames_ignored == 2
    assert r.node.drives[0].input_vel_turns_per_s == 0.5


def test_short_setpoint_frame_is_taken_with_the_bytes_left_out_as_zero(rig: Callable[..., Rig]) -> None:
    # As ODrive's firmware reads it: a 4-byte Set_Input_Vel carries input_vel; the torque
    # feed-forward it leaves out reads 0. 1.25 = 0x3FA00000 -> 00 00 a0 3f.
    r = rig(emu=EmulatorConfig(closed_loop_entry_delay_s=0.0))
    r.advance(0.0)
    r.arm(LEFT)
    r.send(r.codec.set_input_vel(LEFT, 0.5, 0.25))
    r.send(can.Message(arbitration_id=LEFT << 5 | 0x0D, data=bytes.fromhex("0000a03f"), is_extended_id=False))
    r.advance(0.1)
    d = r.node.drives[0]
    assert (d.input_vel_turns_per_s, d.input_torque_nm) == (1.25, 0.0)
    assert r.node.stats.frames_rejected == 0


def test_frame_hook_sees_every_frame_sent_and_handled(rig: Callable[..., Rig]) -> None:
    seen: list[tuple[float, int, bool]] = []
    r = rig(hook=lambda t, m, sent: seen.append((t, m.arbitration_id, sent)))
    r.advance(0.0)
    r.send(r.codec.set_input_vel(LEFT, 0.0))
    r.advance(0.05)
    r.send(r.codec.request(RIGHT, Cmd.GET_ENCODER_ESTIMATES))
    got = r.advance(0.1)
    sent = [(t, a) for t, a, s in seen if s]
    handled = [(t, a) for t, a, s in seen if not s]
    assert len(sent) == len(r.received) == r.node.stats.frames_tx
    assert [round(t, 9) for t, _ in sent] == [round(m.timestamp, 9) for m in r.received]
    assert handled == [(0.0, LEFT << 5 | 0x0D), (0.05, RIGHT << 5 | 0x09)]
    assert got


def test_bus_voltage_sags_with_current(rig: Callable[..., Rig]) -> None:
    emu = EmulatorConfig(closed_loop_entry_delay_s=0.0, battery_voltage_v=24.0, battery_resistance_ohm=0.5,
                         bus_current_idle_a=0.1, bus_current_per_turn_per_s_a=1.0,
                         bus_current_per_turn_per_s2_a=0.0, bus_voltage_period_s=0.1)
    r = rig(emu=emu)
    r.advance(0.0)
    r.arm()
    stream(r, 0.0, 1.0, 0.01, (2.0, 2.0))
    v = r.decoded(r.received, Cmd.GET_BUS_VOLTAGE_CURRENT, LEFT)[-1][1].values
    # Each drive: 0.1 + 1.0 * 2 = 2.1 A; 24 - 0.5 * 4.2 = 21.9 V.
    assert v["bus_voltage"] == pytest.approx(21.9, abs=1e-5)
    assert v["bus_current"] == pytest.approx(2.1, abs=1e-5)


# ---------------------------------------------------------------- determinism

def trajectory(rig: Callable[..., Rig], seed: int, emu: EmulatorConfig) -> list[tuple[float, ...]]:
    r = rig(emu=emu, seed=seed)
    r.advance(0.0)
    r.arm()
    poses = []
    for k in range(200):
        r.advance(0.01 * k)
        r.send(r.codec.set_input_vel(LEFT, 1.0 + 0.5 * math.sin(0.05 * k)), r.codec.set_input_vel(RIGHT, 1.2))
        poses.append(r.node.pose)
    poses.append(tuple(bytes(m.data) for m in r.received))  # type: ignore[arg-type]
    return poses


def test_same_seed_gives_the_same_trajectory_and_frames(rig: Callable[..., Rig]) -> None:
    noisy = EmulatorConfig(encoder_pos_noise_counts=2.0, encoder_vel_noise_turns_per_s=0.01, slip_noise=0.02)
    assert trajectory(rig, 5, noisy) == trajectory(rig, 5, noisy)


def test_different_seed_differs_when_noise_is_on(rig: Callable[..., Rig]) -> None:
    noisy = EmulatorConfig(encoder_pos_noise_counts=2.0, slip_noise=0.02)
    a, b = trajectory(rig, 5, noisy), trajectory(rig, 6, noisy)
    assert a[-2] != b[-2] and a[-1] != b[-1]


def test_seed_does_not_matter_when_noise_is_off(rig: Callable[..., Rig]) -> None:
    assert trajectory(rig, 5, EmulatorConfig()) == trajectory(rig, 6, EmulatorConfig())


# ---------------------------------------------------------------- wall time

@pytest.mark.wall
def test_run_realtime_in_a_thread_sends_heartbeats_and_stops(rig: Callable[..., Rig]) -> None:
    r = rig()
    stop = threading.Event()
    th = threading.Thread(target=r.node.run_realtime, args=(stop,), daemon=True)
    th.start()
    time.sleep(0.35)
    stop.set()
    th.join(timeout=2.0)
    assert not th.is_alive()
    hb = 0
    while (m := r.host.recv(timeout=0)) is not None:
        hb += m.arbitration_id == (LEFT << 5 | 0x01)
    # The node followed the wall clock (loosely: the machine may be loaded) and sent one
    # heartbeat per 0.1 s of its time, the first at 0.
    assert 0.2 < r.node.time_s < 1.0
    assert hb == math.floor(r.node.time_s / 0.1 + 1e-9) + 1


def test_emulator_config_rejects_bad_values() -> None:
    from firmware_model.errors import ParameterError

    with pytest.raises(ParameterError) as exc:
        EmulatorConfig(substep_s=0.0, heartbeat_period_s=-1.0, watchdog_feed_policy="sometimes",
                       slip_ratio=(0.5, 1.5))
    keys = {k for k, _ in exc.value.violations}
    assert {"substep_s", "heartbeat_period_s", "watchdog_feed_policy", "slip_ratio[1]"} <= keys  # the bad element
    assert dataclasses.replace(EmulatorConfig(), substep_s=0.002).substep_s == 0.002
