"""The emulator's closed-form integration: a wheel's plan, the robot's path, and their limit.

Closed forms derived by hand in the comments; the stepped integration
(``integration = "substeps"``) converges to them as its step shrinks.
"""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from firmware_model.plant import exact_step
from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import path, wheel_motion
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, INPUT_MODE_VEL_RAMP
from hil_sim.emulator.robot import RobotBody

TAU = 0.01
A = 20.0


def _plan(v0: float, sp0: float, target: float, *, ramp: float | None = None, tau: float | None = TAU,
          accel: float | None = A) -> list[wheel_motion.Segment]:
    out: list[wheel_motion.Segment] = []
    wheel_motion.plan(v0, sp0, target, ramp_rate=ramp, tau_s=tau, accel_limit=accel, out=out)
    return out


def _velocity(segments: list[wheel_motion.Segment], t_s: float, tau: float | None = TAU) -> float:
    for d, c0, c1, c2 in segments:
        if t_s <= d:
            return wheel_motion.at(c0, c1, c2, t_s, tau)[1]
        t_s -= d
    raise AssertionError("the last phase is open-ended")


# ---------------------------------------------------------------- a wheel's plan

def test_small_step_is_one_open_lag_phase() -> None:
    segs = _plan(1.0, 1.0, 1.1)
    # |1.1 - 1.0| = 0.1 <= A tau = 0.2: the lag alone, v = 1.1 - 0.1 exp(-t / tau), for ever.
    assert segs == [(math.inf, 1.1, 0.0, pytest.approx(-0.1))]
    assert _velocity(segs, TAU) == pytest.approx(1.1 - 0.1 / math.e, abs=1e-15)


def test_large_step_is_acceleration_limited_until_the_lag_band() -> None:
    segs = _plan(0.0, 0.0, 1.5)
    # e = 1.5 > A tau = 0.2: v = 20 t until e = 0.2, at t1 = 1.3 / 20 = 0.065 s (v = 1.3);
    # then the lag: v = 1.5 - 0.2 exp(-(t - t1) / tau).
    assert len(segs) == 2
    assert segs[0] == (pytest.approx(0.065), 0.0, A, 0.0)
    assert segs[1] == (math.inf, 1.5, 0.0, pytest.approx(-0.2))
    assert _velocity(segs, 0.065 + 2 * TAU) == pytest.approx(1.5 - 0.2 * math.exp(-2.0), abs=1e-12)
    # The acceleration is continuous at the switch: A = 0.2 / tau.
    assert wheel_motion.at(*segs[1][1:], 0.0, TAU)[2] == pytest.approx(A)


def test_vel_ramp_setpoint_is_followed_with_a_lag_of_rate_times_tau() -> None:
    out: list[wheel_motion.Segment] = []
    ramp = wheel_motion.plan(0.0, 0.0, 1.0, ramp_rate=1.0, tau_s=TAU, accel_limit=A, out=out)
    # sp = t for 1 s; e = sp - v obeys de/dt = 1 - e / tau: e = tau (1 - exp(-t / tau)),
    # v = t - tau + tau exp(-t / tau); after the ramp the lag closes on 1.0.
    assert ramp.duration_s == pytest.approx(1.0) and ramp.at(0.5) == pytest.approx(0.5)
    assert _velocity(out, 0.5) == pytest.approx(0.5 - TAU + TAU * math.exp(-50.0), abs=1e-12)
    assert _velocity(out, 1.0 + 5 * TAU) == pytest.approx(1.0 - TAU * math.exp(-5.0), rel=1e-9)


def test_ramp_faster_than_the_acceleration_limit_saturates() -> None:
    segs = _plan(0.0, 0.0, 1.0, ramp=50.0, tau=None)
    # No lag: v follows sp = 50 t at most at A = 20: v = 20 t throughout (sp reaches 1.0 at
    # 0.02 s, v at 0.05 s), then holds.
    assert _velocity(segs, 0.03, None) == pytest.approx(0.6, abs=1e-12)
    assert _velocity(segs, 0.06, None) == 1.0


def test_coasting_stops_at_speed_over_deceleration() -> None:
    out: list[wheel_motion.Segment] = []
    wheel_motion.coast(-1.0, 10.0, out)
    # From -1 turn/s at 10 turns/s^2: stopped after 0.1 s, then at rest for ever.
    assert out == [(0.1, -1.0, 10.0, 0.0), (math.inf, 0.0, 0.0, 0.0)]


# ---------------------------------------------------------------- the drive, exact vs stepped

def _drive(integration: str, h_s: float, **changes: object) -> DriveAxis:
    cfg = dataclasses.replace(EmulatorConfig(), integration=integration, substep_s=h_s,
                              closed_loop_entry_delay_s=0.0, **changes)  # type: ignore[arg-type]
    d = DriveAxis(cfg, "odrive-0.6", random.Random(0), watchdog_timeout_s=None)
    d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    return d


