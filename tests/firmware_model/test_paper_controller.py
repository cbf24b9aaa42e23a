"""Tests of the paper's controller: (12), (16), (17) against the exact plant (6).

Which steps the error recurrences cover (derived from (9), not assumed):

* ``ybar1(k+2)`` depends only on the state at k and ``w(k)``: the move from
  k+1 to k+2 runs along ``gamma(k+1) = gamma-(k+2)``, so ``w1(k+1)`` drops out
  of it, and ``xi2(k+1) = w2(k)``. Hence ``e1[k+2] - k1 e1[k+1] + k0 e1[k] = 0``
  holds at *every* step k where w_bar was applied unmodified, whatever law
  runs at k+1 and k+2 (a stronger check than "consecutive w_bar steps").
* ``e2[k+3] = th(k+2) - thd[k+2]`` with ``th(k+2) = th(k) + T xi2(k) + T w2(k)``:
  the heading recurrence of step k also depends on step k alone, with the
  m-gains of the law active at k.
* ``ytilde1(k+1)`` depends on the state at k and ``w1(k)``:
  ``e1_comp[k+1] = kt0 e1_comp[k]`` at every w_tilde step (16).

The e's are the controller's outputs at steps k .. k+3 (measured, not its
predictions), so the checks need steps up to k+3 to exist.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time

import pytest
from fm_loop import Run, run_closed_loop
from hypothesis import example, given, settings
from hypothesis import strategies as st

from firmware_model.controller_api import (
    ControlOutput,
    TrackingController,
    make_controller,
    paper_output_errors,
)
from firmware_model.controller_config import ControllerConfig
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.paper_controller import PaperController, paper_gains
from firmware_model.plant import exact_step
from firmware_model.reference import Reference, build_reference
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig

POLE_SETS = [
    # (poles_full_1, poles_full_2, pole_comp_1, poles_comp_2)
    ((0.6, 0.7), (0.6, 0.65, 0.7), 0.7, (0.6, 0.65, 0.7)),
    ((0.2, 0.9), (0.1, 0.5, 0.95), 0.3, (0.4, 0.45, 0.8)),
    ((0.5, 0.5), (0.5, 0.5, 0.5), 0.5, (0.3, 0.3, 0.3)),
]
OFFSETS = [(0.1, -0.05, 0.1), (-0.2, 0.3, -0.4), (0.0, 0.0, 0.0)]


def config(poles: tuple, period_s: float, eps: float) -> ControllerConfig:
    p1, p2, c1, c2 = poles
    return ControllerConfig.as_published(period_s=period_s, poles_full_1=p1, poles_full_2=p2, pole_comp_1=c1,
                            poles_comp_2=c2, switch_epsilon=eps)


def recurrence_residuals(run: Run, cfg: ControllerConfig) -> tuple[list[float], list[float]]:
    """Residuals of (12) at w_bar steps and of (16) + heading at w_tilde steps."""
    g = paper_gains(cfg)
    out = run.outputs
    e1 = [o.e1_full for o in out]
    e2 = [o.e2_full for o in out]
    et1 = [o.e1_comp for o in out]
    full, comp = [], []
    for k in range(len(out) - 3):
        # Step k's recurrences also need u2 over period k+1 to be w2(k): not
        # so when step k+1 fell back to (0, 0).
        if out[k].fallback or out[k + 1].fallback:
            continue
        if out[k].law == "full":
            full.append(e1[k + 2] - g.k1 * e1[k + 1] + g.k0 * e1[k])
            full.append(e2[k + 3] + g.m2 * e2[k + 2] - g.m1 * e2[k + 1] + g.m0 * e2[k])
        else:
            comp.append(et1[k + 1] - g.kt0 * et1[k])
            comp.append(e2[k + 3] + g.mt2 * e2[k + 2] - g.mt1 * e2[k + 1] + g.mt0 * e2[k])
    return full, comp


@pytest.mark.parametrize("poles", POLE_SETS)
@pytest.mark.parametrize("period_s", [0.01, 0.05, 0.2])
@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("kind", ["circle", "figure8"])
def test_error_recurrences_12_and_16_hold_against_exact_plant(
        poles: tuple, period_s: float, offset: tuple, kind: str) -> None:
    # eps = 0.1 T keeps w_bar on where |w| > ~0.1 rad/s (|sin(T w)| > eps), so
    # the 0.3 rad/s circle and the figure-eight's lobes run under w_bar and the
    # figure-eight's crossings under w_tilde, at every period.
    cfg = config(poles, period_s, 0.1 * period_s)
    sc = ScenarioConfig(kind=kind, duration_s=12.0, initial_offset_x1_m=offset[0],
                        initial_offset_x2_m=offset[1], initial_offset_theta_rad=offset[2])
    run = run_closed_loop(sc, cfg)
    full, comp = recurrence_residuals(run, cfg)
    assert len(full) > 20                      # w_bar was active: the check is not vacuous
    assert max(map(abs, full)) < 1e-9
    assert max(map(abs, comp), default=0.0) < 1e-9
    if kind == "figure8":
        assert len(comp) >= 6                  # and w_tilde too, near the crossing


@settings(max_examples=100, deadline=None)
# Found by hypothesis: a transient that turns more than pi in one period, so
# the measured heading must be unwrapped around th + T u2, not around th.
@example(p=[0.5, 0.5, 0.5, 0.875, 0.859375, 0.5, 0.25, 0.25, 0.0625], period_s=0.125,
         off=(0.0, 0.0, 0.5), kind="circle")
@given(p=st.lists(st.floats(0.05, 0.95), min_size=9, max_size=9),
       period_s=st.floats(0.01, 0.2),
       off=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.5, 0.5)),
       kind=st.sampled_from(["circle", "figure8", "scurve"]))
def test_error_recurrences_hold_for_random_poles_periods_offsets(
        p: list[float], period_s: float, off: tuple, kind: str) -> None:
    poles = ((p[0], p[1]), (p[2], p[3], p[4]), p[5], (p[6], p[7], p[8]))
    cfg = config(poles, period_s, 0.1 * period_s)
    sc = ScenarioConfig(kind=kind, duration_s=150 * period_s, initial_offset_x1_m=off[0],
                        initial_offset_x2_m=off[1], initial_offset_theta_rad=off[2])
    run = run_closed_loop(sc, cfg)
    full, comp = recurrence_residuals(run, cfg)
    assert full or comp
    assert max(map(abs, full + comp)) < 1e-9


def settled_from(errors: list[float], tol: float) -> int | None:
    """First index from which every error is below tol, None if never."""
    last_bad = max((k for k, e in enumerate(errors) if e >= tol), default=-1)
    return last_bad + 1 if last_bad + 1 < len(errors) else None


@pytest.mark.parametrize("kind, duration_s", [("circle", 30.0), ("figure8", 60.0)])
@pytest.mark.parametrize("offset", [(0.0, 0.1, 0.0), (0.15, -0.1, 0.3)])
def test_curved_paths_from_offset_converge_below_1e9_and_stay(
        kind: str, duration_s: float, offset: tuple) -> None:
    # Default controller (T = 0.05 s, eps = 0.005): on the circle (T w = 0.015)
    # and on the figure-eight's lobes w_bar nulls the whole position error; on
    # the figure-eight w_tilde takes over near each crossing, with the error
    # already nulled, and keeps it.
    cfg = ControllerConfig.as_published()
    sc = ScenarioConfig(kind=kind, duration_s=duration_s, initial_offset_x1_m=offset[0],
                        initial_offset_x2_m=offset[1], initial_offset_theta_rad=offset[2])
    run = run_closed_loop(sc, cfg)
    errors = run.position_errors()
    k_settle = settled_from(errors, 1e-9)
    assert k_settle is not None and k_settle < len(errors) // 2
    c = run.controller.counters()
    laws = [o.law for o in run.outputs]
    changes = sum(1 for a, b in itertools.pairwise(laws) if a != b)
    assert c.switches == changes
    assert c.steps_full + c.steps_complementary + c.fallbacks == len(laws)
    assert c.fallbacks == 0
    # Finite switching (Assumption 4.2): on the circle one change after the
    # start, on the figure-eight two per crossing (about 4 crossings in 60 s).
    assert c.switches <= (3 if kind == "circle" else 12)


def test_line_lateral_offset_is_kept_paper_theorem_4_7_case_1() -> None:
    # On a line thd is constant, so at steady heading th - vbar2 = 0 and (17)
    # runs w_tilde forever; the lateral error is its uncontrolled internal
    # dynamics and, with the heading exact, each step moves the robot along
    # the reference direction: the offset stays exactly 0.1 m. The along-track
    # offset (0.2 m ahead, so the robot stays alongside the sampled path)
    # obeys (16) and vanishes. A later controller that fixes this must change
    # this test deliberately.
    sc = ScenarioConfig(kind="line", duration_s=20.0, line_heading_rad=0.7,
                        initial_offset_x1_m=0.2 * math.cos(0.7) - 0.1 * math.sin(0.7),
                        initial_offset_x2_m=0.2 * math.sin(0.7) + 0.1 * math.cos(0.7))
    run = run_closed_loop(sc, ControllerConfig.as_published())
    xte = [run.reference.cross_track_error(x1, x2, k) for k, (x1, x2, _) in enumerate(run.poses)]
    assert max(abs(d - 0.1) for d in xte) < 1e-12
    assert {o.law for o in run.outputs} == {"complementary"}
    assert abs(run.outputs[-1].e1_comp) < 1e-9
    assert run.position_errors()[-1] == pytest.approx(0.1, abs=1e-9)


@pytest.mark.parametrize("scale, expect", [(1.25, "complementary"), (0.8, "full")])
def test_commutation_on_circle_compares_sin_t_w_with_eps(scale: float, expect: str) -> None:
    # Steady state on a circle: e2 -> 0, vbar2 -> thd[k+2] = th + 2 T w, so
    # |sin((th - vbar2)/2)| -> sin(T w). With eps above it (17) ends on
    # w_tilde, below it on w_bar.
    T, w = 0.05, 0.3                     # default circle: 0.3 m/s on 1 m
    cfg = ControllerConfig.as_published(switch_epsilon=scale * math.sin(T * w))
    run = run_closed_loop(ScenarioConfig(kind="circle", duration_s=20.0), cfg)
    assert {o.law for o in run.outputs[-100:]} == {expect}


@pytest.mark.parametrize("replan", [True, False])
def test_applied_u2_is_replanned_only_when_asked(replan: bool) -> None:
    # At k0 the loop halves the applied u2 (as a wheel limit might). th(k0+2)
    # is the heading target vbar2 set at k0. Re-planning w2 = (vbar2 - th -
    # T u2_applied)/T still meets it, so th(k0+2) matches the unperturbed
    # run; planning on the commanded xi2 (the default) misses it by exactly
    # T (u2 - u2_applied) = T u2 / 2.
    cfg = ControllerConfig.as_published()
    sc = ScenarioConfig(kind="circle", duration_s=5.0)
    k0 = 60

    def halve(k: int, u1: float, u2: float) -> tuple[float, float]:
        return (u1, 0.5 * u2) if k == k0 else (u1, u2)

    base = run_closed_loop(sc, cfg)
    told = run_closed_loop(sc, cfg, alter=halve,
                           controller=PaperController(cfg, replan_on_applied=replan))
    assert base.outputs[k0].law == "full"
    miss = abs(told.poses[k0 + 2][2] - base.poses[k0 + 2][2])
    if replan:
        assert miss < 1e-12
    else:
        assert miss == pytest.approx(cfg.period_s * 0.5 * base.outputs[k0].u2_radps, rel=1e-6)
        assert miss > 1e-4


@pytest.mark.parametrize("kind", ["circle", "figure8"])
@pytest.mark.parametrize("offset", [(0.0, 0.1, 0.0), (0.15, -0.1, 0.3)])
def test_default_controller_recovers_from_wheel_saturation(kind: str, offset: tuple) -> None:
    # Default robot limits (12 rad/s, 60 rad/s^2 at the wheel: 0.6 m/s) and a
    # start offset: w_bar asks for several m/s near its singular set, so the
    # wheels saturate for a while; afterwards the error dynamics (12) take
    # over again and the position error still falls below 1e-9 m. (A
    # regression pin for the default poles: with the heading poles at
    # (0.6, 0.65, 0.7) these runs do not recover.)
    cfg, robot = ControllerConfig.as_published(), RobotConfig()
    sc = ScenarioConfig(kind=kind, duration_s=40.0, initial_offset_x1_m=offset[0],
                        initial_offset_x2_m=offset[1], initial_offset_theta_rad=offset[2])
    limiter = WheelLimiter.from_robot(robot)
    saturated = []

    def limit(k: int, u1: float, u2: float) -> tuple[float, float]:
        out = limiter.limit(*body_to_wheels(u1, u2, robot), cfg.period_s)
        saturated.append(out.saturated)
        return wheels_to_body(out.left_radps, out.right_radps, robot)

    run = run_closed_loop(sc, cfg, alter=limit)
    assert sum(saturated) > 20
    k_settle = settled_from(run.position_errors(), 1e-9)
    assert k_settle is not None and k_settle < len(saturated) * 3 // 4
    assert not any(saturated[k_settle:])


def test_wrapped_measured_heading_tracks_like_continuous() -> None:
    # Three laps of the circle (thd grows to 6 pi) with theta reported wrapped
    # into [-pi, pi], and with theta reported on another branch (+2 pi): the
    # controller unwraps and matches the continuous run.
    sc = ScenarioConfig(kind="circle", duration_s=3 * 2 * math.pi / 0.3, initial_offset_x2_m=0.05)
    cfg = ControllerConfig.as_published()
    base = run_closed_loop(sc, cfg)
    for measure in (lambda p: (p[0], p[1], math.remainder(p[2], 2 * math.pi)),
                    lambda p: (p[0], p[1], p[2] + 2 * math.pi)):
        run = run_closed_loop(sc, cfg, measure=measure)
        assert run.poses[-1][2] > 5 * math.pi
        assert max(abs(a.u1_mps - b.u1_mps) for a, b in zip(run.outputs, base.outputs, strict=True)) < 1e-6
        assert run.position_errors()[-1] < 1e-9


def test_output_errors_helper_matches_controller() -> None:
    run = run_closed_loop(ScenarioConfig(kind="figure8", duration_s=10.0, initial_offset_x2_m=0.1),
                          ControllerConfig.as_published())
    prev_th = run.poses[0][2]                 # at rest: xi1 = th
    for k, ((x1, x2, th), out) in enumerate(zip(run.poses, run.outputs, strict=True)):
        e = paper_output_errors(k, x1, x2, th, prev_th, run.reference)
        assert e == pytest.approx((out.e1_full, out.e2_full, out.e1_comp), abs=1e-12)
        prev_th = th


def test_factory_gives_a_tracking_controller_and_runs_are_deterministic() -> None:
    cfg = ControllerConfig.as_published()
    ctrl = make_controller(cfg)
    assert isinstance(ctrl, TrackingController)
    sc = ScenarioConfig(kind="figure8", duration_s=5.0, initial_offset_theta_rad=0.2)
    a = run_closed_loop(sc, cfg)
    b = run_closed_loop(sc, cfg)
    assert a.outputs == b.outputs
    # reset() zeroes the counters and restarts the extension from rest.
    ctrl2 = a.controller
    ctrl2.reset(*a.poses[0])
    assert ctrl2.counters().switches == 0 and ctrl2.counters().steps_full == 0
    assert ctrl2.step(0, *a.poses[0], a.reference) == a.outputs[0]


def _singular_reference(period_s: float) -> Reference:
    # thd = 0 up to k = 1 and 2 pi from k = 2 on: from rest at th = 0, step 0
    # sets vbar2 = thd[2] = 2 pi (all e2 are 0), so w2 = 2 pi / T and at step 1
    # psi(xi2) = sin(pi) / xi2 ~ 1e-18: the singular set (14) of both laws.
    n = 12
    thd = [0.0] * 4 + [2 * math.pi] * (n - 4)
    return Reference.from_samples("test", period_s, 4, -2, [1.0] * n, [0.0] * n, thd)


def test_singular_psi_falls_back_to_zero_command_counted() -> None:
    cfg = ControllerConfig.as_published()
    ref = _singular_reference(cfg.period_s)
    ctrl = make_controller(cfg)
    ctrl.reset(0.0, 0.0, 0.0)
    first = ctrl.step(0, 0.0, 0.0, 0.0, ref)
    assert not first.fallback
    out = ctrl.step(1, 0.0, 0.0, 0.0, ref)         # u2 was 0 in period 0: th still 0
    assert out.fallback and (out.u1_mps, out.u2_radps) == (0.0, 0.0)
    assert ctrl.counters().fallbacks == 1
    assert all(math.isfinite(v) for v in (out.e1_full, out.e2_full, out.e1_comp))


def test_non_finite_pose_gives_safe_command_then_recovers() -> None:
    cfg = ControllerConfig.as_published()
    sc = ScenarioConfig(kind="circle", duration_s=5.0)
    ref = build_reference(sc, cfg.period_s)
    ctrl = make_controller(cfg)
    ctrl.reset(0.0, 0.0, 0.0)
    for bad in [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)]:
        out = ctrl.step(0, *bad, ref)
        assert out == ControlOutput(0.0, 0.0, "complementary", 0.0, 0.0, 0.0, True)
    assert ctrl.counters().fallbacks == 3
    out = ctrl.step(1, *ref.pose(1), ref)
    assert not out.fallback and math.isfinite(out.u1_mps)


def test_eps_zero_on_a_line_uses_w_tilde_where_w_bar_divides_by_zero() -> None:
    # eps = 0 lets (17) pick w_bar even at sin((th - vbar2)/2) = 0 exactly
    # (a line tracked with exact heading); its denominator is then 0 and the
    # controller must take w_tilde instead of dividing.
    run = run_closed_loop(ScenarioConfig(kind="line", duration_s=2.0, initial_offset_x1_m=0.1),
                          ControllerConfig.as_published(switch_epsilon=0.0))
    assert {o.law for o in run.outputs} == {"complementary"}
    assert run.controller.counters().fallbacks == 0


def test_step_past_the_reference_end_is_clamped_and_counted() -> None:
    cfg = ControllerConfig.as_published()
    ref = build_reference(ScenarioConfig(kind="circle", duration_s=1.0), cfg.period_s)
    ctrl = make_controller(cfg)
    ctrl.reset(*ref.pose(0))
    out = ctrl.step(ref.k_max + 50, *ref.pose(0), ref)
    assert math.isfinite(out.u1_mps) and ctrl.counters().reference_clamps == 1


finite_or_not = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf,
                                                                  1e300, -1e308, 0.0]))


@settings(max_examples=200, deadline=None)
@given(seq=st.lists(st.tuples(st.integers(-10, 500), finite_or_not, finite_or_not, finite_or_not,
                              finite_or_not), min_size=1, max_size=30))
def test_outputs_are_always_finite_whatever_comes_in(seq: list[tuple]) -> None:
    cfg = ControllerConfig.as_published(switch_epsilon=0.0)
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=5.0), cfg.period_s)
    ctrl = make_controller(cfg)
    ctrl.reset(0.0, 0.0, 0.0)
    for k, x1, x2, th, u2_applied in seq:
        out = ctrl.step(k, x1, x2, th, ref)
        vals = (out.u1_mps, out.u2_radps, out.e1_full, out.e2_full, out.e1_comp)
        assert all(math.isfinite(v) for v in vals)
        ctrl.applied(out.u1_mps, u2_applied)


@settings(max_examples=100, deadline=None)
@given(seq=st.lists(st.tuples(st.integers(-10, 500), finite_or_not, finite_or_not, finite_or_not,
                              finite_or_not), min_size=1, max_size=30),
       with_robot=st.booleans())
def test_outputs_are_always_finite_whatever_comes_in_with_the_improvements_on(seq: list[tuple],
                                                                              with_robot: bool) -> None:
    # The same hostile poses with local origin, re-join (and with a robot: rollout, time scaling) on.
    # A pose 1e300 m off once planned a re-join without bound (23 GB, killed): now none is made.
    cfg = ControllerConfig(switch_epsilon=0.0)
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=5.0), cfg.period_s)
    ctrl = make_controller(cfg, RobotConfig() if with_robot else None)
    ctrl.reset(0.0, 0.0, 0.0)
    for k, x1, x2, th, u2_applied in seq:
        out = ctrl.step(k, x1, x2, th, ref)
        vals = (out.u1_mps, out.u2_radps, out.e1_full, out.e2_full, out.e1_comp)
        assert all(math.isfinite(v) for v in vals)
        ctrl.applied(out.u1_mps, u2_applied)


@pytest.mark.wall
def test_step_cost_median_below_50_microseconds() -> None:
    # Wall-clock check (tolerant): the target is < 50 us median per step in
    # CPython; the step is a few dozen float operations (~5 us here), so the
    # bound holds with a wide margin even on a loaded machine.
    cfg = ControllerConfig.as_published()
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=25.0), cfg.period_s)
    ctrl = make_controller(cfg)
    pose = (0.0, 0.1, ref.thd[-ref.k_min])
    ctrl.reset(*pose)
    times = []
    for k in range(ref.n_steps):
        t0 = time.perf_counter()
        out = ctrl.step(k, *pose, ref)
        times.append(time.perf_counter() - t0)
        pose = exact_step(*pose, out.u1_mps, out.u2_radps, cfg.period_s)
    assert statistics.median(times) < 50e-6


def test_paper_gains_from_default_config() -> None:
    # Defaults: full_1 (0.6, 0.7) -> k1 = 1.3, k0 = 0.42; comp_1 0.7 -> kt0 = 0.7;
    # (0.6, 0.65, 0.7) -> m2 = -1.95, m1 = -(0.39 + 0.42 + 0.455) = -1.265,
    # m0 = -0.273.
    g = paper_gains(ControllerConfig(poles_full_1=(0.6, 0.7), poles_full_2=(0.6, 0.65, 0.7),
                                     pole_comp_1=0.7, poles_comp_2=(0.6, 0.65, 0.7)))
    assert (g.k1, g.k0, g.kt0) == (pytest.approx(1.3), pytest.approx(0.42), 0.7)
    assert (g.m2, g.m1, g.m0) == (pytest.approx(-1.95), pytest.approx(-1.265), pytest.approx(-0.273))
    assert (g.mt2, g.mt1, g.mt0) == (g.m2, g.m1, g.m0)
