"""The fusion's Kalman updates: an external pose, and a gyro's heading increment.

Both act on the whole state ``x`` (6 entries, or 8 with a gyro: see
:mod:`firmware_model.fusion.gyro`) and its covariance ``P`` (rows of plain
floats, symmetric: :mod:`firmware_model.fusion.covariance`); neither clamps
the geometry (the filter does). Each returns the new state and covariance
(symmetric: its upper half computed, the lower mirrored), the innovation
and its normalised square, or ``None`` when the innovation's covariance
cannot be inverted.
"""

from __future__ import annotations

import math

from firmware_model.fusion.covariance import Matrix
from firmware_model.fusion.gyro import BIAS, CLONE, HeadingIncrement
from firmware_model.fusion.measurements import PoseMeasurement

Vec = tuple[float, ...]
_TWO_PI = 2.0 * math.pi
_TH = 2


def wrap(a: float) -> float:
    """``a`` wrapped into ``[-pi, pi)``."""
    return (a + math.pi) % _TWO_PI - math.pi


def _inverse(m: PoseMeasurement, p: Matrix) -> tuple[float, ...] | None:
    """``S^-1 = (H P H^T + R)^-1`` by its cofactors, as 9 entries row by row (``None``: singular).

    Without a heading ``H`` selects the position: ``S`` is 2 x 2 and its
    inverse is padded with zeros to 3 x 3 (the heading's gain is then 0).
    """
    a, b, d = p[0][0] + m.var_x1_m2, p[0][1] + m.cov_x1x2_m2, p[1][1] + m.var_x2_m2
    if m.theta_rad is None:
        det = a * d - b * b
        if det == 0.0:
            return None
        return (d / det, -b / det, 0.0, -b / det, a / det, 0.0, 0.0, 0.0, 0.0)
    c, e, f = p[0][2], p[1][2], p[2][2] + m.var_theta_rad2
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        return None
    return (c00 / det, c01 / det, c02 / det, c01 / det, c11 / det, c12 / det, c02 / det, c12 / det, c22 / det)


def pose_update(x: Vec, p: Matrix, m: PoseMeasurement) -> tuple[Vec, Matrix, tuple[float, float, float], float] | None:
    """The update of ``(x, p)`` by the pose ``m``: ``(x+, P+, innovation, nis)``.

    ``H`` selects the position (and the heading, when measured): the first
    two or three states, so ``P H^T`` and ``H P H^T`` are rows and a block of
    ``P``; ``K = P H^T S^-1``, ``x+ = x + K y``, ``P+ = P - K H P``.
    """
    inv = _inverse(m, p)
    if inv is None:
        return None
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = inv
    y0, y1 = m.x1_m - x[0], m.x2_m - x[1]
    y2 = 0.0 if m.theta_rad is None else wrap(m.theta_rad - x[2])
    w0, w1, w2 = i00 * y0 + i01 * y1 + i02 * y2, i10 * y0 + i11 * y1 + i12 * y2, i20 * y0 + i21 * y1 + i22 * y2
    nis = y0 * w0 + y1 * w1 + y2 * w2
    p0, p1, p2 = p[0], p[1], p[2]
    # Row i of P H^T is (P[0][i], P[1][i], P[2][i]) (P is symmetric): its gain row and its state's step.
    gains = [(a * i00 + b * i10 + c * i20, a * i01 + b * i11 + c * i21, a * i02 + b * i12 + c * i22)
             for a, b, c in zip(p0, p1, p2, strict=True)]
    x_new = tuple(v + (a * w0 + b * w1 + c * w2) for v, a, b, c in zip(x, p0, p1, p2, strict=True))
    n = len(p)
    if n == 6:
        return x_new, _downdate6(p, gains), (y0, y1, math.nan if m.theta_rad is None else y2), nis
    p_new: Matrix = []
    for i, (k0, k1, k2) in enumerate(gains):
        ri = p[i]
        p_new.append([p_new[j][i] for j in range(i)]
                     + [ri[j] - (k0 * p0[j] + k1 * p1[j] + k2 * p2[j]) for j in range(i, n)])
    innovation = (y0, y1, math.nan if m.theta_rad is None else y2)
    return x_new, p_new, innovation, nis


