r"""Both wheel radii and the track width from wheel angles and an external pose record.

The model is the fusion's process model (:mod:`firmware_model.fusion.motion`):
over an encoder sample the wheels turn by ``(dphi_l, dphi_r)``, the heading by
``dtheta = (r_r dphi_r - r_l dphi_l) / b`` and the midpoint runs the arc of
length ``d = (r_l dphi_l + r_r dphi_r) / 2`` along the mid heading, chord
``d c(dtheta)`` with ``c(a) = sin(a/2) / (a/2)``.

Batch least squares in two linear stages
----------------------------------------
The poses are cut into windows of at least ``window_s`` (consecutive, not
overlapping). In window ``w`` the wheels turn by ``Phi_l``, ``Phi_r`` and the
heading by ``Delta theta_w`` (measured), the midpoint by ``Delta p_w``.

1. **Heading** is linear in the wheel angles whatever the motion, so with
   ``u = r_l / b`` and ``v = r_r / b``

   .. math:: \Delta\theta_w = v \Phi_{r,w} - u \Phi_{l,w}

   is one linear equation per window: ``(u, v)`` by least squares. A wrong
   track width scales the turning (``u + v``), unequal radii bend the
   straights (``v - u``): both show as soon as the runs drive straight and turn.
2. **Distance** gives the scale. With ``(u, v)`` known, integrating the model
   over the window's encoder samples from its measured start heading gives
   the heading of every sample, and the displacement is ``b`` times a known
   vector (``r_l = u b``, ``r_r = v b``):

   .. math:: \Delta p_w = b \, g_w, \quad
             g_w = \sum_k \tfrac{1}{2}(u\,\delta\phi_{l,k} + v\,\delta\phi_{r,k})\,
                   c(\delta\theta_k)\,(\cos\gamma_k, \sin\gamma_k),

   ``gamma_k`` the mid heading of sample ``k``: one linear equation in ``b``
   per window and axis, ``b = sum g.Delta p / sum |g|^2``.

Then ``r_l = u b``, ``r_r = v b``. Uncertainty from the residuals: ``s^2
(A^T A)^{-1}`` for ``(u, v)`` (``s^2`` the residual variance of stage 1),
propagated through ``(r_l, r_r, b) = (u b(u, v), v b(u, v), b(u, v))`` (stage 2
re-solved at nearby ``(u, v)`` for the derivatives: an over-estimated turn
rate comes with an under-estimated track width and nearly unchanged radii),
plus stage 2's own ``s_p^2 / sum |g|^2`` along ``(u, v, 1)``. Windows that
share an end pose are taken as independent: a sigma to judge the fit by, not
a bound.

Online cross-check
------------------
:func:`online_estimate` runs the robot's own estimator
(:class:`firmware_model.fusion.PoseFusion`, geometry as states) over the same
increments and poses (as a 20 Hz external source of 5 mm and 5 mrad),
forward, in one or more passes (each started from the previous one's
geometry): what the online estimate of the localisation issue converges to
on the same data, to set beside the batch fit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from firmware_model.fusion import FusionTuning, Geometry, PoseFusion, PoseMeasurement
from hil_sim.calibration_data import Array, CalibrationInputError, PoseTrack, Recording, WheelAngles, recording


@dataclass(frozen=True, slots=True)
class CalibrationFit:
    """The fitted geometry with its sigmas, and how well the data fit it.

    Attributes
    ----------
    geometry
        Radii, track width and their standard deviations (m).
    windows, poses
        Windows fitted and poses they span.
    rms_heading_rad, rms_position_m
        Residuals per window of the two stages.
    distance_m, turned_rad
        Driven (midpoint path length) and turned (sum of ``|dtheta|``) by the fitted model.
    """

    geometry: Geometry
    windows: int
    poses: int
    rms_heading_rad: float
    rms_position_m: float
    distance_m: float
    turned_rad: float


@dataclass(frozen=True, slots=True)
class _Window:
    theta0: float
    dtheta: float
    dp: tuple[float, float]
    dl: Array        # the wheels' increments over the window's encoder samples
    dr: Array


def _windows(rec: Recording, window_s: float) -> list[_Window]:
    p, w = rec.poses, rec.wheels
    out: list[_Window] = []
    i = 0
    n = len(p.t_s)
    while i < n - 1:
        j = int(np.searchsorted(p.t_s, p.t_s[i] + window_s - 1e-9, side="left"))
        if j >= n:
            break
        ta, tb = p.t_s[i], p.t_s[j]
        inner = w.t_s[(w.t_s > ta) & (w.t_s < tb)]
        grid = np.concatenate(([ta], inner, [tb]))
        left, right = w.at(grid)
        out.append(_Window(float(p.theta_rad[i]), float(p.theta_rad[j] - p.theta_rad[i]),
                           (float(p.x1_m[j] - p.x1_m[i]), float(p.x2_m[j] - p.x2_m[i])),
                           np.diff(left), np.diff(right)))
        i = j
    return out


def _chord_vector(win: _Window, u: float, v: float) -> tuple[float, float, float, float]:
    """``g_w`` of stage 2 (per unit ``b``), the path length and the turning it implies per unit ``b``."""
    dth = v * win.dr - u * win.dl
    gamma = win.theta0 + np.cumsum(dth) - 0.5 * dth
    q = 0.5 * (u * win.dl + v * win.dr) * np.sinc(dth / (2.0 * math.pi))   # np.sinc(x) = sin(pi x)/(pi x)
    return (float(np.sum(q * np.cos(gamma))), float(np.sum(q * np.sin(gamma))),
            float(np.sum(np.abs(0.5 * (u * win.dl + v * win.dr)))), float(np.sum(np.abs(dth))))


def _stage2(wins: Sequence[_Window], u: float, v: float) -> tuple[float, float, Array]:
    """Stage 2 at ``(u, v)``: ``b``, the residual variance and the chord vectors (with length, turning)."""
    g = np.array([_chord_vector(w, u, v) for w in wins])
    dp = np.array([w.dp for w in wins])
    gg = float(np.sum(g[:, :2] ** 2))
    b = float(np.sum(g[:, :2] * dp)) / gg
    res2 = dp - b * g[:, :2]
    s2 = float(np.sum(res2 ** 2)) / max(2 * len(wins) - 1, 1)
    return b, s2 / gg, np.column_stack((g, np.sum(res2 ** 2, axis=1)))


def _covariance(wins: Sequence[_Window], u: float, v: float, b: float, cov_uv: Array, var_b: float) -> Array:
    """Covariance of ``(r_l, r_r, b)``: stage 1's through ``r = (u b(u, v), v b(u, v), b(u, v))``, plus stage 2's.

    ``b`` depends on ``(u, v)`` (a turn rate over-estimated comes with a track
    width under-estimated, the radii almost unchanged), so the derivatives of
    ``b`` are taken by central differences of stage 2.
    """
    h = 1e-6 * max(abs(u), abs(v))
    db_du = (_stage2(wins, u + h, v)[0] - _stage2(wins, u - h, v)[0]) / (2.0 * h)
    db_dv = (_stage2(wins, u, v + h)[0] - _stage2(wins, u, v - h)[0]) / (2.0 * h)
    j = np.array(((b + u * db_du, u * db_dv), (v * db_du, b + v * db_dv), (db_du, db_dv)))
    k = np.array((u, v, 1.0))
    out: Array = j @ cov_uv @ j.T + var_b * np.outer(k, k)
    return out


def fit_geometry(recordings: Sequence[Recording], *, window_s: float = 1.0) -> CalibrationFit:
    """The two-stage least squares of the module docstring over every recording's windows.

    Raises
    ------
    CalibrationInputError
        Too few windows, or runs that never turn (or never drive straight):
        the geometry is then not observable.
    """
    wins = [w for rec in recordings for w in _windows(rec, window_s)]
    if len(wins) < 4:
        raise CalibrationInputError(f"{len(wins)} windows of {window_s:g} s: the runs are too short to fit")
    a = np.array([(-w.dl.sum(), w.dr.sum()) for w in wins])
    y = np.array([w.dtheta for w in wins])
    ata = a.T @ a
    if np.linalg.cond(ata) > 1e12:
        raise CalibrationInputError("the runs do not both drive straight and turn: radii and track width "
                                    "cannot be told apart (drive the umbmark scenario)")
    uv = np.linalg.solve(ata, a.T @ y)
    u, v = float(uv[0]), float(uv[1])
    res1 = y - a @ uv
    cov_uv = float(res1 @ res1) / max(len(wins) - 2, 1) * np.linalg.inv(ata)
    b, var_b, g = _stage2(wins, u, v)
    cov = _covariance(wins, u, v, b, cov_uv, var_b)
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    geometry = Geometry(u * b, v * b, b, float(sig[0]), float(sig[1]), float(sig[2]))
    poses = sum(len(r.poses.t_s) for r in recordings)
    return CalibrationFit(geometry, len(wins), poses, math.sqrt(float(res1 @ res1) / len(wins)),
                          math.sqrt(float(g[:, 4].sum()) / len(wins)), b * float(g[:, 2].sum()),
                          float(g[:, 3].sum()))


def _motion_start(t: Array, moved: Array, threshold: float) -> float:
    """The first time ``moved`` (a distance from the start) exceeds ``threshold``."""
    idx = np.flatnonzero(moved > threshold)
    if len(idx) == 0:
        raise CalibrationInputError("the recording never moves: nothing to calibrate from")
    return float(t[idx[0]])


def _heading_rss(wheels: WheelAngles, poses: PoseTrack, offset_s: float, window_s: float) -> float:
    try:
        wins = _windows(recording("", wheels, poses.shifted(offset_s), "", ""), window_s)
    except CalibrationInputError:
        return math.inf
    if len(wins) < 4:
        return math.inf
    a = np.array([(-w.dl.sum(), w.dr.sum()) for w in wins])
    y = np.array([w.dtheta for w in wins])
    res = y - a @ np.linalg.lstsq(a, y, rcond=None)[0]
    return float(res @ res) / len(wins)


def estimate_time_offset(wheels: WheelAngles, poses: PoseTrack, *, search_s: float = 0.5,
                         window_s: float = 1.0) -> float:
    """The offset to add to the pose times to put them on the wheel angles' clock.

    Coarse: the moments each record starts to move (a wheel turns 0.05 rad;
    the robot moves 5 mm or turns 5 mrad) are the same moment. Fine: the offset
    within ``search_s`` of that which minimises stage 1's residual (the heading
    is linear in the wheel angles only when both are read at the same times):
    a 10 ms grid, then a golden-section search to 0.1 ms.
    """
    wheel_moved = np.abs(wheels.left_rad - wheels.left_rad[0]) + np.abs(wheels.right_rad - wheels.right_rad[0])
    pose_moved = np.maximum(np.hypot(poses.x1_m - poses.x1_m[0], poses.x2_m - poses.x2_m[0]),
                            np.abs(poses.theta_rad - poses.theta_rad[0]))
    coarse = _motion_start(wheels.t_s, wheel_moved, 0.05) - _motion_start(poses.t_s, pose_moved, 0.005)
    grid = coarse + np.linspace(-search_s, search_s, int(round(2 * search_s / 0.01)) + 1)
    costs = [_heading_rss(wheels, poses, float(o), window_s) for o in grid]
    best = int(np.argmin(costs))
    if not math.isfinite(costs[best]):
        raise CalibrationInputError("the wheel angles and the poses cannot be put on one clock")
    lo, hi = float(grid[max(best - 1, 0)]), float(grid[min(best + 1, len(grid) - 1)])
    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    while hi - lo > 1e-4:
        m1, m2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if _heading_rss(wheels, poses, m1, window_s) < _heading_rss(wheels, poses, m2, window_s):
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


def _samples(rec: Recording, ta: float, tb: float) -> list[tuple[float, float, float]]:
    w = rec.wheels
    inner = w.t_s[(w.t_s > ta) & (w.t_s < tb)]
    grid = np.concatenate(([ta], inner, [tb]))
    left, right = w.at(grid)
    return list(zip(grid[1:].tolist(), np.diff(left).tolist(), np.diff(right).tolist(), strict=True))


def online_estimate(recordings: Sequence[Recording], nominal: Geometry, *, passes: int = 2,
                    pose_sigma_m: float = 5e-3, heading_sigma_rad: float = 5e-3,
                    min_interval_s: float = 0.05) -> Geometry:
    """The geometry :class:`~firmware_model.fusion.PoseFusion` learns from the same data (module docstring).

    The poses are taken as an external source of at most ``1 / min_interval_s``
    (20 Hz) with the given sigmas (a motion-capture system's, 5 mm and 5 mrad),
    each fused at its own time; each pass over every recording starts from the
    geometry (and its sigmas) of the one before. Far tighter sigmas on a
    200 Hz record make the filter chase the encoder stamps' jitter.
    """
    tuning = FusionTuning(geometry_walk_per_sqrt_m=0.0, gate_chi2=None)
    geometry = nominal
    for _ in range(passes):
        for rec in recordings:
            p = rec.poses
            f = PoseFusion(geometry, tuning, pose=(float(p.x1_m[0]), float(p.x2_m[0]), float(p.theta_rad[0])),
                           t_s=float(p.t_s[0]))
            t_last = float(p.t_s[0])
            for j in range(1, len(p.t_s)):
                t = float(p.t_s[j])
                if t - t_last < min_interval_s - 1e-9:
                    continue
                f.predict(_samples(rec, t_last, t))
                f.fuse(PoseMeasurement(t, float(p.x1_m[j]), float(p.x2_m[j]), float(p.theta_rad[j]),
                                       pose_sigma_m ** 2, 0.0, pose_sigma_m ** 2, heading_sigma_rad ** 2), t)
                t_last = t
            geometry = f.geometry
    return geometry
