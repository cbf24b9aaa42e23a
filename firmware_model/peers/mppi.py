"""MPPI, sampling model-predictive control after Nav2's ``nav2_mppi_controller``.

G. Williams, A. Aldrich, E. Theodorou, "Model Predictive Path Integral
Control: From Theory to Applications", J. Guidance, Control, and Dynamics,
2017; the Nav2 implementation by A. Budyakov and S. Macenski. Each period,
from the measured pose and the previous period's control sequence ``U``
(``rollout_steps x 2``: linear and angular speed over the horizon, shifted
by one period):

1. sample ``batch_size`` sequences ``V = U + eps``, ``eps`` Gaussian with
   standard deviations ``(v_std_mps, w_std_radps)``;
2. constrain them as the firmware would: wheel speeds scaled to the speed
   limit (curvature kept), then each wheel's change per rollout step held to
   the acceleration limit, from the wheel speeds applied last;
3. roll the unicycle model out over ``rollout_steps`` of ``rollout_step_s``
   (midpoint heading: exact on arcs to second order); the rollout step is
   ``max(T, model_dt_s)`` (Nav2 recommends ``model_dt`` equal to the control
   period; below 0.05 s that would shorten the horizon or multiply the
   work) and the horizon ``time_steps x model_dt_s`` is kept, so at
   ``T = 0.2 s`` the rollouts are 14 steps of 0.2 s;
4. score each rollout with the critics (:class:`~firmware_model.peer_params.MppiParams`):
   path follow (distance from the timed reference point at each rollout
   step's time), path align (lateral distance from the reference's tangent
   there), path angle (heading difference), goal (distance from the path's
   end once the horizon reaches past it), constraint (wheel speed and
   acceleration over the limits, before step 2's clipping) and smoothness
   (mean squared wheel acceleration over the limit's square), plus the
   control cost ``gamma sum(U eps / sigma^2)``;
5. soft-max re-weight: ``w_b = exp(-(S_b - min S) / temperature)``,
   normalised; the new sequence is ``U = sum_b w_b V_b`` (the constrained
   samples, so ``U`` itself keeps to the limits: they are convex sets);
6. smooth ``U`` with Nav2's Savitzky-Golay filter and apply ``U[0]``,
   held to the wheel limits over one period (:meth:`MppiController._feasible`).

Steps 1-5 and the smoothing repeat ``iterations`` times. Everything is vectorised over the
batch with numpy; only the acceleration clip walks the horizon. The noise
comes from ``numpy.random.default_rng(seed)``, re-seeded at every reset, so
a run repeats bit for bit.

The critics follow Nav2's with two changes: the bench scores position
against a *time-parametrised* reference, so path follow and path align read
the reference at the rollout step's time rather than at the nearest path
point (Nav2's are path-only); and the smoothness critic is this module's
(Nav2 smooths with the filter only). Nav2's obstacle, prefer-forward and twirling
critics have nothing to act on here.

Notes
-----
Degenerate cases: a non-finite pose gives the safe command ``(0, 0)`` (a
fallback) and drops the control sequence; past the reference's end the
reference is read at its last sample (counted as a clamp). Without a robot
(``robot=None``) no wheel limits are known: no clipping, no constraint
cost, the smoothness cost is the plain mean squared wheel acceleration.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from typing import cast

import numpy as np
import numpy.typing as npt

from firmware_model.controller_api import ControlOutput, PreparedReference
from firmware_model.controller_config import ControllerConfig
from firmware_model.peer_params import MppiParams
from firmware_model.peers import PeerBase
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig

Array = npt.NDArray[np.float64]

#: Nav2's Savitzky-Golay smoothing of the optimal sequence: 9 points, quadratic.
SAVITZKY_GOLAY = np.array([-21.0, 14.0, 39.0, 54.0, 59.0, 54.0, 39.0, 14.0, -21.0]) / 231.0
#: The final command keeps this fraction of each limit: the round trip wheels -> (v, w) -> wheels
#: must not leave it a rounding hair over the limit (the limiter would count a change).
INSIDE = 1.0 - 1e-9
#: Geometry assumed without a robot (the shipped robot's): wheel radius, half track (m).
DEFAULT_GEOMETRY_M = (0.05, 0.15)


class MppiController(PeerBase):
    """MPPI after Nav2's; parameters :class:`~firmware_model.peer_params.MppiParams`.

    Parameters
    ----------
    cfg
        ``period_s`` and the ``mppi_*`` keys of the controller section.
    robot
        Wheel geometry and limits the rollouts are constrained by; ``None``:
        the default geometry and no limits.
    """

    name = "mppi"

    def __init__(self, cfg: ControllerConfig, robot: RobotConfig | None = None) -> None:
        super().__init__()
        self.params = MppiParams.from_controller(cfg)
        self.period_s = cfg.period_s
        #: Rollout step (s): the period, or ``model_dt_s`` if that is longer.
        self.rollout_step_s = max(cfg.period_s, self.params.model_dt_s)
        #: Rollout steps: the horizon ``time_steps x model_dt_s`` in rollout steps.
        self.rollout_steps = max(1, round(self.params.time_steps * self.params.model_dt_s / self.rollout_step_s))
        if robot is None:
            self._r_m, self._half_b_m = DEFAULT_GEOMETRY_M
            self._wmax: float | None = None
            self._amax: float | None = None
        else:
            self._r_m, self._half_b_m = robot.wheel_radius_m, 0.5 * robot.track_width_m
            self._wmax, self._amax = robot.max_wheel_speed_radps, robot.max_wheel_accel_radps2
        self._rng = np.random.default_rng(self.params.seed)
        self._u: Array | None = None
        self._last = (0.0, 0.0)
        self._history = np.zeros((4, 2))
        self._ref: tuple[Reference, Array, Array, Array, Array, Array] | None = None
        self._prepared: PreparedReference | None = None

    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Start afresh at rest: re-seed the noise, drop the control sequence."""
        super().reset(x1_m, x2_m, theta_rad)
        self._rng = np.random.default_rng(self.params.seed)
        self._u = None
        self._last = (0.0, 0.0)
        self._history = np.zeros((4, 2))

    def applied(self, u1_mps: float, u2_radps: float) -> None:
        """The applied command: where the next rollouts' wheel speeds start from."""
        if math.isfinite(u1_mps) and math.isfinite(u2_radps):
            self._last = (u1_mps, u2_radps)
            self._history = np.roll(self._history, -1, axis=0)
            self._history[-1] = (u1_mps, u2_radps)

    @property
    def prepare_key(self) -> Hashable:
        """The arrays depend on the reference alone."""
        return "arrays"

    def prepare(self, reference: Reference) -> PreparedReference:
        """The reference's samples as arrays (O(n): made beside the loop for a new mission)."""
        def arr(a: tuple[float, ...]) -> Array:
            return np.asarray(a, dtype=np.float64)

        return PreparedReference(reference, self.prepare_key, (reference, arr(reference.x1d), arr(reference.x2d),
                                                               arr(reference.thd), arr(reference.u1d),
                                                               arr(reference.u2d)))

    @property
    def prepared(self) -> PreparedReference | None:
        """The arrays it holds now."""
        return self._prepared

    def adopt(self, prepared: PreparedReference) -> bool:
        """Take the arrays :meth:`prepare` made, at O(1)."""
        if prepared.key != self.prepare_key:
            return False
        self._prepared = prepared
        self._ref = cast("tuple[Reference, Array, Array, Array, Array, Array]", prepared.data)
        return True

    def _arrays(self, reference: Reference) -> tuple[Array, Array, Array, Array, Array]:
        """The reference's samples as arrays ``(x1d, x2d, thd, u1d, u2d)``, cached per reference."""
        if self._ref is None or self._ref[0] is not reference:
            self.adopt(self.prepare(reference))
        assert self._ref is not None
        _, xs, ys, ths, us, ws = self._ref
        return xs, ys, ths, us, ws

    def step(self, k: int, x1_m: float, x2_m: float, theta_rad: float,
             reference: Reference) -> ControlOutput:
        """Command for period k from the pose at ``t = k T``: ``U[0]`` after the iterations."""
        if not (math.isfinite(x1_m) and math.isfinite(x2_m) and math.isfinite(theta_rad)):
            self._u = None
            return self._bad_pose()
        p = self.params
        self._index(k, reference)                    # counts a clamp past the end
        xs, ys, ths, us, ws = self._arrays(reference)
        n = len(xs)
        ratio = self.rollout_step_s / self.period_s
        steps = self.rollout_steps
        grid = np.arange(n, dtype=np.float64)
        f0 = float(k - reference.k_min)
        # Reference at the control times (j = 0..H-1) and at the rollout states (j = 1..H).
        f_ctrl = np.clip(f0 + ratio * np.arange(steps), 0.0, n - 1.0)
        f_state = np.clip(f0 + ratio * np.arange(1, steps + 1), 0.0, n - 1.0)
        if self._u is None:
            self._u = np.stack((np.interp(f_ctrl, grid, us), np.interp(f_ctrl, grid, ws)), axis=1)
        ref = (np.interp(f_state, grid, xs), np.interp(f_state, grid, ys), np.interp(f_state, grid, ths))
        goal = (xs[-1], ys[-1]) if f0 + ratio * steps > n - 1.0 else None
        for _ in range(p.iterations):
            self._u = self._smooth(self._iterate(self._u, (x1_m, x2_m, theta_rad), ref, goal))
        v, w = self._feasible(float(self._u[0, 0]), float(self._u[0, 1]))
        # Warm start: the sequence shifted by one period, its last control held.
        shift = np.arange(steps, dtype=np.float64) + self.period_s / self.rollout_step_s
        idx = np.arange(steps, dtype=np.float64)
        self._u = np.stack((np.interp(shift, idx, self._u[:, 0]), np.interp(shift, idx, self._u[:, 1])), axis=1)
        return self._emit(k, v, w, x1_m, x2_m, theta_rad, reference)

    def _feasible(self, v: float, w: float) -> tuple[float, float]:
        """``(v, w)`` held to the wheel limits over one *period* from the wheels applied last.

        The smoothing (negative filter taps) may leave the sequence's first
        control a little outside the limits, and the rollouts' acceleration
        step may be longer than the period: this makes the command one
        the firmware's limiter leaves unchanged (curvature kept for the speed
        limit, each wheel moved by at most ``a T``).
        """
        r, hb = self._r_m, self._half_b_m
        left, right = (v - w * hb) / r, (v + w * hb) / r
        if self._wmax is not None:
            top = self._wmax * INSIDE
            peak = max(abs(left), abs(right))
            if peak > top:
                left, right = left * top / peak, right * top / peak
        if self._amax is not None:
            step = self._amax * self.period_s * INSIDE
            v0, w0 = self._last
            pl, pr = (v0 - w0 * hb) / r, (v0 + w0 * hb) / r
            left, right = min(max(left, pl - step), pl + step), min(max(right, pr - step), pr + step)
        return 0.5 * r * (left + right), 0.5 * r * (right - left) / hb

    def _smooth(self, u: Array) -> Array:
        """Nav2's Savitzky-Golay filter over the sequence, padded with the last four applied controls
        before it and its last control after it."""
        padded = np.concatenate((self._history, u, np.repeat(u[-1:], 4, axis=0)))
        return np.stack([np.convolve(padded[:, c], SAVITZKY_GOLAY, mode="valid") for c in (0, 1)], axis=1)

    def _constrain(self, v: Array, w: Array) -> tuple[Array, Array, Array, Array, Array]:
        """The samples limited: ``(v, w, left, right, excess)``, excess over the limits (rad/s) per step."""
        r, hb, dt = self._r_m, self._half_b_m, self.rollout_step_s
        left, right = (v - w * hb) / r, (v + w * hb) / r
        excess = np.zeros_like(v)
        if self._wmax is not None:
            peak = np.maximum(np.abs(left), np.abs(right))
            excess += np.maximum(np.abs(left) - self._wmax, 0.0) + np.maximum(np.abs(right) - self._wmax, 0.0)
            scale = np.minimum(1.0, self._wmax / np.maximum(peak, 1e-300))
            left, right = left * scale, right * scale
        v0, w0 = self._last
        prev_l = np.full(v.shape[0], (v0 - w0 * hb) / r)
        prev_r = np.full(v.shape[0], (v0 + w0 * hb) / r)
        if self._amax is not None:
            step = self._amax * dt
            for j in range(v.shape[1]):
                lj, rj = left[:, j], right[:, j]
                excess[:, j] += (np.maximum(np.abs(lj - prev_l) - step, 0.0)
                                 + np.maximum(np.abs(rj - prev_r) - step, 0.0))
                prev_l = np.clip(lj, prev_l - step, prev_l + step)
                prev_r = np.clip(rj, prev_r - step, prev_r + step)
                left[:, j], right[:, j] = prev_l, prev_r
        return 0.5 * r * (left + right), 0.5 * r * (right - left) / hb, left, right, excess

    def _iterate(self, u: Array, pose: tuple[float, float, float], ref: tuple[Array, Array, Array],
                 goal: tuple[float, float] | None) -> Array:
        """One sample / score / re-weight pass: the new control sequence (``rollout_steps x 2``)."""
        p = self.params
        dt = self.rollout_step_s
        eps = self._rng.standard_normal((p.batch_size, self.rollout_steps, 2))
        eps[:, :, 0] *= p.v_std_mps
        eps[:, :, 1] *= p.w_std_radps
        v, w, left, right, excess = self._constrain(u[None, :, 0] + eps[:, :, 0], u[None, :, 1] + eps[:, :, 1])
        # Rollout of the unicycle, midpoint heading over each step.
        x0, y0, th0 = pose
        th_end = th0 + np.cumsum(w * dt, axis=1)
        th_mid = th_end - 0.5 * w * dt
        x = x0 + np.cumsum(v * dt * np.cos(th_mid), axis=1)
        y = y0 + np.cumsum(v * dt * np.sin(th_mid), axis=1)
        xr, yr, thr = ref
        dx, dy = x - xr, y - yr
        cost = p.path_follow_weight * np.mean(np.hypot(dx, dy), axis=1)
        cost += p.path_align_weight * np.mean(np.abs(np.cos(thr) * dy - np.sin(thr) * dx), axis=1)
        cost += p.path_angle_weight * np.mean(np.abs(np.remainder(th_end - thr + math.pi, 2.0 * math.pi)
                                                     - math.pi), axis=1)
        if goal is not None:
            cost += p.goal_weight * np.mean(np.hypot(x - goal[0], y - goal[1]), axis=1)
        cost += p.constraint_weight * dt * np.sum(excess, axis=1)
        # Effort: wheel accelerations along the rollout, from the wheels applied last.
        r, hb = self._r_m, self._half_b_m
        v0, w0 = self._last
        dl = np.diff(left, axis=1, prepend=(v0 - w0 * hb) / r)
        dr = np.diff(right, axis=1, prepend=(v0 + w0 * hb) / r)
        norm = 1.0 if self._amax is None else (self._amax * dt) ** 2
        cost += p.smoothness_weight * np.mean(dl * dl + dr * dr, axis=1) / norm
        cost += p.gamma * np.sum(u[None, :, 0] * eps[:, :, 0] / p.v_std_mps ** 2
                                 + u[None, :, 1] * eps[:, :, 1] / p.w_std_radps ** 2, axis=1)
        weight = np.exp(-(cost - np.min(cost)) / p.temperature)
        weight /= np.sum(weight)
        return np.stack((weight @ v, weight @ w), axis=1)
