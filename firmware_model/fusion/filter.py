"""An extended Kalman filter of the robot's pose and geometry: wheel odometry fused with an external pose.

The process model is the wheel odometry itself (:mod:`firmware_model.fusion.motion`),
integrated for every encoder sample with the *estimated* wheel radii and track
width; an external pose (motion capture, visual or lidar odometry, RTK GPS)
is the measurement, and so is the heading increment of a yaw-rate gyro
(:mod:`firmware_model.fusion.gyro`: the gyro's bias a state, the heading
cloned at the start of each interval). Three things make it usable on a
robot:

- **Late measurements** are fused at their own time stamp. The filter keeps a
  short history of its state (:mod:`firmware_model.fusion.history`: one node
  per control cycle, split where a measurement was fused), goes back to the
  stamp, fuses there, and replays the encoder samples since then, fusing
  again on the way what was fused after the stamp. A measurement older than
  the history (``horizon_s``) is dropped and counted.
- **Outliers** are gated: a measurement whose squared Mahalanobis distance
  (its normalised innovation) exceeds ``gate_chi2`` is rejected and counted,
  and changes nothing.
- **Geometry** (both wheel radii and the track width) is part of the state
  when ``learn_geometry`` is on: the external pose makes it observable as
  soon as the robot drives and turns. Its estimate and variance are read with
  :attr:`PoseFusion.geometry` and saved as a calibration the next run starts
  from.

Plain floats throughout: the per-sample mean, and the covariance (6 x 6, or
8 x 8 with a gyro; :mod:`firmware_model.fusion.covariance`: at this size
numpy's cost per call is most of the work), which is propagated once per
cycle over the cycle's net wheel increments (the covariance need not be as
exact as the mean). The updates' equations are in
:mod:`firmware_model.fusion.update`. Time arrives as an argument; nothing
here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from typing import cast

from firmware_model.fusion.covariance import Array, Matrix, as_array, diagonal, propagate
from firmware_model.fusion.gyro import BIAS, GyroIntegrator, HeadingIncrement, YawRateSample
from firmware_model.fusion.history import Increment, Node, Update, Vec, split
from firmware_model.fusion.measurements import (
    FUSED,
    INVALID,
    REJECTED,
    TOO_OLD,
    FusionCounts,
    FusionOutcome,
    Geometry,
    PoseMeasurement,
)
from firmware_model.fusion.motion import State, advance, jacobians
from firmware_model.fusion.tuning import FusionTuning, GyroTuning
from firmware_model.fusion.update import heading_update, pose_update

__all__ = ["FUSED", "GEOMETRY_BOUND", "INVALID", "REJECTED", "TOO_OLD", "FusionCounts", "FusionOutcome",
           "FusionTuning", "Geometry", "GyroTuning", "Increment", "PoseFusion", "PoseMeasurement"]

#: Geometry estimates are kept within this factor of the nominal value (a diverged filter never
#: hands the odometry a radius of zero or a track width of ten metres).
GEOMETRY_BOUND = 0.2
_NAN3 = (math.nan, math.nan, math.nan)


class PoseFusion:
    """Wheel odometry fused with an external pose (and a gyro); the geometry learnt on the way.

    Parameters
    ----------
    geometry
        The initial geometry (the configured one, or a calibration); its
        sigmas, when non-zero, are the initial uncertainty, else the
        tuning's relative ones are used.
    tuning
        Noise model and limits; ``tuning.gyro`` adds the gyro's bias and the
        cloned heading to the state.
    pose, t_s
        Initial pose and time.
    """

    def __init__(self, geometry: Geometry, tuning: FusionTuning, *,
                 pose: tuple[float, float, float] = (0.0, 0.0, 0.0), t_s: float = 0.0) -> None:
        self.tuning = tuning
        self.nominal = (geometry.wheel_radius_left_m, geometry.wheel_radius_right_m, geometry.track_width_m)
        self.counts = FusionCounts()
        self.last_fused_s: float | None = None
        self._geometry_sigma = self._initial_geometry_sigma(geometry)
        gyro = tuning.gyro
        #: The gyro's samples integrated (``None``: no gyro).
        self.integrator = GyroIntegrator(gyro.max_gap_s) if gyro is not None else None
        self._x: Vec = (*pose, *self.nominal, *((0.0, pose[2]) if gyro is not None else ()))
        self._p = self._initial_covariance()
        self._t = t_s
        self._clone_t = t_s
        self._nodes: deque[Node] = deque()
        self._push(t_s)

    # ----- set-up -------------------------------------------------------------------------------

    def _initial_geometry_sigma(self, g: Geometry) -> tuple[float, float, float]:
        if not self.tuning.learn_geometry:
            return (0.0, 0.0, 0.0)
        tu = self.tuning
        return (g.sigma_left_m or tu.initial_radius_sigma_rel * g.wheel_radius_left_m,
                g.sigma_right_m or tu.initial_radius_sigma_rel * g.wheel_radius_right_m,
                g.sigma_track_m or tu.initial_track_sigma_rel * g.track_width_m)

    def _initial_covariance(self) -> Matrix:
        tu = self.tuning
        sp, sh = tu.initial_position_sigma_m, tu.initial_heading_sigma_rad
        diag = [sp * sp, sp * sp, sh * sh, *(s * s for s in self._geometry_sigma)]
        if tu.gyro is None:
            return diagonal(diag)
        p = diagonal([*diag, tu.gyro.initial_bias_sigma_radps ** 2, sh * sh])
        p[2][7] = p[7][2] = sh * sh   # the clone is the heading at start
        return p

    def reset(self, pose: tuple[float, float, float], t_s: float) -> None:
        """Put the robot at ``pose`` at ``t_s``: the pose's uncertainty restarts, the geometry (and bias) kept."""
        gyro = self.tuning.gyro is not None
        self._x = (*pose, *self._x[3:6], *((self._x[BIAS], pose[2]) if gyro else ()))
        p = [[0.0, 0.0, 0.0, *row[3:]] for row in self._p]
        p[0] = [0.0] * len(p)
        p[1] = [0.0] * len(p)
        p[2] = [0.0] * len(p)
        tu = self.tuning
        p[0][0] = p[1][1] = tu.initial_position_sigma_m ** 2
        p[2][2] = tu.initial_heading_sigma_rad ** 2
        if gyro:
            p[7] = list(p[2])
            for row in p:
                row[7] = row[2]
        self._p = p
        self._t = t_s
        self._clone_t = t_s
        self._nodes.clear()
        self._push(t_s)

    def _push(self, t_s: float) -> None:
        self._nodes.append(Node(t_s, self._x, self._p, []))

    # ----- reading ------------------------------------------------------------------------------

    @property
    def pose(self) -> tuple[float, float, float]:
        """The fused ``(x1_m, x2_m, theta_rad)`` at the newest encoder sample."""
        return self._x[0], self._x[1], self._x[2]

    @property
    def time_s(self) -> float:
        """The time of the newest encoder sample integrated."""
        return self._t

    @property
    def covariance(self) -> Array:
        """The 6 x 6 covariance of ``(x1, x2, theta, r_left, r_right, b)`` (a copy, a numpy array)."""
        return as_array(self._p, 6)

    @property
    def geometry(self) -> Geometry:
        """The geometry the odometry is integrated with now, and its standard deviations."""
        p, x = self._p, self._x
        return Geometry(x[3], x[4], x[5],
                        math.sqrt(max(p[3][3], 0.0)), math.sqrt(max(p[4][4], 0.0)), math.sqrt(max(p[5][5], 0.0)))

    @property
    def gyro_bias(self) -> tuple[float, float] | None:
        """The gyro's bias and its standard deviation (rad/s); ``None`` without a gyro."""
        if self.tuning.gyro is None:
            return None
        return self._x[BIAS], math.sqrt(max(float(self._p[BIAS][BIAS]), 0.0))

    def heading_sigma_rad(self) -> float:
        """The heading's standard deviation (rad)."""
        return math.sqrt(max(self._p[2][2], 0.0))

    def position_sigma_m(self) -> float:
        """The standard deviation along the position's worst direction (m)."""
        p = self._p
        a, b, c = p[0][0], p[0][1], p[1][1]
        half_tr = 0.5 * (a + c)
        return math.sqrt(max(half_tr + math.sqrt(max(0.25 * (a - c) ** 2 + b * b, 0.0)), 0.0))

    # ----- prediction ---------------------------------------------------------------------------

    def predict(self, samples: Iterable[Increment]) -> None:
        """Integrate one cycle's encoder samples (time order) and propagate the covariance over them.

        Samples at or before the newest one already integrated are ignored;
        non-finite increments are skipped (the caller's odometry rules
        decide what a plausible increment is).
        """
        node = self._nodes[-1]
        fresh = [smp for smp in samples
                 if smp[0] > self._t and math.isfinite(smp[1]) and math.isfinite(smp[2])]
        if not fresh:
            return
        x0 = self._x
        self._x = self._advance(x0, fresh)
        self._p = self._propagate(self._p, x0, fresh, self._t)
        self._t = fresh[-1][0]
        node.samples.extend(fresh)
        self._push(self._t)
        self._trim()

    def _trim(self) -> None:
        horizon = self._t - self.tuning.horizon_s
        nodes = self._nodes
        while len(nodes) > 2 and nodes[1].t0_s < horizon:
            nodes.popleft()

    def _advance(self, x: Vec, samples: Sequence[Increment]) -> Vec:
        """``x`` after the wheel increments ``samples`` (the arc of each), the geometry kept in bounds."""
        return self._clamped((*advance(cast(State, x[:6]), samples), *x[6:]))

    def _propagate(self, p: Matrix, x0: Vec, samples: Sequence[Increment], t0_s: float) -> Matrix:
        """``F P F^T + G Sigma G^T + Q`` over the net increments of ``samples`` from ``x0`` at ``t0_s``."""
        dl = 0.0
        dr = 0.0
        for smp in samples:
            dl += smp[1]
            dr += smp[2]
        f, g = jacobians(cast(State, x0[:6]), dl, dr)
        tu = self.tuning
        q = tu.wheel_noise_rad * tu.wheel_noise_rad
        out = propagate(p, f, g, tu.wheel_slip_var_per_rad * abs(dl) + q, tu.wheel_slip_var_per_rad * abs(dr) + q)
        if tu.learn_geometry and tu.geometry_walk_per_sqrt_m > 0.0:
            w2 = tu.geometry_walk_per_sqrt_m ** 2 * 0.5 * abs(x0[3] * dl + x0[4] * dr)
            out[3][3] += w2 * x0[3] * x0[3]
            out[4][4] += w2 * x0[4] * x0[4]
            out[5][5] += w2 * x0[5] * x0[5]
        if tu.gyro is not None:
            out[BIAS][BIAS] += tu.gyro.bias_walk ** 2 * max(samples[-1][0] - t0_s, 0.0)
        return out

    def _clamped(self, x: Vec) -> Vec:
        if not self.tuning.learn_geometry:
            return x
        nl, nr, nb = self.nominal
        lo, hi = 1.0 - GEOMETRY_BOUND, 1.0 + GEOMETRY_BOUND
        rl, rr, b = x[3], x[4], x[5]
        if lo * nl <= rl <= hi * nl and lo * nr <= rr <= hi * nr and lo * nb <= b <= hi * nb:
            return x
        return (x[0], x[1], x[2], min(max(rl, lo * nl), hi * nl), min(max(rr, lo * nr), hi * nr),
                min(max(b, lo * nb), hi * nb), *x[6:])

    # ----- fusion: an external pose -------------------------------------------------------------

    def fuse(self, m: PoseMeasurement, now_s: float) -> FusionOutcome:
        """Fuse one external pose at its own time stamp; a late one is fused in the past and replayed.

        Never raises on bad data: a non-finite measurement is ``invalid``, one
        older than the history ``too_old``, one that fails the gate
        ``rejected``; each is counted and changes nothing.
        """
        age = now_s - m.t_s if math.isfinite(m.t_s) else math.nan
        if not m.finite():
            self.counts.invalid += 1
            return FusionOutcome(INVALID, age, _NAN3, math.nan)
        t_m = min(m.t_s, self._t)   # a pose newer than the newest encoder sample is fused at that sample
        index = self._node_at(t_m) if t_m >= self._t - self.tuning.horizon_s else None
        if index is None:
            self.counts.too_old += 1
            return FusionOutcome(TOO_OLD, age, _NAN3, math.nan)
        before, after, x_m, p_m = self._state_at(self._nodes[index], t_m)
        update = pose_update(x_m, p_m, m)
        if update is None:
            self.counts.invalid += 1
            return FusionOutcome(INVALID, age, _NAN3, math.nan)
        x_new, p_new, innovation, nis = update
        gate = self.tuning.gate_chi2
        if gate is not None and nis > gate:
            self.counts.rejected += 1
            return FusionOutcome(REJECTED, age, innovation, nis)
        old_pose = self.pose
        if index < len(self._nodes) - 2:   # older than the last cycle: fused in the past, replayed
            self.counts.late += 1
        self._commit(index, t_m, before, after, self._clamped(x_new), p_new, m)
        self._count(innovation, nis, t_m)
        return FusionOutcome(FUSED, age, innovation, nis, self._moved(old_pose))

    def _moved(self, old: tuple[float, float, float]) -> tuple[float, float, float]:
        new = self.pose
        return new[0] - old[0], new[1] - old[1], new[2] - old[2]

    def _count(self, innovation: tuple[float, float, float], nis: float, t_m: float) -> None:
        c = self.counts
        c.fused += 1
        c.nis_sum += nis
        d2 = innovation[0] ** 2 + innovation[1] ** 2
        c.innovation_sq_sum_m2 += d2
        c.max_innovation_m = max(c.max_innovation_m, math.sqrt(d2))
        self.last_fused_s = t_m if self.last_fused_s is None else max(self.last_fused_s, t_m)

    def _node_at(self, t_s: float) -> int | None:
        nodes = self._nodes
        if t_s < nodes[0].t0_s:
            return None
        for i in range(len(nodes) - 1, -1, -1):
            if nodes[i].t0_s <= t_s:
                return i
        return None

    def _state_at(self, node: Node, t_s: float) -> tuple[list[Increment], list[Increment], Vec, Matrix]:
        before, after = split(node, t_s)
        if not before:
            return before, after, node.x0, node.p0
        return (before, after, self._advance(node.x0, before),
                self._propagate(node.p0, node.x0, before, node.t0_s))

    # ----- fusion: the gyro ---------------------------------------------------------------------

    def take_yaw_rates(self, samples: Iterable[YawRateSample], now_s: float) -> FusionOutcome | None:
        """Take a cycle's gyro samples and fuse the heading increment they now cover (at most one).

        The increment runs from the cloned heading's time to the newest node
        of the history the samples reach (:mod:`firmware_model.fusion.gyro`);
        one the gate refuses is counted and dropped, and the interval
        restarts there, as after a gap. ``None``: no gyro, or nothing to fuse
        yet.
        """
        integ = self.integrator
        gyro = self.tuning.gyro
        if integ is None or gyro is None:
            return None
        for smp in samples:
            integ.add(smp)
        index = self._gyro_node(integ)
        if index is None:
            return None
        node = self._nodes[index]
        t_n, t_c = node.t0_s, self._clone_t
        restart = not integ.covers(t_c)
        dt = t_n - t_c
        inc = (HeadingIncrement(None, 0.0, 0.0) if restart else
               HeadingIncrement(integ.angle_at(t_n) - integ.angle_at(t_c), dt, gyro.noise_density ** 2 * dt))
        outcome = self._fuse_increment(index, inc, now_s)
        self._clone_t = t_n
        integ.trim(t_n)
        return outcome

    def _gyro_node(self, integ: GyroIntegrator) -> int | None:
        """The newest node after the clone's time that the gyro's samples cover."""
        nodes = self._nodes
        for i in range(len(nodes) - 1, -1, -1):
            t0 = nodes[i].t0_s
            if t0 <= self._clone_t:
                return None
            if integ.covers(t0):
                return i
        return None

    def _fuse_increment(self, index: int, inc: HeadingIncrement, now_s: float) -> FusionOutcome:
        node = self._nodes[index]
        age = now_s - node.t0_s
        c = self.counts
        result = heading_update(node.x0, node.p0, inc)
        if result is None:
            c.invalid += 1
            inc = HeadingIncrement(None, 0.0, 0.0)
            result = heading_update(node.x0, node.p0, inc)
            assert result is not None
        x_new, p_new, y, nis = result
        gate = self.tuning.gate_chi2
        verdict = FUSED
        if inc.z_rad is None:
            c.gyro_restarts += 1
        elif gate is not None and nis > gate:
            c.gyro_rejected += 1
            verdict = REJECTED
            inc = HeadingIncrement(None, 0.0, 0.0)
            recloned = heading_update(node.x0, node.p0, inc)
            assert recloned is not None
            x_new, p_new = recloned[0], recloned[1]
        else:
            c.gyro_fused += 1
            c.gyro_nis_sum += nis
        old_pose = self.pose
        self._commit(index, node.t0_s, [], node.samples, self._clamped(x_new), p_new, inc)
        return FusionOutcome(verdict, age, (math.nan, math.nan, y), nis, self._moved(old_pose))

    # ----- the history --------------------------------------------------------------------------

    def _commit(self, index: int, t_m: float, before: list[Increment], after: list[Increment],
                x: Vec, p: Matrix, update: Update) -> None:
        """Put the state fused at ``t_m`` (in node ``index``) into the history and replay to now."""
        nodes = self._nodes
        node = nodes[index]
        if before:
            node.samples = before
            index += 1
            nodes.insert(index, Node(t_m, x, p, after, [update]))
        else:   # fused at the node's own time: the node itself restarts from the fused state
            node.x0, node.p0, node.samples = x, p, after
            node.updates.append(update)
        self._replay(index)

    def _replay(self, start: int) -> None:
        """Rewrite the history after node ``start``: its increments integrated, its fusions made again."""
        nodes = self._nodes
        x, p = nodes[start].x0, nodes[start].p0
        for j in range(start, len(nodes)):
            n = nodes[j]
            if j > start:
                if n.updates:
                    x, p = self._refuse(n.updates, x, p)
                n.x0, n.p0 = x, p
            if n.samples:
                x0 = x
                x = self._advance(x, n.samples)
                p = self._propagate(p, x0, n.samples, n.t0_s)
        self._x, self._p = x, p
        # The newest node carries the current state and no samples yet (see predict).
        if nodes[-1].samples:
            self._push(self._t)

    def _refuse(self, updates: Sequence[Update], x: Vec, p: Matrix) -> tuple[Vec, Matrix]:
        """A node's own fusions made again on the replayed state (gated once already: not again)."""
        for u in updates:
            result = pose_update(x, p, u) if isinstance(u, PoseMeasurement) else heading_update(x, p, u)
            if result is not None:
                x, p = self._clamped(result[0]), result[1]
        return x, p