def _script(d: DriveAxis, per_ms: int, *, ramp: bool) -> list[tuple[float, float]]:
    """Setpoints held 37 ms each (accel-limited steps, lag steps, a reversal), then disarmed."""
    if ramp:
        d.set_controller_mode(2, INPUT_MODE_VEL_RAMP)
    states = []
    for u in (1.5, -0.3, 0.31, 0.3, 2.5, 0.0, 1.0, None):
        if u is None:
            d.request_state(AXIS_STATE_IDLE, 0)
        else:
            d.set_input_vel(u, 0.0)
        d.run(37 * per_ms)
        states.append((d.pos_turns, d.vel_turns_per_s))
    return states


@pytest.mark.parametrize("changes, ramp", [
    ({}, False), ({}, True), ({"vel_lag_tau_s": None}, False), ({"accel_limit_turns_per_s2": None}, False),
    ({"vel_ramp_rate_turns_per_s2": 50.0}, True), ({"vel_lag_tau_s": None, "accel_limit_turns_per_s2": None}, False),
])
def test_stepped_wheel_converges_to_the_closed_form(changes: dict[str, object], ramp: bool) -> None:
    exact = _script(_drive("exact", 1e-3, **changes), 1, ramp=ramp)

    def error(h_s: float) -> float:
        stepped = _script(_drive("substeps", h_s, **changes), round(1e-3 / h_s), ramp=ramp)
        return max(abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in zip(exact, stepped, strict=True))

    coarse, fine = error(1e-3), error(1e-4)
    # The stepped integration is first order at worst (a ramp's setpoint one step ahead, a
    # speed that jumps within a step): 10x finer steps, at least 5x closer to the closed form.
    assert fine < coarse / 5 and fine < 5e-3


def test_phases_spanning_events_are_one_motion_record_and_evaluation_does_not_depend_on_the_events() -> None:
    one, many = _drive("exact", 1e-3), _drive("exact", 1e-3)
    for d in (one, many):
        d.set_input_vel(1.2, 0.0)
    one.advance(200)
    for _ in range(20):
        many.advance(10)
    # One setpoint, 0.2 s: an acceleration-limited phase then the lag, the same records.
    assert [r[2] for r in one.take_motion()] == [r[2] for r in many.take_motion()]
    assert (many.pos_turns, many.vel_turns_per_s) == pytest.approx((one.pos_turns, one.vel_turns_per_s), abs=1e-15)


def _means_by_at(motion: list[tuple[float, float, wheel_motion.Phase]], tick0: int, n: int, h_s: float,
                 tau_s: float | None) -> list[float]:
    """wheel_motion.means as it was: each position through at(), on the phase of the first record
    ending at or after it."""
    out, i, last = [], 0, len(motion) - 1

    def pos(t: float) -> float:
        ph = motion[i][2]
        return ph[5] + wheel_motion.at(ph[2], ph[3], ph[4], t - ph[0], tau_s)[0]

    prev = pos(tick0 * h_s)
    for j in range(n):
        t = (tick0 + j + 1) * h_s
        while i < last and motion[i][1] < t:
            i += 1
        here = pos(t)
        out.append((here - prev) / h_s)
        prev = here
    return out


@pytest.mark.parametrize("tau", [TAU, 0.0137, None])
def test_sub_step_means_are_at_s_displacements_bit_for_bit(tau: float | None) -> None:
    # Random contiguous records (lag phases, ramps, coasting: c2 = 0), over random intervals
    # whose records change between sub-steps and on them: the inline displacement of means is at()'s.
    rng = random.Random(3)
    h = 1e-3
    for _ in range(300):
        tick0, n = rng.randrange(0, 50_000), rng.randrange(1, 40)
        t, end = tick0 * h, (tick0 + n) * h
        motion: list[tuple[float, float, wheel_motion.Phase]] = []
        while t < end:
            stop = min(end, t + rng.choice([rng.uniform(1e-4, 0.02), round(rng.uniform(1, 9)) * h]))
            start = t - rng.uniform(0.0, 0.05)
            c2 = rng.choice([0.0, rng.uniform(-2.0, 2.0)])
            ph = (start, math.inf, rng.choice([0.0, rng.uniform(-5, 5)]), rng.choice([0.0, rng.uniform(-30, 30)]),
                  c2, rng.choice([0.0, rng.uniform(-100, 100)]))
            motion.append((t, stop, ph))
            t = stop
        assert wheel_motion.means(motion, tick0, n, h, tau) == _means_by_at(motion, tick0, n, h, tau)


# ---------------------------------------------------------------- the robot's path

ROBOT = RobotConfig(wheel_radius_m=0.05, track_width_m=0.30)