def _downdate6(p: Matrix, gains: list[tuple[float, float, float]]) -> Matrix:
    """``P - K H P`` of a 6 x 6 ``P`` (no gyro), its upper half written out and mirrored: the loop of
    :func:`pose_update`, the same sums in the same order."""
    (p00, p01, p02, p03, p04, p05), (_, p11, p12, p13, p14, p15), (_, _, p22, p23, p24, p25) = p[0], p[1], p[2]
    p33, p34, p35 = p[3][3:]
    p44, p45 = p[4][4:]
    p55 = p[5][5]
    (a0, b0, c0), (a1, b1, c1), (a2, b2, c2), (a3, b3, c3), (a4, b4, c4), (a5, b5, c5) = gains
    q00 = p00 - (a0 * p00 + b0 * p01 + c0 * p02)
    q01 = p01 - (a0 * p01 + b0 * p11 + c0 * p12)
    q02 = p02 - (a0 * p02 + b0 * p12 + c0 * p22)
    q03 = p03 - (a0 * p03 + b0 * p13 + c0 * p23)
    q04 = p04 - (a0 * p04 + b0 * p14 + c0 * p24)
    q05 = p05 - (a0 * p05 + b0 * p15 + c0 * p25)
    q11 = p11 - (a1 * p01 + b1 * p11 + c1 * p12)
    q12 = p12 - (a1 * p02 + b1 * p12 + c1 * p22)
    q13 = p13 - (a1 * p03 + b1 * p13 + c1 * p23)
    q14 = p14 - (a1 * p04 + b1 * p14 + c1 * p24)
    q15 = p15 - (a1 * p05 + b1 * p15 + c1 * p25)
    q22 = p22 - (a2 * p02 + b2 * p12 + c2 * p22)
    q23 = p23 - (a2 * p03 + b2 * p13 + c2 * p23)
    q24 = p24 - (a2 * p04 + b2 * p14 + c2 * p24)
    q25 = p25 - (a2 * p05 + b2 * p15 + c2 * p25)
    q33 = p33 - (a3 * p03 + b3 * p13 + c3 * p23)
    q34 = p34 - (a3 * p04 + b3 * p14 + c3 * p24)
    q35 = p35 - (a3 * p05 + b3 * p15 + c3 * p25)
    q44 = p44 - (a4 * p04 + b4 * p14 + c4 * p24)
    q45 = p45 - (a4 * p05 + b4 * p15 + c4 * p25)
    q55 = p55 - (a5 * p05 + b5 * p15 + c5 * p25)
    return [[q00, q01, q02, q03, q04, q05], [q01, q11, q12, q13, q14, q15],
            [q02, q12, q22, q23, q24, q25], [q03, q13, q23, q33, q34, q35],
            [q04, q14, q24, q34, q44, q45], [q05, q15, q25, q35, q45, q55]]


def reclone(x: Vec, p: Matrix) -> tuple[Vec, Matrix]:
    """(G5): the cloned heading re-taken from the heading now."""
    q = [list(row) for row in p]
    q[CLONE] = list(q[_TH])
    for row in q:
        row[CLONE] = row[_TH]
    return (*x[:CLONE], x[_TH]), q


def heading_update(x: Vec, p: Matrix, inc: HeadingIncrement) -> tuple[Vec, Matrix, float, float] | None:
    """(G2)-(G4): the update of ``(x, p)`` by a heading increment, then (G5); ``(x+, P+, y, nis)``.

    An increment without a measurement (``z_rad`` ``None``) only re-clones.
    """
    if inc.z_rad is None:
        x_new, p_new = reclone(x, p)
        return x_new, p_new, math.nan, math.nan
    dt = inc.dt_s
    ph = [r[_TH] + dt * r[BIAS] - r[CLONE] for r in p]                 # P H^T
    s = float(ph[_TH] + dt * ph[BIAS] - ph[CLONE]) + inc.var_rad2      # H P H^T + R
    if not (math.isfinite(s) and s > 0.0):
        return None
    y = wrap(inc.z_rad - (x[_TH] - x[CLONE] + x[BIAS] * dt))
    k = [v / s for v in ph]
    n = len(p)
    upper: Matrix = []                                                 # P - K S K^T
    for i, ki in enumerate(k):
        ri = p[i]
        upper.append([upper[j][i] for j in range(i)] + [ri[j] - ki * ph[j] for j in range(i, n)])
    x_new, p_new = reclone(tuple(a + ki * y for a, ki in zip(x, k, strict=True)), upper)
    return x_new, p_new, y, y * y / s
