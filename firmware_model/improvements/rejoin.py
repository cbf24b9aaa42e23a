"""A smooth re-join trajectory from the robot's pose back onto the reference path.

On a straight reference the paper's scheme never removes a lateral offset
(w_tilde is active and the lateral error is its internal dynamics, Theorem
4.7 case 1), and from a large offset on a curve w_bar removes it with its
per-step poles, whatever speed that takes (10-30x the reference speed).
Both laws, though, track *any* trajectory of (6) with exact error dynamics,
so instead of asking them to jump onto the path we give them a trajectory
that starts where the robot is and merges smoothly into the path: an offset
curve of the path whose offsets decay to zero over a planned time.

Geometry, in the path frame at clock ``s`` (tangent ``t``, normal ``n``,
heading ``thp``, length per clock step ``L``, curvature ``kappa``)::

    q(s) = p(s) + d(s) n(s) + a(s) t(s)
    dq/ds = ((1 - kappa d) L + a') t + (d' + kappa a L) n
    thq = thp + atan2(d' + kappa a L, (1 - kappa d) L + a')

with the lateral offset ``d`` and the along-path offset ``a`` decaying as
quintic Hermite polynomials in ``tau = (s - s0) / S``: ``a = a0 H0(tau)``,
``d = d0 H0(tau) + d1 S H1(tau)``, ``H0 = 1 - 10 tau^3 + 15 tau^4 - 6 tau^5``,
``H1 = tau - 6 tau^3 + 8 tau^4 - 3 tau^5``. Value, slope and curvature of
both offsets vanish at ``tau = 1`` (the plan ends *on* the path, tangent to
it, with the path's curvature), and ``d1`` makes the plan start along the
robot's heading. Before ``s0`` the offsets are continued linearly (the
step before the plan, which the laws read as ``y2d``).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from firmware_model.improvements.clock import arc_fraction, pose_at
from firmware_model.reference import Reference, plant_consistent

Pose = tuple[float, float, float]

#: Peak of ``|H0''(tau)|`` on [0, 1]: ``10 sqrt(3) / 3``.
H0_PEAK_SECOND_DERIVATIVE = 10.0 * math.sqrt(3.0) / 3.0
#: Largest heading offset (rad) the plan starts with; beyond it the plan
#: starts at this angle and the laws take up the rest.
MAX_START_HEADING_OFFSET_RAD = 1.0
#: Shortest plan in steps: the heading channel (12) needs a few steps to
#: follow a new turn rate, so at long periods the plan is at least this long.
MIN_PLAN_STEPS = 3
#: Longest plan in steps: its samples are made in one cycle (about 10 us each) and kept while
#: it runs. A plan's length grows with the square root of the offset (``S`` below: 1 km off at
#: T = 0.05 s is 1,400 steps), so a pose from far off (a hostile or broken source: 1e6 m, 1e300)
#: would plan without bound (1e6 m: 45,000 samples, 0.4 s in one cycle; 1e300: until memory ran
#: out). Past this no plan is made: the laws are given the path itself, as without ``rejoin``.
#: 4,000 steps: 200 s at T = 0.05 s (an offset of about 5.5 km), 40 s at 10 ms (220 m).
MAX_PLAN_STEPS = 4_000


def path_frame(reference: Reference, s: float) -> tuple[float, float, float, float, float]:
    """``(x, y, th, L, kappa)`` of the path at clock ``s``.

    ``L`` is the arc length per clock step and ``kappa`` the curvature of
    the sample interval containing ``s`` (both 0.0 for a reference at rest).
    """
    x, y, th = pose_at(reference, s)
    pos = s - reference.k_min
    i = min(max(int(pos), 0), len(reference.thd) - 2)
    dx = reference.x1d[i + 1] - reference.x1d[i]
    dy = reference.x2d[i + 1] - reference.x2d[i]
    chord = math.sqrt(dx * dx + dy * dy)
    dth = reference.thd[i + 1] - reference.thd[i]
    h = 0.5 * dth
    arc = chord if abs(h) < 1e-9 else chord * h / math.sin(h)
    kappa = dth / arc if arc > 0.0 else 0.0
    return x, y, th, arc, kappa


def _hermite(tau: float) -> tuple[float, float, float, float]:
    """``(H0, dH0/dtau, H1, dH1/dtau)`` at ``tau`` in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    h0 = 1.0 - t3 * (10.0 - tau * (15.0 - 6.0 * tau))
    dh0 = -30.0 * t2 * (1.0 - tau) * (1.0 - tau)
    h1 = tau - t3 * (6.0 - tau * (8.0 - 3.0 * tau))
    dh1 = 1.0 - t2 * (18.0 - tau * (32.0 - 15.0 * tau))
    return h0, dh0, h1, dh1