def test_constant_speeds_move_along_the_arc_of_model_6() -> None:
    st = path.PathState(0.1, -0.2, 0.3)
    rest = (0.0, math.inf, 1.0, 0.0, 0.0, 0.0)
    right = (0.0, math.inf, 3.0, 0.0, 0.0, 0.0)
    path.move(st, [(0.0, 0.5, rest)], [(0.0, 0.5, right)], k_left=0.1, k_right=0.1, inv_track_m=1 / 0.3,
              tau_s=TAU)
    # v = (0.1 + 0.3) / 2 = 0.2 m/s, w = (0.3 - 0.1) / 0.3 rad/s, held for 0.5 s: Eq. (6).
    assert (st.x, st.y, st.th) == pytest.approx(exact_step(0.1, -0.2, 0.3, 0.2, 0.2 / 0.3, 0.5), abs=1e-15)


@pytest.mark.parametrize("pv, ev, pw, ew, d", [(0.3, 0.02, 0.5, -0.8, 0.01), (0.3, -0.1, 0.0, 3.0, 0.2),
                                               (-0.2, 0.05, 4.0, 10.0, 0.05), (0.0, 0.0, 2.0, 1.0, 1.0)])
def test_series_of_the_lag_and_quadrature_agree(pv: float, ev: float, pw: float, ew: float, d: float) -> None:
    series = path._series(0.4, d, pv, ev, pw, ew, TAU)  # noqa: SLF001 - the two integrators of one piece
    quad = path._quadrature(0.4, d, pv, 0.0, ev, pw, 0.0, ew, TAU)  # noqa: SLF001
    assert (series.real, series.imag) == pytest.approx(quad, abs=1e-15)


def _pair(integration: str, h_s: float, **changes: object) -> tuple[EmulatorConfig, list[DriveAxis]]:
    cfg = dataclasses.replace(EmulatorConfig(), integration=integration, substep_s=h_s,
                              closed_loop_entry_delay_s=0.0, **changes)  # type: ignore[arg-type]
    drives = [DriveAxis(cfg, "odrive-0.6", random.Random(0), watchdog_timeout_s=None) for _ in range(2)]
    for d in drives:
        d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    return cfg, drives


COMMANDS = ((1.5, 1.2), (-0.3, 0.8), (0.31, 0.3), (2.0, -2.0), (0.0, 0.1), (1.0, 1.0))
SCALE = (2 * math.pi, 2 * math.pi)  # motor turns/s -> wheel rad/s, no gear


def _exact_path(ramp: bool, splits: int, **changes: object) -> tuple[float, float, float]:
    cfg, drives = _pair("exact", 1e-3, **changes)
    if ramp:
        for d in drives:
            d.set_controller_mode(2, INPUT_MODE_VEL_RAMP)
    body = RobotBody(ROBOT, cfg, random.Random(1))
    for left, right in COMMANDS:
        drives[0].set_input_vel(left, 0.0)
        drives[1].set_input_vel(right, 0.0)
        for _ in range(splits):
            for d in drives:
                d.advance(36 // splits)
            body.move(drives[0].take_motion(), drives[1].take_motion(), scale=SCALE, tau_s=cfg.vel_lag_tau_s)
    return body.pose


def _stepped_path(ramp: bool, h_s: float, **changes: object) -> tuple[float, float, float]:
    cfg, drives = _pair("substeps", h_s, **changes)
    if ramp:
        for d in drives:
            d.set_controller_mode(2, INPUT_MODE_VEL_RAMP)
    body = RobotBody(ROBOT, cfg, random.Random(1))
    n = round(0.036 / h_s)
    for left, right in COMMANDS:
        drives[0].set_input_vel(left, 0.0)
        drives[1].set_input_vel(right, 0.0)
        body.run(drives[0].run(n), drives[1].run(n), h_s, scale=SCALE)
    return body.pose


@pytest.mark.parametrize("changes, ramp", [({}, False), ({}, True), ({"vel_lag_tau_s": None}, False),
                                           ({"vel_lag_tau_s": 0.2}, False)])
def test_exact_path_is_the_limit_of_the_stepped_one(changes: dict[str, object], ramp: bool) -> None:
    exact = _exact_path(ramp, 1, **changes)

    def error(h_s: float) -> float:
        return max(abs(a - b) for a, b in zip(exact, _stepped_path(ramp, h_s, **changes), strict=True))

    coarse, fine = error(1e-3), error(1e-4)
    assert fine < coarse / 5 and fine < 1e-4


def test_exact_path_does_not_depend_on_how_often_it_is_read() -> None:
    # Moving the robot once per setpoint or six times per setpoint: the same path to rounding
    # (each piece is integrated exactly; only where it is cut differs).
    assert _exact_path(True, 6) == pytest.approx(_exact_path(True, 1), abs=1e-15)
    assert _exact_path(False, 6) == pytest.approx(_exact_path(False, 1), abs=1e-15)
