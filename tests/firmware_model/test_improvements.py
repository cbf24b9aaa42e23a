"""Tests of the improvements to the paper's controller: local origin, re-join, time scaling."""

from __future__ import annotations

import math
import random

import pytest

from firmware_model.controller_api import ControlOutput, make_controller
from firmware_model.controller_config import ControllerConfig
from firmware_model.improvements import ImprovedPaperController
from firmware_model.improvements.clock import (
    arc_fraction,
    feedforward_rate_caps,
    feedforward_wheels,
    pose_at,
)
from firmware_model.improvements.governor import budget_excess
from firmware_model.improvements.rejoin import MAX_PLAN_STEPS, plan_rejoin
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.paper_controller import PaperController
from firmware_model.plant import exact_step
from firmware_model.reference import Reference, build_reference, initial_pose
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig

ALL = dict(local_origin=True, rejoin=True, time_scaling=True)
SQUARE = ScenarioConfig(kind="waypoints", corner_radius_m=0.05, duration_s=20.0,
                        waypoints=((0.0, 0.0), (1.5, 0.0), (1.5, 1.5), (0.0, 1.5), (0.0, 0.0)))


def run(cfg: ControllerConfig, scenario: ScenarioConfig, robot: RobotConfig | None = None,
        reference: Reference | None = None) -> tuple[Reference, list, list[ControlOutput], list]:
    """Closed loop with the exact plant (6), through the wheel limiter when a robot is given."""
    ref = reference or build_reference(scenario, cfg.period_s)
    ctrl = make_controller(cfg, robot)
    pose = initial_pose(scenario, ref)
    ctrl.reset(*pose)
    limiter = WheelLimiter.from_robot(robot) if robot is not None else None
    poses, outs, demands = [], [], []
    for k in range(ref.n_steps):
        poses.append(pose)
        out = ctrl.step(k, *pose, ref)
        outs.append(out)
        u1, u2 = out.u1_mps, out.u2_radps
        if robot is not None and limiter is not None:
            wl, wr = body_to_wheels(u1, u2, robot)
            demands.append(max(abs(wl), abs(wr)))
            lim = limiter.limit(wl, wr, cfg.period_s)
            u1, u2 = wheels_to_body(lim.left_radps, lim.right_radps, robot)
        ctrl.applied(u1, u2)
        pose = exact_step(*pose, u1, u2, cfg.period_s)
    return ref, poses, outs, demands


def test_switches_off_give_the_paper_controller_itself() -> None:
    assert type(make_controller(ControllerConfig.as_published())) is PaperController
    for key in ALL:
        assert isinstance(make_controller(ControllerConfig.as_published(**{key: True})), ImprovedPaperController)


# ------------------------------------------------------------------ clock

def test_arc_fraction_is_f_on_a_straight_and_continuous_at_the_series_switch() -> None:
    # sin(f h) / sin(h) -> f as h -> 0; the series (|h| < 1e-3) and the closed
    # form meet to rounding.
    assert arc_fraction(0.3, 0.0) == 0.3
    for f in (0.1, 0.5, 0.9):
        a, b = arc_fraction(f, 2e-3 - 1e-12), arc_fraction(f, 2e-3 + 1e-12)
        assert a == pytest.approx(b, rel=1e-12)
        assert arc_fraction(f, 0.7) == pytest.approx(math.sin(0.35 * f) / math.sin(0.35), rel=1e-15)


def test_pose_at_is_the_sample_at_integers_and_on_the_circle_between() -> None:
    # The samples of a circle are exact chords, so arc interpolation stays on
    # the circle (distance R from the centre (0, R)) with the tangent heading.
    R = 1.0
    ref = build_reference(ScenarioConfig(kind="circle", radius_m=R, duration_s=5.0), 0.1)
    assert pose_at(ref, 7.0) == ref.pose(7)
    for s in (0.25, 3.5, 12.9):
        x, y, th = pose_at(ref, s)
        assert math.hypot(x, y - R) == pytest.approx(R, abs=1e-12)
        assert th == pytest.approx(0.3 * 0.1 * s / R, abs=1e-12)  # w t, t = s T


