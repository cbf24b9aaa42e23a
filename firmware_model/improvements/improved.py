"""The paper's controller with what it lacks on a real robot, each part switchable.

:class:`ImprovedPaperController` wraps :class:`~firmware_model.paper_controller.PaperController`
(the law itself is not touched) and changes only *what reference it is
given*, so whatever reference that is, the laws' error dynamics (12) and (16)
hold with respect to it:

``local_origin``
    The paper's first outputs ``ybar1 = x1 sin(gamma-) - x2 cos(gamma-)``
    (7) and ``ytilde1`` (13) are measured from the world origin, so a heading
    error ``dth`` moves them by about ``|x| dth / 2``: far from the origin
    encoder quantisation in the heading becomes lateral-error noise that
    w_bar amplifies by ``1 / (2 psi sin(...))``. Both laws are exact in any
    translated frame, so each step the pose and the four reference samples
    the laws read are translated to the reference point being tracked. The
    steps' frames differ by a translation: at zero heading error that
    changes no output error, and otherwise it perturbs ``e1`` by the
    translation times the heading error, which the exact heading channel
    removes.
``rejoin``
    When the robot is more than ``rejoin_threshold_m`` off the path
    (laterally) where the path is straight for (17) (w_tilde would be active
    on it), or more than :data:`LARGE_OFFSET_M` anywhere, the laws are given
    a re-join trajectory instead of the path
    (:mod:`firmware_model.improvements.rejoin`): it starts at the robot's
    pose, heading and committed turn rate and merges into the path over a
    planned time, so the offset is removed on straight segments (where
    w_tilde alone never would) and on curves without the per-step jump
    w_bar would otherwise demand. With ``rejoin_rollout`` (and a robot's
    limits) a plan from more than :data:`LARGE_OFFSET_M` off starts with a rollout of the exact
    model under the wheel limiter (:mod:`firmware_model.improvements.rollout`),
    which spends the governor's whole budget, and the clock follows the
    plan's own sample clocks (rate 1, the rollout brings the robot up to
    speed); the quintic plan then merges it onto the path. A new plan is made when the robot leaves
    the current one by more than :data:`REPLAN_DEVIATION_M` (a disturbance)
    or the plan has ended and the offset is still above the threshold.
``time_scaling``
    The reference is read on a clock ``s[k]`` that advances by a rate in
    [0, 1] per period (:mod:`firmware_model.improvements.clock`): from rest
    the rate starts at 0, rises by at most what the acceleration limit
    allows, and stays under a cap computed from the feed-forward of the path
    (with a backward pass, so the clock slows down *before* a sharp corner)
    and of the re-join plan while one runs. A clock value, once read by a
    step, never changes, so the re-timed reference is one sequence and (12)
    holds with respect to it. What the feedback adds on top is checked each
    step (:mod:`firmware_model.improvements.governor`): a w_bar command over
    ``time_scaling_margin`` of the limits is replaced by w_tilde's when that
    fits better (near its singular set w_bar's gain ``1 / (2 psi
    sin(...))`` turns small errors into large commands; w_tilde is as exact
    in its own outputs); what still does not fit is clipped by the loop's
    limiter (counted there as saturated).

The position error stays honest: :attr:`ControlOutput.reference_pose` is the
*path's* pose at the clock (not the re-join plan's), and the clock is
reported in ``reference_step``.
"""

from __future__ import annotations

import bisect
import math

from firmware_model.controller_api import (
    LAW_COMPLEMENTARY,
    ControllerCounters,
    ControlOutput,
    PreparedReference,
)
from firmware_model.controller_config import ControllerConfig
from firmware_model.improvements.clock import (
    advance,
    next_rate,
    pose_at,
    wheel_rate_caps,
)
from firmware_model.improvements.governor import budget_excess
from firmware_model.improvements.prepared import RateCapsPreparation
from firmware_model.improvements.rejoin import RejoinPlan, plan_rejoin, unwrap_headings
from firmware_model.improvements.rollout import best_rollout, path_errors
from firmware_model.paper_controller import PaperController
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig

Pose = tuple[float, float, float]
Clocks = tuple[float, float, float, float]

