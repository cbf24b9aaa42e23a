"""The fusion's Kalman updates: an external pose, and a gyro's heading increment.

Both act on the whole state ``x`` (6 entries, or 8 with a gyro: see
:mod:`firmware_model.fusion.gyro`) and its covariance ``P``; neither clamps
the geometry (the filter does). Each returns the new state and covariance,
the innovation and its normalised square, or ``None`` when the innovation's
covariance cannot be inverted.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from firmware_model.fusion.gyro import BIAS, CLONE, HeadingIncrement
from firmware_model.fusion.measurements import PoseMeasurement

Array = npt.NDArray[np.float64]
Vec = tuple[float, ...]
_TWO_PI = 2.0 * math.pi
_TH = 2


def wrap(a: float) -> float:
    """``a`` wrapped into ``[-pi, pi)``."""
    return (a + math.pi) % _TWO_PI - math.pi


def pose_update(x: Vec, p: Array, m: PoseMeasurement) -> tuple[Vec, Array, tuple[float, float, float], float] | None:
    """The update of ``(x, p)`` by the pose ``m``: ``(x+, P+, innovation, nis)``.

    ``H`` selects the position (and the heading, when measured): the first
    ``n`` states, so ``P H^T`` and ``H P H^T`` are slices of ``P``.
    """
    y: tuple[float, ...]
    if m.theta_rad is None:
        n = 2
        y = (m.x1_m - x[0], m.x2_m - x[1])
        r = np.array(((m.var_x1_m2, m.cov_x1x2_m2), (m.cov_x1x2_m2, m.var_x2_m2)))
    else:
        n = 3
        y = (m.x1_m - x[0], m.x2_m - x[1], wrap(m.theta_rad - x[2]))
        r = np.array(((m.var_x1_m2, m.cov_x1x2_m2, 0.0), (m.cov_x1x2_m2, m.var_x2_m2, 0.0),
                      (0.0, 0.0, m.var_theta_rad2)))
    try:
        s_inv = np.linalg.inv(p[:n, :n] + r)
    except np.linalg.LinAlgError:
        return None
    yv = np.array(y)
    w = s_inv @ yv
    nis = float(yv @ w)
    gain = p[:, :n] @ s_inv
    dx = (p[:, :n] @ w).tolist()
    p_new = p - gain @ p[:n, :]          # (I - K H) P
    p_new = 0.5 * (p_new + p_new.T)
    innovation = (y[0], y[1], y[2]) if len(y) == 3 else (y[0], y[1], math.nan)
    return tuple(a + d for a, d in zip(x, dx, strict=True)), p_new, innovation, nis


def reclone(x: Vec, p: Array) -> tuple[Vec, Array]:
    """(G5): the cloned heading re-taken from the heading now."""
    p = p.copy()
    p[CLONE, :] = p[_TH, :]
    p[:, CLONE] = p[:, _TH]
    p[CLONE, CLONE] = p[_TH, _TH]
    return (*x[:CLONE], x[_TH]), p


def heading_update(x: Vec, p: Array, inc: HeadingIncrement) -> tuple[Vec, Array, float, float] | None:
    """(G2)-(G4): the update of ``(x, p)`` by a heading increment, then (G5); ``(x+, P+, y, nis)``.

    An increment without a measurement (``z_rad`` ``None``) only re-clones.
    """
    if inc.z_rad is None:
        x_new, p_new = reclone(x, p)
        return x_new, p_new, math.nan, math.nan
    dt = inc.dt_s
    ph = p[:, _TH] + dt * p[:, BIAS] - p[:, CLONE]                    # P H^T
    s = float(ph[_TH] + dt * ph[BIAS] - ph[CLONE]) + inc.var_rad2      # H P H^T + R
    if not (math.isfinite(s) and s > 0.0):
        return None
    y = wrap(inc.z_rad - (x[_TH] - x[CLONE] + x[BIAS] * dt))
    k = ph / s
    p_new = p - np.outer(k, ph)                                      # P - K S K^T
    p_new = 0.5 * (p_new + p_new.T)
    dx = (k * y).tolist()
    x_new, p_new = reclone(tuple(a + d for a, d in zip(x, dx, strict=True)), p_new)
    return x_new, p_new, y, y * y / s