def test_feedforward_caps_keep_the_feedforward_within_the_speed_limit() -> None:
    ref = build_reference(SQUARE, 0.05)
    robot = RobotConfig()
    caps, dr = feedforward_rate_caps(ref, robot.wheel_radius_m, robot.track_width_m,
                                     robot.max_wheel_speed_radps, robot.max_wheel_accel_radps2, 1.0)
    left, right = feedforward_wheels(ref, robot.wheel_radius_m, robot.track_width_m)
    assert 0.0 < dr <= 1.0
    assert all(0.0 <= c <= 1.0 for c in caps)
    # The 5 cm corners need 0.3/0.05 = 6 rad/s of turn: a wheel at 24 rad/s at
    # rate 1, so the clock must slow to at most 12/24 there.
    assert max(max(abs(a), abs(b)) for a, b in zip(left, right, strict=True)) > 20.0
    assert min(caps) <= 0.5
    for c, a, b in zip(caps, left, right, strict=True):
        assert c * max(abs(a), abs(b)) <= robot.max_wheel_speed_radps + 1e-9
    for i in range(len(caps) - 1):        # the backward pass: slow down before, not in
        assert caps[i] <= caps[i + 1] + dr / max(caps[i + 1], dr) + 1e-12


# ------------------------------------------------------------------ governor

Terms = list[tuple[float, float, float]]


def budget_terms(out: ControlOutput, w2_next: float, prev_wheels: tuple[float, float],
                 robot: RobotConfig, margin: float, period_s: float) -> Terms:
    """The budget of governor.budget_excess, term by term: ``(value, centre, bound)``."""
    r, hb = robot.wheel_radius_m, 0.5 * robot.track_width_m
    u1, u2 = out.u1_mps, out.u2_radps
    wl, wr = (u1 - u2 * hb) / r, (u1 + u2 * hb) / r
    terms: Terms = []
    vmax = robot.max_wheel_speed_radps
    if vmax is not None:
        lim = margin * vmax
        terms += [(wl, 0.0, lim), (wr, 0.0, lim),
                  ((u1 - w2_next * hb) / r, 0.0, lim), ((u1 + w2_next * hb) / r, 0.0, lim)]
    amax = robot.max_wheel_accel_radps2
    if amax is not None:
        step = margin * amax * period_s
        pl, pr = prev_wheels
        terms += [(wl, pl, step), (wr, pr, step), (w2_next * hb / r, u2 * hb / r, step)]
    return terms


def excess(terms: Terms) -> float:
    """Worst relative excess over the budget; ``<= 0`` fits."""
    return max((abs(v - c) - b) / b for v, c, b in terms) if terms else -1.0


def test_budget_excess_is_the_worst_term() -> None:
    rng = random.Random(3)
    robot = RobotConfig()
    for _ in range(500):
        out = ControlOutput(rng.uniform(-1, 1), rng.uniform(-5, 5), "full", 0.0, 0.0, 0.0, False)
        w2, prev = rng.uniform(-5, 5), (rng.uniform(-12, 12), rng.uniform(-12, 12))
        terms = budget_terms(out, w2, prev, robot, 0.9, 0.05)
        assert budget_excess(out, w2, prev, robot, 0.9, 0.05) == pytest.approx(excess(terms), abs=1e-12)


# ------------------------------------------------------------------ local origin

def test_local_origin_makes_the_command_independent_of_where_the_world_origin_is() -> None:
    # The model (6) is translation invariant; with the local origin the law's
    # inputs are differences only, so moving the whole problem 100 m away
    # changes the commands by rounding alone (the paper's own first output
    # ybar1 is measured from the world origin and does change).
    cfg = ControllerConfig.as_published(period_s=0.05, local_origin=True)
    sc = ScenarioConfig(kind="figure8", duration_s=4.0, initial_offset_x2_m=0.02,
                        initial_offset_theta_rad=0.05)
    ref = build_reference(sc, cfg.period_s)
    far = Reference.from_samples(ref.kind, ref.period_s, ref.n_steps, ref.k_min,
                                 [x + 100.0 for x in ref.x1d], [y - 100.0 for y in ref.x2d], ref.thd)
    a, b = make_controller(cfg), make_controller(cfg)
    pose = initial_pose(sc, ref)
    a.reset(*pose)
    b.reset(pose[0] + 100.0, pose[1] - 100.0, pose[2])
    for k in range(ref.n_steps):
        oa = a.step(k, *pose, ref)
        ob = b.step(k, pose[0] + 100.0, pose[1] - 100.0, pose[2], far)
        assert ob.u1_mps == pytest.approx(oa.u1_mps, abs=1e-9)
        assert ob.u2_radps == pytest.approx(oa.u2_radps, abs=1e-9)
        pose = exact_step(*pose, oa.u1_mps, oa.u2_radps, cfg.period_s)