@dataclass(frozen=True, slots=True)
class RejoinPlan:
    """One planned re-join: samples at increasing clocks ``sd`` from the robot onto the path.

    Attributes
    ----------
    s0
        Clock at which the plan starts (the robot's pose is the plan's pose there).
    span
        Length of the offsets' decay in clock steps (``S``); the samples run
        a few steps past it (there they are the path's).
    a0, d0, d1
        Along-path and lateral offsets of the robot at ``s0`` (m) and the
        lateral slope (m per clock step) that matches its heading.
    sd
        Clock of each sample: the step before (``s_prev``), ``s0``, the next
        step (``s_next``), then ``s0 + 2, s0 + 3, ...``.
    x1d, x2d, thd
        The samples, a trajectory of the exact model (6): headings from the
        geometry above, positions re-integrated backward from the plan's last
        sample, which lies on the path (as
        :func:`firmware_model.reference.plant_consistent` does for the
        scenario's own shapes), so the plan hands over to the path exactly
        and starts within rounding-size drift of the robot.
    clock_follows
        True for a plan that begins with a rollout
        (:mod:`firmware_model.improvements.rollout`): the reference clock
        then takes the plan's own sample clocks until its end (rate 1; the
        rollout brings the robot up to speed itself) instead of time
        scaling's rate.
    """

    s0: float
    span: float
    a0: float
    d0: float
    d1: float
    sd: tuple[float, ...]
    x1d: tuple[float, ...]
    x2d: tuple[float, ...]
    thd: tuple[float, ...]
    clock_follows: bool = False

    @property
    def end(self) -> float:
        """Clock of the plan's last sample; from there on the plan is the path."""
        return self.sd[-1]

    def ended(self, s: float) -> bool:
        """True once the clock has reached the plan's last sample."""
        return s >= self.sd[-1]

    def pose(self, reference: Reference, s: float) -> Pose:
        """Pose of the plan at clock ``s`` (arc interpolation between its samples);
        the path's own pose once the plan has ended."""
        sd = self.sd
        if s >= sd[-1]:
            return pose_at(reference, s)
        xs, ys, ts = self.x1d, self.x2d, self.thd
        if s <= sd[0]:
            return xs[0], ys[0], ts[0]
        i = bisect.bisect_right(sd, s) - 1
        span = sd[i + 1] - sd[i]
        f = (s - sd[i]) / span if span > 0.0 else 1.0
        if f == 0.0:
            return xs[i], ys[i], ts[i]
        dth = ts[i + 1] - ts[i]
        dx, dy = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
        chord = math.sqrt(dx * dx + dy * dy) * arc_fraction(f, dth)
        g = ts[i] + 0.5 * f * dth
        return xs[i] + chord * math.cos(g), ys[i] + chord * math.sin(g), ts[i] + f * dth


def offset_pose(reference: Reference, s: float, a: float, da: float, d: float,
                dd: float) -> Pose:
    """Pose of the offset curve ``p + d n + a t`` at clock ``s`` (module docstring)."""
    x, y, th, L, kappa = path_frame(reference, s)
    c, sn = math.cos(th), math.sin(th)
    along = (1.0 - kappa * d) * L + da
    lateral = dd + kappa * a * L
    head = th if (along == 0.0 and lateral == 0.0) else th + math.atan2(lateral, along)
    return x + a * c - d * sn, y + a * sn + d * c, head


def unwrap_headings(ts: list[float]) -> None:
    """Make a list of headings continuous in place: each on the 2 pi branch nearest the one before."""
    for j in range(1, len(ts)):
        m = round((ts[j] - ts[j - 1]) / (2.0 * math.pi))
        if m:
            ts[j] -= m * 2.0 * math.pi


