"""The fusion's covariance in plain floats: a symmetric matrix as rows, and its propagation over wheel increments.

The state has six entries (eight with a gyro), so the covariance is 6 x 6
or 8 x 8: numpy's cost per call (a few microseconds each for ``eye``,
``@``, a slice) is most of what a matrix this small costs, and the
propagation has structure numpy cannot see. ``F`` (:func:`~firmware_model.
fusion.motion.jacobians`) is the identity but for rows 0-2, columns 2-5, so

    F P F^T = [[A, B], [B^T, P_rest]],    A = (F P F^T)[:3, :3],   B = (F P)[:3, 3:],

where only the three rows ``F P`` changes and the 3 x 3 block are computed
(the rest of ``P`` is kept as it is); ``G Sigma G^T`` adds to ``A`` alone. The
result is symmetric by construction. Each matrix is built new (a node of the
history keeps the one it was handed; nothing changes a matrix once made).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

#: A symmetric matrix as its rows (``p[i][j]``); never changed once built.
Matrix = list[list[float]]
Array = npt.NDArray[np.float64]


def diagonal(values: Sequence[float]) -> Matrix:
    """The diagonal matrix of ``values``."""
    n = len(values)
    rows = [[0.0] * n for _ in range(n)]
    for i, v in enumerate(values):
        rows[i][i] = v
    return rows


def as_array(p: Matrix, n: int) -> Array:
    """The leading ``n`` x ``n`` block of ``p`` as a numpy array (a copy)."""
    return np.array([row[:n] for row in p[:n]], dtype=np.float64)


def propagate(p: Matrix, f_rows: Sequence[float], g_rows: Sequence[float], var_left: float,
              var_right: float) -> Matrix:
    """``F P F^T + G diag(var_left, var_right) G^T`` for the odometry's Jacobians (see the module docstring).

    ``f_rows`` and ``g_rows`` are :func:`~firmware_model.fusion.motion.jacobians`'
    11 and 6 entries; ``p`` has at least six rows (the gyro's two more are
    carried: ``F`` is the identity there).
    """
    if len(p) == 6:
        return _propagate6(p, f_rows, g_rows, var_left, var_right)
    f02, f03, f04, f05, f12, f13, f14, f15, f23, f24, f25 = f_rows
    p2, p3, p4, p5 = p[2], p[3], p[4], p[5]
    # M = F P: rows 0-2 change (each row of P plus the Jacobian's row times rows 2-5).
    m0 = [a + f02 * c + f03 * d + f04 * e + f05 * h for a, c, d, e, h in zip(p[0], p2, p3, p4, p5, strict=True)]
    m1 = [a + f12 * c + f13 * d + f14 * e + f15 * h for a, c, d, e, h in zip(p[1], p2, p3, p4, p5, strict=True)]
    m2 = [c + f23 * d + f24 * e + f25 * h for c, d, e, h in zip(p2, p3, p4, p5, strict=True)]
    # M F^T: columns 0-2 change alike; rows 0-2 of it (the 3 x 3 block, symmetric: its upper half).
    q00, q01, q02, q11, q12, q22 = _wheel_noise(g_rows, var_left, var_right)
    a00 = m0[0] + f02 * m0[2] + f03 * m0[3] + f04 * m0[4] + f05 * m0[5] + q00
    a01 = m0[1] + f12 * m0[2] + f13 * m0[3] + f14 * m0[4] + f15 * m0[5] + q01
    a02 = m0[2] + f23 * m0[3] + f24 * m0[4] + f25 * m0[5] + q02
    a11 = m1[1] + f12 * m1[2] + f13 * m1[3] + f14 * m1[4] + f15 * m1[5] + q11
    a12 = m1[2] + f23 * m1[3] + f24 * m1[4] + f25 * m1[5] + q12
    a22 = m2[2] + f23 * m2[3] + f24 * m2[4] + f25 * m2[5] + q22
    out = [[a00, a01, a02, *m0[3:]], [a01, a11, a12, *m1[3:]], [a02, a12, a22, *m2[3:]]]
    out.extend([m0[k], m1[k], m2[k], *p[k][3:]] for k in range(3, len(p)))
    return out


def _propagate6(p: Matrix, f_rows: Sequence[float], g_rows: Sequence[float], var_left: float,
                var_right: float) -> Matrix:
    """:func:`propagate` of a 6 x 6 ``p`` (no gyro), written out: the same sums in the same order.

    ``P`` is symmetric, so its upper half is read; ``M = F P`` is needed in
    its rows 0-2 from the diagonal on (row 0 whole).
    """
    f02, f03, f04, f05, f12, f13, f14, f15, f23, f24, f25 = f_rows
    (p00, p01, p02, p03, p04, p05), (_, p11, p12, p13, p14, p15), (_, _, p22, p23, p24, p25) = p[0], p[1], p[2]
    p33, p34, p35 = p[3][3:]
    p44, p45 = p[4][4:]
    p55 = p[5][5]
    m00 = p00 + f02 * p02 + f03 * p03 + f04 * p04 + f05 * p05
    m01 = p01 + f02 * p12 + f03 * p13 + f04 * p14 + f05 * p15
    m02 = p02 + f02 * p22 + f03 * p23 + f04 * p24 + f05 * p25
    m03 = p03 + f02 * p23 + f03 * p33 + f04 * p34 + f05 * p35
    m04 = p04 + f02 * p24 + f03 * p34 + f04 * p44 + f05 * p45
    m05 = p05 + f02 * p25 + f03 * p35 + f04 * p45 + f05 * p55
    m11 = p11 + f12 * p12 + f13 * p13 + f14 * p14 + f15 * p15
    m12 = p12 + f12 * p22 + f13 * p23 + f14 * p24 + f15 * p25
    m13 = p13 + f12 * p23 + f13 * p33 + f14 * p34 + f15 * p35
    m14 = p14 + f12 * p24 + f13 * p34 + f14 * p44 + f15 * p45
    m15 = p15 + f12 * p25 + f13 * p35 + f14 * p45 + f15 * p55
    m22 = p22 + f23 * p23 + f24 * p24 + f25 * p25
    m23 = p23 + f23 * p33 + f24 * p34 + f25 * p35
    m24 = p24 + f23 * p34 + f24 * p44 + f25 * p45
    m25 = p25 + f23 * p35 + f24 * p45 + f25 * p55
    q00, q01, q02, q11, q12, q22 = _wheel_noise(g_rows, var_left, var_right)
    a00 = m00 + f02 * m02 + f03 * m03 + f04 * m04 + f05 * m05 + q00
    a01 = m01 + f12 * m02 + f13 * m03 + f14 * m04 + f15 * m05 + q01
    a02 = m02 + f23 * m03 + f24 * m04 + f25 * m05 + q02
    a11 = m11 + f12 * m12 + f13 * m13 + f14 * m14 + f15 * m15 + q11
    a12 = m12 + f23 * m13 + f24 * m14 + f25 * m15 + q12
    a22 = m22 + f23 * m23 + f24 * m24 + f25 * m25 + q22
    return [[a00, a01, a02, m03, m04, m05], [a01, a11, a12, m13, m14, m15], [a02, a12, a22, m23, m24, m25],
            [m03, m13, m23, p33, p34, p35], [m04, m14, m24, p34, p44, p45], [m05, m15, m25, p35, p45, p55]]


def _wheel_noise(g_rows: Sequence[float], var_left: float, var_right: float) -> tuple[float, ...]:
    """The upper half of ``G Sigma G^T``, ``Sigma = diag(var_left, var_right)`` (the wheels' increments are
    independent): ``(q00, q01, q02, q11, q12, q22)``."""
    g0l, g0r, g1l, g1r, g2l, g2r = g_rows
    a, b = g0l * var_left, g0r * var_right
    c, d = g1l * var_left, g1r * var_right
    e, h = g2l * var_left, g2r * var_right
    return (a * g0l + b * g0r, a * g1l + b * g1r, a * g2l + b * g2r,
            c * g1l + d * g1r, c * g2l + d * g2r, e * g2l + h * g2r)