def test_local_origin_keeps_exact_tracking_on_the_exact_plant() -> None:
    # Once the heading error is zero the frames' translation changes no output
    # error, so (12) drives the position error to rounding as without it.
    cfg = ControllerConfig.as_published(period_s=0.05, local_origin=True, poles_full_1=(0.3, 0.4))
    sc = ScenarioConfig(kind="circle", duration_s=15.0, initial_offset_x2_m=0.05)
    ref, poses, _, _ = run(cfg, sc)
    x, y, _ = poses[-1]
    xd, yd, _ = ref.pose(len(poses) - 1)
    assert math.hypot(x - xd, y - yd) < 1e-9


# ------------------------------------------------------------------ re-join

def test_rejoin_plan_starts_at_the_robot_and_ends_on_the_path() -> None:
    ref = build_reference(ScenarioConfig(kind="circle", duration_s=20.0), 0.05)
    robot_pose = (0.3, 0.25, 0.4)
    prev = (0.29, 0.25, 0.39)
    plan = plan_rejoin(ref, 6.0, *robot_pose, prev_pose=prev, next_theta_rad=0.41, s_prev=5.0,
                       s_next=7.0, lateral_accel_mps2=0.8, min_time_s=0.5)
    assert plan is not None
    # Positions are re-integrated backward from the last sample (on the path),
    # so the start is the robot's pose up to that drift, the headings exactly.
    assert plan.thd[:3] == (prev[2], robot_pose[2], 0.41)
    assert math.hypot(plan.x1d[1] - robot_pose[0], plan.x2d[1] - robot_pose[1]) < 1e-3
    end = plan.end
    assert plan.pose(ref, end) == pose_at(ref, end)
    last = (plan.x1d[-1], plan.x2d[-1], plan.thd[-1])
    for a, b in zip(last, pose_at(ref, end), strict=True):
        assert a == pytest.approx(b, abs=1e-12)
    # A trajectory of (6): each chord points along its mean heading.
    for i in range(1, len(plan.thd) - 1):
        dx, dy = plan.x1d[i + 1] - plan.x1d[i], plan.x2d[i + 1] - plan.x2d[i]
        g = 0.5 * (plan.thd[i] + plan.thd[i + 1])
        assert -dx * math.sin(g) + dy * math.cos(g) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("offset_m", [1e6, 1e300, -1e308])
def test_rejoin_plan_from_far_off_is_not_made_so_work_and_memory_stay_bounded(offset_m: float) -> None:
    # A plan's length grows with sqrt(offset): 1e6 m off at T = 0.05 s was 45,000 samples made in
    # one cycle (0.4 s), 1e300 planned until memory ran out (a hypothesis run grew to 23 GB).
    ref = build_reference(ScenarioConfig(kind="circle", duration_s=20.0), 0.05)
    plan = plan_rejoin(ref, 6.0, offset_m, 0.25, 0.4, prev_pose=(offset_m, 0.25, 0.39), next_theta_rad=0.41,
                       s_prev=5.0, s_next=7.0, lateral_accel_mps2=0.8, min_time_s=0.5)
    assert plan is None


def test_rejoin_plan_just_under_the_bound_is_made() -> None:
    # S = sqrt(H0'' d / a) / T steps (rejoin.py): the offset whose plan is 0.9 MAX_PLAN_STEPS long.
    period_s, accel = 0.05, 0.8
    d = (0.9 * MAX_PLAN_STEPS * period_s) ** 2 * accel / (10.0 * math.sqrt(3.0) / 3.0)
    ref = build_reference(ScenarioConfig(kind="line", duration_s=20.0), period_s)
    plan = plan_rejoin(ref, 6.0, 0.9, d, 0.0, prev_pose=(0.885, d, 0.0), next_theta_rad=0.0, s_prev=5.0,
                       s_next=7.0, lateral_accel_mps2=accel, min_time_s=0.5)
    assert plan is not None and 0.9 * MAX_PLAN_STEPS <= len(plan.sd) <= MAX_PLAN_STEPS + 5