def plan_rejoin(reference: Reference, s0: float, x1_m: float, x2_m: float, theta_rad: float, *,
                prev_pose: Pose, next_theta_rad: float, s_prev: float, s_next: float,
                lateral_accel_mps2: float, min_time_s: float) -> RejoinPlan | None:
    """Plan a re-join from the robot's pose at clock ``s0``.

    Parameters
    ----------
    reference
        The reference path.
    s0
        The reference clock now.
    x1_m, x2_m, theta_rad
        The robot's pose.
    prev_pose, s_prev
        The robot's pose one step earlier and the clock then: the plan's
        first sample (the laws read ``thd[k-1]`` as ``y2d[k]``, Eq. (7)).
    next_theta_rad, s_next
        The heading the robot will have at the next step, already fixed by
        the turn rate committed one step earlier (``th + T xi2``, Eq. (8)),
        and the clock then: the plan's third sample. With these three
        samples the laws start on the plan with zero error.
    lateral_accel_mps2
        Bound on the offsets' second time derivative at rate 1, which sets
        the plan's duration: ``Tr = max(min_time_s, sqrt(H0'' |offset| / a))``.
    min_time_s
        Shortest plan. The plan is laid out in clock steps (``S = Tr / T``):
        a slower clock (time scaling) only stretches it in time.

    Returns
    -------
    RejoinPlan or None
        ``None`` when the path does not move at ``s0`` (no frame to plan in),
        the pose is not finite, or the plan would be longer than
        :data:`MAX_PLAN_STEPS` (the robot is too far off for a re-join).
    """
    x, y, th, L, kappa = path_frame(reference, s0)
    if not L > 0.0 or not all(map(math.isfinite, (x1_m, x2_m, theta_rad, next_theta_rad))):
        return None
    c, sn = math.cos(th), math.sin(th)
    ex, ey = x1_m - x, x2_m - y
    a0 = ex * c + ey * sn
    d0 = -ex * sn + ey * c
    dth = math.remainder(theta_rad - th, 2.0 * math.pi)
    dth = min(max(dth, -MAX_START_HEADING_OFFSET_RAD), MAX_START_HEADING_OFFSET_RAD)
    # Start along the robot's heading: atan2(d1 + kappa a0 L, (1 - kappa d0) L) = dth.
    d1 = math.tan(dth) * (1.0 - kappa * d0) * L - kappa * a0 * L
    T = reference.period_s
    big = max(abs(d0), abs(a0))
    S = max(min_time_s, math.sqrt(H0_PEAK_SECOND_DERIVATIVE * big / lateral_accel_mps2)) / T
    S = max(S, float(MIN_PLAN_STEPS))
    if not S <= MAX_PLAN_STEPS:  # (NaN too) far off: bounded work and memory, whatever the pose
        return None
    n = math.ceil(S) + 3
    def at(u: float) -> Pose:
        """The offset curve ``u`` clock steps after the start."""
        if u >= S:
            return offset_pose(reference, s0 + u, 0.0, 0.0, 0.0, 0.0)
        h0, dh0, h1, dh1 = _hermite(u / S)
        return offset_pose(reference, s0 + u, a0 * h0, a0 * dh0 / S,
                           d0 * h0 + d1 * S * h1, d0 * dh0 / S + d1 * dh1)

    s_next = max(s_next, s0)
    nx, ny, _ = at(s_next - s0)
    sd: list[float] = [min(s_prev, s0), s0, s_next]
    xs: list[float] = [prev_pose[0], x1_m, nx]
    ys: list[float] = [prev_pose[1], x2_m, ny]
    ts: list[float] = [prev_pose[2], theta_rad, next_theta_rad]
    for j in range(1, n + 1):
        if s0 + j <= s_next:
            continue
        px, py, pth = at(float(j))
        sd.append(s0 + j)
        xs.append(px)
        ys.append(py)
        ts.append(pth)
    # Headings continuous (the robot's branch); positions re-integrated (Eq. (6)).
    unwrap_headings(ts)
    qx, qy = plant_consistent(xs, ys, ts, anchor=len(ts) - 1)
    return RejoinPlan(s0, S, a0, d0, d1, tuple(sd), tuple(qx), tuple(qy), tuple(ts))
