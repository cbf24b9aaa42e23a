"""A fast re-join under both wheel limits: the exact model (6) rolled out with a tracking policy.

The quintic plan of :mod:`firmware_model.improvements.rejoin` lays the
offset's decay out over a time chosen from one acceleration figure, and
time scaling then slows the clock wherever that plan asks more than 80 % of
the budget: from a 0.1 m offset it keeps every step well inside the wheels'
limits but gets back later than peers that spend the whole budget (and
clip). This module plans the first part of the re-join the other way round:
it drives a model of the robot, the exact discretisation (6), from its pose
and its wheels' speeds, with a tracking policy whose commands pass through
the same wheel limiter as the firmware's at ``margin`` of the limits, one
period at a time, towards the path point at each period's clock. The first
period's turn rate is the policy's too: the paper's dynamic extension holds
it in its state ``xi2`` (Eq. (8)), which a plan's start re-initialises, as a
reset does to 0 (from rest the law would otherwise drive the first period
straight). What it produces is, by construction,

- a trajectory of (6) (constant ``(u1, u2)`` per period), which both of the
  paper's laws track with exact error dynamics;
- within the wheel speed *and* acceleration limits (times ``margin``) at
  every step, from the wheels' present speeds (from rest too).

The policy is Kanayama's form (see :mod:`firmware_model.peers.kanayama`):
``v = vr cos(the) + Kx xe``, ``w = wr + vr (Ky ye + Kth sin(the))``, and the
plan is the fastest of a small grid of gains (:data:`GAINS`): each candidate
is rolled out and scored by the integral of its squared distance to the path
(plus half its squared along-path lag) over :data:`HORIZON_S`; the limiter is
what makes the policy spend the whole budget (its gains are far higher than
a tracking controller could afford against noise, but here the "feedback"
acts on a noiseless model). The rollout ends once the model is within
:data:`HANDOVER_M` of the path point (laterally and along) and
:data:`HANDOVER_RAD` of its heading; from there the quintic plan merges it
exactly onto the path.

Time arrives as arguments; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from firmware_model.improvements.rejoin import path_frame
from firmware_model.kinematics import WheelLimiter, wheels_to_body
from firmware_model.plant import exact_step
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig

Pose = tuple[float, float, float]

#: Candidate gains ``(Kx, Ky, Kth)`` of the rollout policy.
GAINS: tuple[tuple[float, float, float], ...] = tuple(
    (kx, ky, 2.0 * zeta * math.sqrt(ky))
    for kx in (2.0, 4.0, 8.0) for ky in (100.0, 400.0, 1600.0) for zeta in (0.7, 1.0))
#: How far ahead each candidate is scored (s); the longest rollout.
HORIZON_S = 4.0
#: Candidates are scored with at least this step (s): at short periods a
#: coarser model step ranks them as well and costs a fraction.
SCORE_STEP_S = 0.05
#: The rollout hands over to the quintic merge within this distance (m) of the path point...
HANDOVER_M = 0.001
#: ... and this heading error (rad).
HANDOVER_RAD = 0.01
#: Weight of the along-path lag in the score (the bench scores the distance to the path).
ALONG_WEIGHT = 0.1

_sin = math.sin
_cos = math.cos
_remainder = math.remainder
_TWO_PI = 2.0 * math.pi


class Rollout:
    """One rollout: clocks, poses and commands, step by step."""

    __slots__ = ("clocks", "poses", "commands", "cost", "handover")

    def __init__(self) -> None:
        self.clocks: list[float] = []
        self.poses: list[Pose] = []
        self.commands: list[tuple[float, float]] = []
        self.cost = 0.0
        self.handover: int | None = None


Frame = tuple[float, float, float, float, float]


def path_errors(reference: Reference, s: float, x: float, y: float, th: float) -> tuple[float, float, float]:
    """``(along, lateral, heading)`` errors of a pose from the path point at clock ``s``."""
    px, py, pth, _, _ = path_frame(reference, s)
    c, sn = _cos(pth), _sin(pth)
    ex, ey = x - px, y - py
    return (ex * c + ey * sn, -ex * sn + ey * c, math.remainder(th - pth, 2.0 * math.pi))


def path_frames(reference: Reference, clocks: Sequence[float]) -> list[Frame]:
    """The path's frame (:func:`~firmware_model.improvements.rejoin.path_frame`) at each of ``clocks``.

    Made once for a set of candidates on the same clocks: every candidate
    reads the same path points, which were most of a rollout's cost.
    """
    return [path_frame(reference, c) for c in clocks]


def roll_out(reference: Reference, gains: tuple[float, float, float], clocks: Sequence[float],
             pose: Pose, wheels: tuple[float, float], *, step_s: float,
             robot: RobotConfig, margin: float, steer_speed_mps: float,
             stop_at_handover: bool, cost_bound: float = math.inf,
             frames: Sequence[Frame] | None = None) -> Rollout:
    """Drive the exact model (6) from ``pose`` along ``clocks`` with Kanayama's policy.

    Parameters
    ----------
    reference
        The path.
    gains
        ``(Kx, Ky, Kth)``.
    clocks
        The clock at each step: step j's command is Kanayama's from the
        errors to the path point at ``clocks[j]`` (read with its speeds
        there, as the Kanayama peer reads step k), and the pose it ends at
        is scored against the path point at ``clocks[j + 1]``.
    pose, wheels
        The robot's pose and wheel speeds (rad/s) at ``clocks[0]``.
    steer_speed_mps
        Floor of the speed in the policy's steering term: Kanayama's ``vr
        (Ky ye + Kth sin(the))`` does not steer while the path point is at
        rest (a start), so the path's running speed is used there.
    step_s
        The model step (the period, or a coarser one to score).
    robot, margin
        Geometry and wheel limits; the commands are held to ``margin`` of each limit.
    stop_at_handover
        End at the first step within :data:`HANDOVER_M` / :data:`HANDOVER_RAD`.
    cost_bound
        Give up (``handover`` None) once the score exceeds it: a candidate
        already worse than the best so far.
    frames
        The path's frames at ``clocks`` (:func:`path_frames`), when already
        made; otherwise made here, each once, as the rollout reaches it.
    """
    kx, ky, kth = gains
    vmax, amax = robot.max_wheel_speed_radps, robot.max_wheel_accel_radps2
    lim = WheelLimiter(None if vmax is None else margin * vmax, None if amax is None else margin * amax)
    lim.reset(*wheels)
    limit = lim.limit
    out = Rollout()
    r_wheel, half_b = robot.wheel_radius_m, 0.5 * robot.track_width_m
    r_left, r_right = robot.radii_m
    w_cap = None if vmax is None else margin * vmax
    v_prev = 0.0
    x, y, th = pose
    out.clocks.append(clocks[0])
    out.poses.append(pose)
    add_clock, add_pose, add_command = out.clocks.append, out.poses.append, out.commands.append
    dt = step_s
    T = reference.period_s
    here = frames[0] if frames is not None else path_frame(reference, clocks[0])
    # One step per period: the errors (_errors), the policy, the limiter in the
    # wheels' coordinates (body_to_wheels, wheels_to_body), the exact model (6)
    # and the score (path_errors), written out here with the same operations
    # in the same order (the rollout is most of a re-join's cost; the results
    # are those of the functions, to the bit).
    for j in range(len(clocks) - 1):
        px, py, pth, L, kappa = here
        dx, dy = px - x, py - y
        c, sn = _cos(th), _sin(th)
        xe, ye, the = c * dx + sn * dy, -sn * dx + c * dy, _remainder(pth - th, _TWO_PI)
        vr = L / T
        v = vr * _cos(the) + kx * xe
        w = kappa * L / T + max(vr, steer_speed_mps) * (ky * ye + kth * _sin(the))
        if w_cap is not None and j > 0:
            # The governor also checks this period's turn rate against the last
            # period's speed ((|u1| + |w2_next| b/2) / R, governor.budget_excess).
            cap = max(0.0, (w_cap - abs(v_prev) / r_wheel) * r_wheel / half_b)
            w = min(max(w, -cap), cap)
        limited = limit((v - w * half_b) / r_left, (v + w * half_b) / r_right, dt)
        v, w2 = wheels_to_body(limited.left_radps, limited.right_radps, robot)
        v_prev = v
        x, y, th = exact_step(x, y, th, v, w2, dt)
        add_command((v, w2))
        add_clock(clocks[j + 1])
        add_pose((x, y, th))
        here = frames[j + 1] if frames is not None else path_frame(reference, clocks[j + 1])
        px, py, pth, _, _ = here
        c, sn = _cos(pth), _sin(pth)
        ex, ey = x - px, y - py
        along, lat = ex * c + ey * sn, -ex * sn + ey * c
        out.cost += (lat * lat + ALONG_WEIGHT * along * along) * dt
        if out.cost > cost_bound:
            out.handover = None
            break
        if out.handover is not None and stop_at_handover:
            break                  # one step past the hand-over: the merge's committed heading
        if (out.handover is None and j >= 1 and abs(lat) < HANDOVER_M and abs(along) < HANDOVER_M
                and abs(_remainder(th - pth, _TWO_PI)) < HANDOVER_RAD):
            out.handover = j + 1
    return out


def rollout_clocks(s0: float, s_next: float, n: int, rate_steps: float = 1.0) -> list[float]:
    """``n + 1`` clocks from ``s0``: ``s_next``, then onto whole steps at ``rate_steps`` per step.

    The reference clock during a rollout runs at rate 1 from its next step
    (the rollout itself brings the robot up to speed from rest), landing on
    whole samples from the third clock on (``floor(s_next) + 1``), so the
    path after the plan is read on its samples, where it is exact.
    """
    out = [s0, s_next]
    c = math.floor(s_next) + rate_steps
    while len(out) < n + 1:
        out.append(c)
        c += rate_steps
    return out[: n + 1]


def best_rollout(reference: Reference, s0: float, s_next: float, pose: Pose,
                 wheels: tuple[float, float], *, robot: RobotConfig,
                 margin: float, steer_speed_mps: float) -> Rollout | None:
    """The best candidate of :data:`GAINS`, rolled out at the period up to its hand-over.

    Candidates are scored at a step of ``max(T, SCORE_STEP_S)`` over
    :data:`HORIZON_S`; the winner is rolled out again at the period ``T``.
    ``None`` if no candidate reaches the hand-over within the horizon.
    """
    T = reference.period_s
    k_sc = max(1, round(SCORE_STEP_S / T))
    h = k_sc * T
    n_sc = max(3, math.ceil(HORIZON_S / h))
    sc_clocks = rollout_clocks(s0, s_next, n_sc, float(k_sc))
    sc_frames = path_frames(reference, sc_clocks)

    best: tuple[float, tuple[float, float, float]] | None = None
    for g in GAINS:
        r = roll_out(reference, g, sc_clocks, pose, wheels, step_s=h,
                     robot=robot, margin=margin, steer_speed_mps=steer_speed_mps,
                     stop_at_handover=False, cost_bound=math.inf if best is None else best[0], frames=sc_frames)
        if r.handover is None:
            continue
        if best is None or r.cost < best[0]:
            best = (r.cost, g)
    if best is None:
        return None
    n = max(3, math.ceil(HORIZON_S / T))
    out = roll_out(reference, best[1], rollout_clocks(s0, s_next, n), pose, wheels, step_s=T,
                   robot=robot, margin=margin,
                   steer_speed_mps=steer_speed_mps, stop_at_handover=True)
    return out if out.handover is not None else None