@pytest.mark.parametrize("robot", [None, RobotConfig()], ids=["no robot", "robot"])
def test_improved_controller_from_a_pose_a_thousand_km_off_steps_in_bounded_time(robot: RobotConfig | None) -> None:
    cfg = ControllerConfig()
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=5.0), cfg.period_s)
    ctrl = make_controller(cfg, robot)
    assert isinstance(ctrl, ImprovedPaperController)
    ctrl.reset(0.0, 0.0, 0.0)
    out = ctrl.step(3, 1e6, 0.0, 0.0, ref)
    assert math.isfinite(out.u1_mps) and math.isfinite(out.u2_radps)
    assert ctrl._plan is None  # noqa: SLF001 - no plan of 45,000 samples


def test_rejoin_removes_the_lateral_offset_on_a_line() -> None:
    # Theorem 4.7 case 1: w_tilde alone keeps 0.3 m forever; the plan starts at
    # the robot and merges into the line, and the laws track it exactly.
    sc = ScenarioConfig(kind="line", duration_s=12.0, initial_offset_x2_m=0.3)
    _, poses_paper, _, _ = run(ControllerConfig.as_published(period_s=0.05), sc)
    _, poses, _, _ = run(ControllerConfig.as_published(period_s=0.05, rejoin=True), sc)
    assert abs(poses_paper[-1][1]) == pytest.approx(0.3, abs=1e-9)
    assert abs(poses[-1][1]) < 1e-6


def test_reported_reference_is_the_path_not_the_plan() -> None:
    # Honest errors: while a plan runs, reference_pose is still on the path.
    sc = ScenarioConfig(kind="line", duration_s=4.0, initial_offset_x2_m=0.3)
    ref, _, outs, _ = run(ControllerConfig.as_published(period_s=0.05, rejoin=True), sc)
    for k, out in enumerate(outs):
        assert out.reference_pose == ref.pose(k)
        assert out.reference_step == float(k)


# ------------------------------------------------------------------ time scaling

def test_time_scaling_keeps_the_wheels_within_the_limit_at_sharp_corners() -> None:
    # Without it the corners alone ask 24 rad/s of one wheel (see the caps test).
    robot = RobotConfig()
    cfg = ControllerConfig(period_s=0.05, **ALL)
    _, _, outs, demands = run(cfg, SQUARE, robot)
    _, _, _, raw = run(ControllerConfig.as_published(period_s=0.05), SQUARE, robot)
    assert max(raw) > robot.max_wheel_speed_radps
    assert max(demands) <= robot.max_wheel_speed_radps
    clocks = [o.reference_step for o in outs]
    assert all(b >= a for a, b in zip(clocks, clocks[1:], strict=False))      # never runs backwards
    assert clocks[-1] < len(outs) - 1                            # it fell behind time
    ref = build_reference(SQUARE, 0.05)
    for o in outs[::25]:
        assert o.reference_pose == pose_at(ref, o.reference_step)


def test_time_scaled_reference_is_tracked_exactly_once_the_clock_lands_on_samples() -> None:
    # The re-timed clock is one fixed sequence, and after the ramp from rest
    # it is nudged back onto the samples: (12) then holds again, and the
    # position error against the re-timed reference falls to rounding.
    robot = RobotConfig()
    cfg = ControllerConfig.as_published(period_s=0.05, time_scaling=True)
    sc = ScenarioConfig(kind="circle", duration_s=20.0, initial_offset_x2_m=0.0)
    _, poses, outs, demands = run(cfg, sc, robot)
    assert outs[-1].reference_step == math.floor(outs[-1].reference_step)
    x, y, _ = poses[-1]
    xd, yd, _ = outs[-1].reference_pose
    assert math.hypot(x - xd, y - yd) < 1e-9
    assert max(demands) <= robot.max_wheel_speed_radps


def test_without_a_robot_time_scaling_is_off() -> None:
    ctrl = make_controller(ControllerConfig.as_published(time_scaling=True))
    assert isinstance(ctrl, ImprovedPaperController) and not ctrl.time_scaling


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_improved_controller_on_a_non_finite_pose_falls_back_and_carries_on(bad: float) -> None:
    robot = RobotConfig()
    ref = build_reference(ScenarioConfig(kind="circle", duration_s=3.0), 0.05)
    ctrl = make_controller(ControllerConfig(period_s=0.05, **ALL), robot)
    ctrl.reset(*ref.pose(0))
    out = ctrl.step(0, bad, 0.0, 0.0, ref)
    assert (out.u1_mps, out.u2_radps, out.fallback) == (0.0, 0.0, True)
    out = ctrl.step(1, *ref.pose(1), ref)
    assert math.isfinite(out.u1_mps) and math.isfinite(out.u2_radps)