#: On a curve w_bar removes a lateral offset by itself (exactly, (12)); a plan
#: is made there only when the offset is this large (m).
LARGE_OFFSET_M = 0.02
#: A new plan when the robot is this far (m) from the current one: a disturbance.
REPLAN_DEVIATION_M = 0.02
#: Largest eps of the commutation (17) per second of period (rad/s): see ``__init__``.
MAX_EPS_RATE_RADPS = 0.1
#: Share of the governor's budget a rollout plan may use (rounding room).
ROLLOUT_MARGIN_SHARE = 0.999
#: Largest change of rate (from 1) used to land the clock back on the samples.
SNAP_RATE_STEP = 0.02
_FORCE_TILDE_EPS = 2.0  # |sin| <= 1 < 2: (17) then always picks w_tilde
#: A pose coordinate beyond this (m, rad) is no robot's: the law alone is given it (its fallback is the
#: safe command), never a re-join, a rollout or the time-scaled window, whose sums of such numbers
#: overflow (a heading of -1e308 made cos(-inf) raise; 1e300 m planned a re-join without bound).
MAX_POSE_MAGNITUDE = 1e9
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_sin = math.sin
_cos = math.cos
_isfinite = math.isfinite


class ImprovedPaperController(RateCapsPreparation):
    """The paper's controller with a local origin, re-join and time scaling.

    Parameters
    ----------
    cfg
        Period, poles, eps and the switches ``local_origin``, ``rejoin``,
        ``time_scaling`` with their parameters.
    robot
        Geometry and wheel limits (time scaling needs them; without a robot
        time scaling is off).

    Raises
    ------
    ParameterError
        On poles outside Assumption 4.1, naming the key.

    Notes
    -----
    The wrapped law's state (``inner.__dict__``) is saved and restored
    around the w_tilde trial; its extension state ``xi2`` (the turn rate
    planned for the next period, Eq. (8)) is read from it by the budget and
    the re-join.
    """

    name = "paper"

    def __init__(self, cfg: ControllerConfig, robot: RobotConfig | None = None) -> None:
        self.inner = PaperController(cfg)
        self.period_s = cfg.period_s
        self.local_origin = cfg.local_origin
        self.rejoin = cfg.rejoin
        self.rejoin_threshold_m = cfg.rejoin_threshold_m
        self.rejoin_lateral_accel_mps2 = cfg.rejoin_lateral_accel_mps2
        self.rejoin_min_time_s = cfg.rejoin_min_time_s
        self.rejoin_rollout = cfg.rejoin_rollout
        # The rollout plans up to the governor's margin (the budget the
        # governor checks every command against), a hair under for rounding.
        self.rollout_margin = cfg.time_scaling_margin * ROLLOUT_MARGIN_SHARE
        self.robot = robot
        self.time_scaling = cfg.time_scaling and robot is not None and (
            robot.max_wheel_speed_radps is not None or robot.max_wheel_accel_radps2 is not None)
        self.margin = cfg.time_scaling_margin
        # On a path tracked exactly (17) compares eps with |sin(T w)| ~ T |w|
        # (th - vbar2 = thd[k] - thd[k+2]), so a fixed eps hands
        # w_tilde every curve turning slower than eps / T (0.5 rad/s at
        # T = 0.01 s, where the bench's 0.3 rad/s circle then never runs
        # w_bar and a lateral offset stays); capped at MAX_EPS_RATE T it
        # leaves w_bar on every path turning faster than 0.1 rad/s. At
        # T >= 0.05 s the default 0.005 is below the cap and unchanged.
        self._eps = min(cfg.switch_epsilon, MAX_EPS_RATE_RADPS * cfg.period_s)
        self.inner.eps = self._eps
        self._ref: Reference | None = None
        self._prepared: PreparedReference | None = None
        self._v_nominal = 0.0
        self._caps: list[float] = [1.0]
        self._dr = 1.0
        self.reset(0.0, 0.0, 0.0)

    # ------------------------------------------------------------ interface
    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Robot at rest at this pose; the clock restarts at the next step."""
        self.inner.reset(x1_m, x2_m, theta_rad)
        self._S: list[float] = []           # clocks of steps base-1, base, ... (time scaling)
        self._S_base = 0                    # step of self._S[1]
        self._rate = 0.0                    # the clock's last rate (from rest)
        self._s = 0.0                       # the clock at the last step
        self._plan: RejoinPlan | None = None
        self._plan_caps: list[float] = []
        self._prev_pose: Pose | None = None
        self._wheels = (0.0, 0.0)           # applied wheel speeds of the last period
        self._cache: dict[float, Pose] = {}
        self._governor_tilde = False        # the last step's w_bar was replaced by w_tilde

    #: What :meth:`reset` sets: the clock, the re-join plan, the last pose and wheel speeds.
    RUNNING_STATE = ("_S", "_S_base", "_rate", "_s", "_plan", "_plan_caps", "_prev_pose", "_wheels",
                     "_governor_tilde")

    def take_over(self, previous: object) -> bool:
        """Continue ``previous``'s clock, re-join plan and the law's extension (``xi1``, ``xi2``) with these
        gains and limits, at O(1) (a restart from rest put the path a ramp-up ahead of the robot: 30 cm at
        0.3 m/s, T = 10 ms). ``False`` (nothing taken) for another kind, period or switches. A plan under
        way keeps the rate caps it was made with; the path's are the new limits' from the next step."""
        if (type(previous) is not type(self) or not isinstance(previous, ImprovedPaperController)
                or (previous.period_s, previous.local_origin, previous.rejoin, previous.time_scaling)
                != (self.period_s, self.local_origin, self.rejoin, self.time_scaling)
                or not self.inner.take_over(previous.inner)):
            return False
        for name in self.RUNNING_STATE:
            setattr(self, name, getattr(previous, name))
        self._cache.clear()
        return True

    def counters(self) -> ControllerCounters:
        """The wrapped law's counters."""
        return self.inner.counters()

    def applied(self, u1_mps: float, u2_radps: float) -> None:
        """Note the applied command (for the acceleration budget) and pass it on."""
        self.inner.applied(u1_mps, u2_radps)
        if self.robot is not None and _isfinite(u1_mps) and _isfinite(u2_radps):
            wheels = self._to_wheels(u1_mps, u2_radps)
            if _isfinite(wheels[0]) and _isfinite(wheels[1]):  # (1e308 rad/s is finite, its wheel speed not)
                self._wheels = wheels

    @property
    def clock(self) -> float:
        """The reference clock (fractional step) at the last step."""
        return self._s

    def step(self, k: int, x1_m: float, x2_m: float, theta_rad: float,
             reference: Reference) -> ControlOutput:
        """Command for period k; see the module docstring."""
        if reference is not self._ref:
            self._prepare(reference)
        self._cache.clear()
        big = MAX_POSE_MAGNITUDE  # (NaN compares false: not finite either)
        finite = abs(x1_m) <= big and abs(x2_m) <= big and abs(theta_rad) <= big
        if self.time_scaling:
            self._extend(k, k + 2, reference)
        if finite and self.rejoin and self._update_plan(k, reference, self._clock_at(k),
                                                        x1_m, x2_m, theta_rad) and self.time_scaling:
            # A new plan caps the clock from step k+2 on (k+1 was read by step
            # k-1 already): take s[k+2] back and extend again under its cap.
            S = self._S
            if len(S) >= 4:
                del S[-1]
                self._rate = S[-1] - S[-2]
            self._extend(k, k + 2, reference)
        C = self._clocks(k)
        self._s = C[1]
        if not finite:
            return self._tag(self.inner.step(k, x1_m, x2_m, theta_rad, reference), reference, C[1])
        self._prev_pose = (x1_m, x2_m, theta_rad)
        if self.time_scaling:
            out = self._checked_step(k, (x1_m, x2_m, theta_rad), reference, C)
        else:
            out = self._trial(k, x1_m, x2_m, theta_rad, reference, C)
        return self._tag(out, reference, C[1])

    # ------------------------------------------------------------ clock
    def _clock_at(self, k: int) -> float:
        """The clock at step k: ``k`` itself, or the re-timed clock (see :meth:`_extend`)."""
        if not self.time_scaling:
            return float(k)
        S = self._S
        i = k - self._S_base + 1
        return S[min(max(i, 0), len(S) - 1)]

    def _clocks(self, k: int) -> Clocks:
        """The clocks of the four samples the laws read at step k (k-1 .. k+2)."""
        if not self.time_scaling:
            c = float(k)
            return c - 1.0, c, c + 1.0, c + 2.0
        S = self._S        # trimmed by _extend to start at step k-1
        return S[0], S[1], S[2], S[3]

    def _extend(self, k: int, upto: int, reference: Reference) -> None:
        """Extend the re-timed clock to step ``upto``; keep only what step k-1 on needs.

        From rest the clock starts stopped at step k (``s = k``) and its rate
        rises by at most ``dr`` per period up to the cap
        (:func:`~firmware_model.improvements.clock.next_rate`) of the path and
        of the re-join plan, if any. Values already read by a step are never
        changed; after a loop overrun (k jumped) the clock is extended over
        the skipped steps.
        """
        S = self._S
        if not S or k < self._S_base:  # from rest, or k went back without a reset: the clock starts again
            self._S = S = [float(k), float(k)]
            self._S_base = k
            self._rate = 0.0
        while self._S_base + len(S) - 2 < upto:
            s = S[-1]
            plan = self._plan
            if plan is not None and plan.clock_follows and s < plan.end:
                nxt = plan.sd[bisect.bisect_right(plan.sd, s)]
                self._rate = min(1.0, nxt - s)
                S.append(nxt)
                continue
            r = next_rate(s, self._rate, self._cap(s, reference), self._dr, snap_step=SNAP_RATE_STEP)
            self._rate = r
            S.append(advance(s, r))
        drop = k - self._S_base
        if drop > 0:
            del S[:drop]
            self._S_base += drop

    def _cap(self, s: float, reference: Reference) -> float:
        """Rate cap at clock ``s``: the path's feed-forward, and the plan's while it runs."""
        caps = self._caps
        cap = caps[min(max(int(s - reference.k_min), 0), len(caps) - 1)]
        plan = self._plan
        if plan is not None and self._plan_caps and plan.sd[0] <= s < plan.end:
            i = bisect.bisect_right(plan.sd, s) - 1
            cap = min(cap, self._plan_caps[min(i, len(self._plan_caps) - 1)])
        return cap

    def _tag(self, out: ControlOutput, reference: Reference, s: float) -> ControlOutput:
        """The law's output with the *path's* pose at the clock (not the plan's)."""
        return ControlOutput(out.u1_mps, out.u2_radps, out.law, out.e1_full, out.e2_full,
                             out.e1_comp, out.fallback, self._path_pose(reference, s), s)

    def _path_pose(self, reference: Reference, s: float) -> Pose:
        """The path's pose at clock ``s`` (from the step's cache when no plan runs)."""
        if self._plan is None:
            return self._target(reference, s)
        return pose_at(reference, s)

    def _to_wheels(self, u1: float, u2: float) -> tuple[float, float]:
        robot = self.robot
        assert robot is not None
        r, hb = robot.wheel_radius_m, 0.5 * robot.track_width_m
        return (u1 - u2 * hb) / r, (u1 + u2 * hb) / r

    # ------------------------------------------------------------ re-join
    def _straight(self, reference: Reference, s: float) -> bool:
        """True where (17) would run w_tilde on the path itself: ``|sin((thd[k+2] -
        thd[k]) / 2)| < eps`` (on a path tracked exactly ``th - vbar2 = thd[k] -
        thd[k+2]``), so the lateral offset would never be removed there."""
        thd = reference.thd
        i = min(max(int(s - reference.k_min), 0), len(thd) - 3)
        return abs(_sin(0.5 * (thd[i + 2] - thd[i]))) < self._eps

    def _update_plan(self, k: int, reference: Reference, s: float, x1: float, x2: float,
                     th: float) -> bool:
        """Keep, end or (re)make the re-join plan; True when a new plan was made."""
        plan = self._plan
        if plan is not None:
            if plan.ended(s):
                self._plan = None
            else:
                qx, qy, _ = plan.pose(reference, s)
                if math.hypot(x1 - qx, x2 - qy) <= REPLAN_DEVIATION_M:
                    return False
        thr = self.rejoin_threshold_m
        self._plan = None
        px, py, pth = self._target(reference, s)   # the path's pose (no plan now)
        lateral = abs(-(x1 - px) * _sin(pth) + (x2 - py) * _cos(pth))
        # w_tilde leaves a lateral offset as it is (Theorem 4.7 case 1): where
        # (17) would pick it on the path (a straight), or where the budget check
        # has just put it in w_bar's place although the clock runs at full
        # rate (no limit slows the path there, as at a sharp corner), a plan
        # removes the offset instead.
        tilde_here = self._straight(reference, s) or (self._governor_tilde and self._rate >= 1.0)
        if lateral <= thr or (lateral <= LARGE_OFFSET_M and not tilde_here):
            return False
        # The turn rate for this period was fixed one step ago (Eq. (8)).
        xi2 = self.inner._xi2  # noqa: SLF001 - the wrapped law's extension state
        prev = self._prev_pose if self._prev_pose is not None else (x1, x2, th)
        if self.rejoin_rollout and self.robot is not None:
            new = self._rollout_plan(k, reference, s, (x1, x2, th), prev)
            if new is not None:
                self._plan = new
                self._cache.clear()
                self._plan_caps = []
                return True
        self._plan = new = plan_rejoin(
            reference, s, x1, x2, th, prev_pose=prev, next_theta_rad=th + self.period_s * xi2,
            s_prev=self._clock_at(k - 1), s_next=self._clock_at(k + 1),
            lateral_accel_mps2=self.rejoin_lateral_accel_mps2, min_time_s=self.rejoin_min_time_s)
        self._cache.clear()  # it holds the path's pose at s, no longer the target
        self._plan_caps = self._caps_of(new) if (new is not None and self.time_scaling) else []
        return new is not None

    def _rollout_plan(self, k: int, reference: Reference, s: float, pose: Pose,
                      prev: Pose) -> RejoinPlan | None:
        """A plan that rolls the exact model out under the wheel limits, then merges
        (:mod:`firmware_model.improvements.rollout`); ``None`` when the robot is
        within :data:`LARGE_OFFSET_M` of the path sideways (the quintic alone then)
        or no candidate gets to the hand-over."""
        robot = self.robot
        assert robot is not None
        _, lat, _ = path_errors(reference, s, *pose)
        if abs(lat) <= LARGE_OFFSET_M:
            return None   # a small correction: the quintic's gentle merge (a rollout spends the budget)
        s_prev, s_next = self._clock_at(k - 1), self._clock_at(k + 1)
        r = best_rollout(reference, s, max(s_next, s), pose, self._wheels, robot=robot,
                         margin=self.rollout_margin, steer_speed_mps=self._v_nominal)
        if r is None or r.handover is None or r.handover + 1 >= len(r.poses):
            return None
        J = r.handover
        merge = plan_rejoin(
            reference, r.clocks[J], *r.poses[J], prev_pose=r.poses[J - 1],
            next_theta_rad=r.poses[J + 1][2], s_prev=r.clocks[J - 1], s_next=r.clocks[J + 1],
            lateral_accel_mps2=self.rejoin_lateral_accel_mps2, min_time_s=self.rejoin_min_time_s)
        if merge is None:
            return None
        head = [(min(s_prev, s), prev)] + [(r.clocks[i], r.poses[i]) for i in range(J - 1)]
        sd = tuple(c for c, _ in head) + merge.sd
        xs = tuple(p[0] for _, p in head) + merge.x1d
        ys = tuple(p[1] for _, p in head) + merge.x2d
        ts = [p[2] for _, p in head] + list(merge.thd)
        unwrap_headings(ts)
        # The extension state xi2 is the turn rate of this period (Eq. (8)); a
        # plan's start re-initialises it to the rollout's, as a reset does to 0.
        self.inner._xi2 = r.commands[0][1]  # noqa: SLF001
        return RejoinPlan(s, merge.end - s, merge.a0, merge.d0, merge.d1, sd, xs, ys, tuple(ts),
                          clock_follows=True)

    def _caps_of(self, plan: RejoinPlan) -> list[float]:
        """Rate caps along the plan's sample intervals from its own feed-forward.

        Over an interval of ``ds`` clock steps at rate 1: ``u2 = dth / (ds T)``
        and ``u1`` the chord over ``ds T``; then
        :func:`~firmware_model.improvements.clock.wheel_rate_caps`, as for the path.
        """
        robot = self.robot
        assert robot is not None
        T = self.period_s
        left: list[float] = []
        right: list[float] = []
        sd, xs, ys, ts = plan.sd, plan.x1d, plan.x2d, plan.thd
        for i in range(len(sd) - 1):
            ds = sd[i + 1] - sd[i]
            if ds <= 0.0:
                left.append(0.0)
                right.append(0.0)
                continue
            u2 = (ts[i + 1] - ts[i]) / (ds * T)
            u1 = math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i]) / (ds * T)
            wl, wr = self._to_wheels(u1, u2)
            left.append(wl)
            right.append(wr)
        caps, _ = wheel_rate_caps(left, right, T, robot.max_wheel_speed_radps,
                                  robot.max_wheel_accel_radps2, self.margin)
        return caps

    def _target(self, reference: Reference, s: float) -> Pose:
        """The pose the laws are asked to track at clock ``s`` (plan or path), cached per step."""
        p = self._cache.get(s)
        if p is None:
            plan = self._plan
            p = plan.pose(reference, s) if plan is not None else pose_at(reference, s)
            self._cache[s] = p
        return p

    # ------------------------------------------------------------ the law
    def _window(self, k: int, reference: Reference, C: Clocks) -> tuple[Reference, float, float]:
        """The four samples the laws read (k-1 .. k+2) at clocks ``C``, in the local frame."""
        target = self._target
        p_m, p0 = target(reference, C[0]), target(reference, C[1])
        p1, p2 = target(reference, C[2]), target(reference, C[3])
        ox, oy = (p0[0], p0[1]) if self.local_origin else (0.0, 0.0)
        xs = (p_m[0] - ox, p0[0] - ox, p1[0] - ox, p2[0] - ox)
        ys = (p_m[1] - oy, p0[1] - oy, p1[1] - oy, p2[1] - oy)
        ts = (p_m[2], p0[2], p1[2], p2[2])
        y1 = [0.0, 0.0, 0.0, 0.0]
        y1t = [0.0, 0.0, 0.0, 0.0]
        for j in (1, 2, 3):               # Eqs. (7), (13): gd-[k] = (thd[k] + thd[k-1]) / 2
            gm = 0.5 * (ts[j] + ts[j - 1])
            sg, cg = _sin(gm), _cos(gm)
            y1[j] = xs[j] * sg - ys[j] * cg
            y1t[j] = xs[j] * cg + ys[j] * sg
        window = Reference(reference.kind, reference.period_s, 1, k - 1, xs, ys, ts,
                           tuple(y1), tuple(y1t), _ZERO4, _ZERO4)
        return window, ox, oy

    def _trial(self, k: int, x1: float, x2: float, th: float, reference: Reference,
               C: Clocks) -> ControlOutput:
        window, ox, oy = self._window(k, reference, C)
        return self.inner.step(k, x1 - ox, x2 - oy, th, window)

    def _checked_step(self, k: int, pose: Pose, reference: Reference, C: Clocks) -> ControlOutput:
        """Step k on the re-timed window; w_tilde instead when w_bar's command does not fit."""
        inner = self.inner
        robot = self.robot
        assert robot is not None
        self._governor_tilde = False
        before = dict(inner.__dict__)
        out = self._trial(k, pose[0], pose[1], pose[2], reference, C)
        ex = budget_excess(out, inner._xi2, self._wheels, robot, self.margin,  # noqa: SLF001
                           self.period_s)
        if ex <= 0.0:
            return out
        if out.law != LAW_COMPLEMENTARY:
            after = dict(inner.__dict__)
            inner.__dict__.update(before)
            inner.eps = _FORCE_TILDE_EPS
            alt = self._trial(k, pose[0], pose[1], pose[2], reference, C)
            inner.eps = self._eps
            ex_alt = budget_excess(alt, inner._xi2, self._wheels, robot,  # noqa: SLF001
                                   self.margin, self.period_s)
            if alt.law == LAW_COMPLEMENTARY and ex_alt < ex:
                self._governor_tilde = True
                out = alt
            else:
                inner.__dict__.update(after)
        return out
