"""DriveAxis: state machine, watchdog, limits, wheel dynamics, encoder (no bus)."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from firmware_model.errors import ParameterError
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import (
    AXIS_STATE_CLOSED_LOOP_CONTROL,
    AXIS_STATE_FULL_CALIBRATION_SEQUENCE,
    AXIS_STATE_IDLE,
    CONTROLLER_ERROR_OVERSPEED,
    INPUT_MODE_PASSTHROUGH,
    INPUT_MODE_VEL_RAMP,
    PROCEDURE_BUSY,
    PROCEDURE_INVALID_STATE,
    PROCEDURE_NOT_CALIBRATED,
    PROCEDURE_SUCCESS,
)

H = 0.001  # the default sub-step


def make(profile: str = "odrive-0.6", *, watchdog_timeout_s: float | None = None,
         **changes: object) -> DriveAxis:
    cfg = dataclasses.replace(EmulatorConfig(), **changes)  # type: ignore[arg-type]
    return DriveAxis(cfg, profile, random.Random(0), watchdog_timeout_s=watchdog_timeout_s)


def armed(profile: str = "odrive-0.6", **changes: object) -> DriveAxis:
    d = make(profile, closed_loop_entry_delay_s=0.0, **changes)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    assert d.armed
    return d


# ---------------------------------------------------------------- state machine

def test_closed_loop_request_enters_after_entry_delay() -> None:
    d = make(closed_loop_entry_delay_s=0.05)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 100)
    # 0.05 s at 1 ms sub-steps is 50 ticks: due at tick 150, BUSY until then.
    assert d.next_event_tick() == 150
    d.on_tick(149)
    assert d.state == AXIS_STATE_IDLE and d.procedure_result == PROCEDURE_BUSY
    d.on_tick(150)
    assert d.state == AXIS_STATE_CLOSED_LOOP_CONTROL and d.procedure_result == PROCEDURE_SUCCESS


def test_idle_request_during_entry_delay_cancels_it() -> None:
    d = make(closed_loop_entry_delay_s=0.05)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    d.request_state(AXIS_STATE_IDLE, 10)
    d.on_tick(60)
    assert d.state == AXIS_STATE_IDLE and d.next_event_tick() is None


@pytest.mark.parametrize("profile", ["odrive-0.6", "odrive-0.5.6"])
def test_closed_loop_request_with_latched_error_is_refused(profile: str) -> None:
    d = make(profile, closed_loop_entry_delay_s=0.0)
    d.estop()
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    assert d.state == AXIS_STATE_IDLE and d.refused_requests == 1
    if profile == "odrive-0.6":
        assert d.procedure_result == PROCEDURE_INVALID_STATE
    else:  # 0.5.6 flags the refusal in the axis word: INVALID_STATE 0x1 next to ESTOP 0x4000
        assert d.axis_error == 0x4000 | 0x1


def test_uncalibrated_drive_refuses_closed_loop_until_calibrated() -> None:
    d = make(calibrated=False, calibration_duration_s=0.5, closed_loop_entry_delay_s=0.0)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    assert d.state == AXIS_STATE_IDLE and d.procedure_result == PROCEDURE_NOT_CALIBRATED
    d.request_state(AXIS_STATE_FULL_CALIBRATION_SEQUENCE, 0)
    assert d.state == AXIS_STATE_FULL_CALIBRATION_SEQUENCE and d.procedure_result == PROCEDURE_BUSY
    d.on_tick(500)  # 0.5 s = 500 ticks
    assert d.state == AXIS_STATE_IDLE and d.calibrated and d.procedure_result == PROCEDURE_SUCCESS
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 501)
    assert d.armed


@pytest.mark.parametrize("profile, bit", [("odrive-0.6", 0x02000000), ("odrive-0.5.6", 0x4000)])
def test_estop_latches_until_clear_errors(profile: str, bit: int) -> None:
    d = armed(profile)
    d.set_input_vel(1.0, 0.0)
    d.run(10)
    d.estop()
    assert d.state == AXIS_STATE_IDLE and d.axis_error == bit
    d.run(1000)
    assert d.axis_error == bit  # latched: time does not clear it
    d.clear_errors()
    assert d.axis_error == 0 and d.disarm_reason == 0
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    assert d.armed


def test_injected_persistent_fault_survives_clear_errors_until_its_end() -> None:
    d = armed()
    d.raise_fault(0, persistent=True)  # 0 = the 0.6 default DRV_FAULT 0x20
    assert d.axis_error == 0x20 and not d.armed
    d.clear_errors()
    assert d.axis_error == 0x20
    d.end_persistent_fault()
    d.clear_errors()
    assert d.axis_error == 0


def test_silent_idle_disarms_with_error_word_zero() -> None:
    d = armed()
    d.silent_idle()
    assert d.state == AXIS_STATE_IDLE and d.axis_error == 0 and d.disarm_reason == 0


# ---------------------------------------------------------------- watchdog

@pytest.mark.parametrize("profile, bit", [("odrive-0.6", 0x01000000), ("odrive-0.5.6", 0x800)])
def test_watchdog_expires_timeout_after_last_feed(profile: str, bit: int) -> None:
    d = make(profile, watchdog_timeout_s=0.25, closed_loop_entry_delay_s=0.0)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)  # entering closed loop feeds it once
    d.frame_received(100, is_setpoint=True)
    # 0.25 s = 250 ticks after the feed at tick 100.
    assert d.next_event_tick() == 350
    d.on_tick(349)
    assert d.armed
    d.on_tick(350)
    assert d.state == AXIS_STATE_IDLE and d.axis_error == bit and d.watchdog_trips == 1


def test_watchdog_setpoints_only_is_not_fed_by_other_frames() -> None:
    d = make(watchdog_timeout_s=0.1, closed_loop_entry_delay_s=0.0, watchdog_feed_policy="setpoints_only")
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    d.frame_received(50, is_setpoint=False)
    assert d.next_event_tick() == 100  # still the feed on entry: tick 0 + 100


def test_watchdog_by_default_is_fed_by_any_frame_as_odrive_firmware() -> None:
    d = make(watchdog_timeout_s=0.1, closed_loop_entry_delay_s=0.0)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    d.frame_received(50, is_setpoint=False)
    assert d.next_event_tick() == 150


def test_watchdog_off_never_trips() -> None:
    d = armed()
    assert d.next_event_tick() is None
    d.on_tick(10**7)
    assert d.armed


# ---------------------------------------------------------------- limits

def test_input_beyond_vel_limit_is_clamped() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None)
    d.set_limits(1.0, 10.0)
    d.set_input_vel(3.0, 0.0)
    d.run(100)
    assert d.vel_turns_per_s == 1.0 and d.armed


@pytest.mark.parametrize("profile", ["odrive-0.6", "odrive-0.5.6"])
def test_overspeed_above_tolerance_times_limit_faults(profile: str) -> None:
    d = armed(profile, vel_lag_tau_s=None, accel_limit_turns_per_s2=None)
    d.set_input_vel(2.0, 0.0)
    d.run(10)
    # Lowering the limit to 1.5 leaves |vel| = 2.0 > 1.2 * 1.5 = 1.8: overspeed on the next sub-step.
    d.set_limits(1.5, 10.0)
    d.run(1)
    assert d.state == AXIS_STATE_IDLE
    if profile == "odrive-0.6":
        assert d.axis_error == 0x8000  # VELOCITY_LIMIT_VIOLATION
    else:
        assert d.axis_error == 0x200 and d.controller_error == CONTROLLER_ERROR_OVERSPEED


def test_speed_within_tolerance_of_lowered_limit_does_not_fault() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None)
    d.set_input_vel(2.0, 0.0)
    d.run(10)
    d.set_limits(1.7, 10.0)  # 2.0 <= 1.2 * 1.7 = 2.04
    d.run(5)
    assert d.armed and d.vel_turns_per_s == 1.7


def test_non_finite_inputs_are_refused_and_counted() -> None:
    d = armed()
    d.set_input_vel(0.5, 0.0)
    assert not d.set_input_vel(math.nan, 0.0)
    assert not d.set_limits(math.inf, 10.0)
    assert not d.set_limits(-1.0, 10.0)
    assert d.input_vel_turns_per_s == 0.5 and d.vel_limit_turns_per_s == 2.0 and d.rejected_inputs == 3


# ---------------------------------------------------------------- dynamics

def test_first_order_lag_reaches_one_minus_inverse_e_after_tau() -> None:
    d = armed(vel_lag_tau_s=0.02, accel_limit_turns_per_s2=None)
    d.set_input_vel(1.0, 0.0)
    d.run(20)
    # Exact discretisation: v_k = 1 - (1 - alpha)^k = 1 - exp(-k h / tau); k h = tau = 0.02 s.
    assert d.vel_turns_per_s == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)


def test_acceleration_limit_gives_a_linear_ramp() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=20.0)
    d.set_input_vel(1.5, 0.0)
    d.run(50)
    # 20 turns/s^2 for 0.05 s = 1.0 turns/s, below the 1.5 target.
    assert d.vel_turns_per_s == pytest.approx(1.0, abs=1e-12)
    d.run(100)
    assert d.vel_turns_per_s == 1.5


def test_vel_ramp_mode_ramps_the_setpoint_at_the_ramp_rate() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None, vel_ramp_rate_turns_per_s2=1.0)
    d.set_controller_mode(2, INPUT_MODE_VEL_RAMP)
    d.set_input_vel(1.0, 0.0)
    d.run(500)
    # 1 turn/s^2 for 0.5 s.
    assert d.vel_turns_per_s == pytest.approx(0.5, abs=1e-9)
    d.set_controller_mode(2, INPUT_MODE_PASSTHROUGH)
    d.run(1)
    assert d.vel_turns_per_s == 1.0


def test_unsupported_mode_holds_zero_speed_and_is_counted() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None)
    d.set_controller_mode(1, 1)  # TORQUE_CONTROL + PASSTHROUGH: not modelled
    d.set_input_vel(1.0, 0.0)
    d.run(10)
    assert d.vel_turns_per_s == 0.0 and not d.mode_supported and d.unsupported_mode_steps == 10


def test_disarmed_wheel_coasts_down_at_idle_decel() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None, idle_decel_turns_per_s2=10.0)
    d.set_input_vel(1.0, 0.0)
    d.run(1)
    d.request_state(AXIS_STATE_IDLE, 1)
    d.run(50)
    # 10 turns/s^2 for 0.05 s takes 0.5 off 1.0.
    assert d.vel_turns_per_s == pytest.approx(0.5, abs=1e-12)
    d.run(50)
    assert d.vel_turns_per_s == 0.0 and d.at_rest


def test_position_is_the_trapezoid_integral_of_velocity() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=10.0)
    d.set_input_vel(1.0, 0.0)
    means = d.run(200)
    # A ramp at 10 turns/s^2 to 1 turn/s takes 0.1 s (0.05 turns), then 0.1 s at 1 turn/s (0.1 turns).
    assert d.pos_turns == pytest.approx(0.15, abs=1e-12)
    assert sum(means) * H == pytest.approx(d.pos_turns, abs=1e-15)


# ---------------------------------------------------------------- encoder

def test_encoder_position_is_quantised_to_counts() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None, counts_per_turn=8192)
    d.set_input_vel(0.123456, 0.0)
    d.run(777)
    pos, vel = d.encoder_estimates()
    counts = pos * 8192
    assert counts == round(counts)
    assert abs(pos - d.pos_turns) <= 0.5 / 8192
    assert vel == d.vel_turns_per_s


def test_encoder_without_quantisation_reports_the_true_position() -> None:
    d = armed(counts_per_turn=None)
    d.set_input_vel(0.3, 0.0)
    d.run(100)
    assert d.encoder_estimates() == (d.pos_turns, d.vel_turns_per_s)


def test_encoder_noise_needs_counts_per_turn() -> None:
    with pytest.raises(ParameterError, match="encoder_pos_noise_counts"):
        EmulatorConfig(counts_per_turn=None, encoder_pos_noise_counts=1.0)


class _SubclassedRandom(random.Random):
    def gauss(self, mu: float = 0.0, sigma: float = 1.0) -> float:
        return super().gauss(mu, sigma)


@pytest.mark.parametrize("noise", [(1.5, 0.01), (2.0, 0.0), (0.0, 0.02), (0.0, 0.0)])
@pytest.mark.parametrize("draws_before", [0, 1])
@pytest.mark.parametrize("generator", [random.Random, _SubclassedRandom])
def test_encoder_noise_is_that_of_random_gauss_bit_for_bit(noise: tuple[float, float], draws_before: int,
                                                          generator: type[random.Random]) -> None:
    # The pair drawn inline (both noises, random.Random's own gauss, nothing left in gauss_next) and
    # the draws one by one (the rest): the floats of rng.gauss and the generator state it leaves.
    pos_noise, vel_noise = noise
    cfg = dataclasses.replace(EmulatorConfig(), encoder_pos_noise_counts=pos_noise,
                              encoder_vel_noise_turns_per_s=vel_noise)
    rng, twin = generator(4), generator(4)
    for _ in range(draws_before):
        rng.gauss()
        twin.gauss()
    d = DriveAxis(cfg, "odrive-0.6", rng, watchdog_timeout_s=None)
    cpr = cfg.counts_per_turn
    assert cpr is not None
    feed = random.Random(9)
    for _ in range(50):
        d.pos_turns, d.vel_turns_per_s = feed.uniform(-50.0, 50.0), feed.uniform(-10.0, 10.0)
        pos, vel = d.pos_turns - d.pos_offset_turns, d.vel_turns_per_s
        if pos_noise:
            pos += twin.gauss(0.0, pos_noise) / cpr
        if vel_noise:
            vel += twin.gauss(0.0, vel_noise)
        assert d.encoder_estimates() == (round(pos * cpr) / cpr, vel)
        assert rng.getstate() == twin.getstate()


def test_bus_current_grows_with_speed_while_armed() -> None:
    d = armed(vel_lag_tau_s=None, accel_limit_turns_per_s2=None, bus_current_idle_a=0.1,
              bus_current_per_turn_per_s_a=0.5, bus_current_per_turn_per_s2_a=0.0)
    idle = d.bus_current_a()
    d.set_input_vel(-2.0, 0.0)
    d.run(5)
    # 0.1 A + 0.5 A per turn/s * |-2| turns/s.
    assert idle == 0.1 and d.bus_current_a() == pytest.approx(1.1)