# ------------------------------------------------------------------ rollout re-join

def _settling_s(ref: Reference, poses: list, period_s: float, tol_m: float = 0.01) -> float:
    """Time after which the cross-track error stays below ``tol_m``."""
    last_out = -1
    for k, (x, y, _) in enumerate(poses):
        if abs(ref.cross_track_error(x, y, k)) >= tol_m:
            last_out = k
    return (last_out + 1) * period_s


@pytest.mark.parametrize("period_s", [0.05, 0.2])
def test_rollout_rejoin_is_faster_than_the_quintic_and_stays_within_the_wheel_limits(period_s: float) -> None:
    # From rest 0.1 m off a circle: the rollout plan spends the governor's
    # whole budget (0.9 of each limit), so the start transient is shorter,
    # yet no command ever needs the limiter, and after it tracking is exact.
    robot = RobotConfig()
    sc = ScenarioConfig(kind="circle", duration_s=10.0)
    ref, poses, outs, demands = run(ControllerConfig(period_s=period_s, **ALL), sc, robot)
    _, poses_q, _, demands_q = run(ControllerConfig(period_s=period_s, rejoin_rollout=False, **ALL),
                                   sc, robot)
    fast, slow = _settling_s(ref, poses, period_s), _settling_s(ref, poses_q, period_s)
    assert fast < 0.9 * slow, (fast, slow)
    assert max(demands) <= 0.9 * robot.max_wheel_speed_radps + 1e-9
    assert max(demands) > 0.85 * robot.max_wheel_speed_radps > max(demands_q)   # the budget is used
    late = [abs(ref.cross_track_error(x, y, int(o.reference_step)))
            for (x, y, _), o in zip(poses, outs, strict=True)][int(5.0 / period_s):]
    assert max(late) < 1e-9


def test_rollout_is_a_trajectory_of_the_exact_model_within_the_limits_from_rest() -> None:
    from firmware_model.improvements.rollout import GAINS, roll_out, rollout_clocks

    robot = RobotConfig()
    T = 0.05
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=10.0), T)
    pose = (0.0, 0.1, 0.0)
    r = roll_out(ref, GAINS[8], rollout_clocks(0.0, 0.4, 80), pose, (0.0, 0.0), step_s=T,
                 robot=robot, margin=0.9, steer_speed_mps=0.3, stop_at_handover=False)
    assert r.handover is not None
    step = 0.9 * robot.max_wheel_accel_radps2 * T
    prev = (0.0, 0.0)
    for (u1, u2), p0, p1 in zip(r.commands, r.poses, r.poses[1:], strict=False):
        assert exact_step(*p0, u1, u2, T) == p1
        wl, wr = body_to_wheels(u1, u2, robot)
        assert max(abs(wl), abs(wr)) <= 0.9 * robot.max_wheel_speed_radps + 1e-9
        assert abs(wl - prev[0]) <= step + 1e-9 and abs(wr - prev[1]) <= step + 1e-9
        prev = (wl, wr)
    assert r.commands[0][1] != 0.0          # from rest it turns towards the path at once


def test_a_robot_within_the_hand_over_distance_gets_the_quintic_plan_only() -> None:
    robot = RobotConfig()
    cfg = ControllerConfig(period_s=0.05, **ALL)
    ref = build_reference(ScenarioConfig(kind="line", duration_s=5.0), 0.05)
    ctrl = ImprovedPaperController(cfg, robot)
    ctrl.reset(0.0, 0.0008, 0.0)
    ctrl.step(0, 0.0, 0.0008, 0.0, ref)
    assert ctrl._plan is not None and not ctrl._plan.clock_follows       # 0.8 mm on a straight: a quintic merge
    ctrl.reset(0.0, 0.1, 0.0)
    ctrl.step(0, 0.0, 0.1, 0.0, ref)
    assert ctrl._plan is not None and ctrl._plan.clock_follows
