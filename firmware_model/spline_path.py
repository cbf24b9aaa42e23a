"""A smooth path through given points: a natural cubic spline, parametrised by arc length.

For paths that come as points without times (a CSV of ``x, y``): the
points are joined by a C2 cubic spline in chord length (continuous
curvature, so no jump in the wheel speeds at a point, however coarse the
file), with zero curvature at both ends, and the path continues straight
along its end tangents before its start and past its end, as
:class:`~firmware_model.reference_paths.CurvaturePath` does. The heading is
the tangent's direction. Build-time code: accuracy over speed.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from firmware_model.errors import ParameterError

Pose = tuple[float, float, float]

# 5-point Gauss-Legendre nodes and weights on [-1, 1].
_GL_X = (-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831, 0.9061798459386640)
_GL_W = (0.2369268850561891, 0.4786286704993665, 0.5688888888888889, 0.4786286704993665,
         0.2369268850561891)
#: Sub-intervals per spline segment of the arc-length table.
_SUBDIVISIONS = 16
#: Points closer than this to the previous one are the same point (a robot standing still).
SAME_POINT_M = 1e-9


def _second_derivatives(u: Sequence[float], v: Sequence[float]) -> list[float]:
    """The natural spline's second derivatives at the knots (tridiagonal solve, zero at both ends)."""
    n = len(u)
    m = [0.0] * n
    if n < 3:
        return m
    h = [u[i + 1] - u[i] for i in range(n - 1)]
    # Rows i = 1 .. n-2: h[i-1] m[i-1] + 2 (h[i-1] + h[i]) m[i] + h[i] m[i+1] = rhs[i].
    diag = [2.0 * (h[i - 1] + h[i]) for i in range(1, n - 1)]
    rhs = [6.0 * ((v[i + 1] - v[i]) / h[i] - (v[i] - v[i - 1]) / h[i - 1]) for i in range(1, n - 1)]
    for j in range(1, n - 2):  # forward elimination (Thomas); diagonally dominant, no pivoting
        w = h[j] / diag[j - 1]
        diag[j] -= w * h[j]
        rhs[j] -= w * rhs[j - 1]
    sol = [0.0] * (n - 2)
    sol[-1] = rhs[-1] / diag[-1]
    for j in range(n - 4, -1, -1):
        sol[j] = (rhs[j] - h[j + 1] * sol[j + 1]) / diag[j]
    m[1:n - 1] = sol
    return m


class SplinePath:
    """The natural cubic spline through ``points`` (``(x1_m, x2_m)``), by arc length.

    Parameters
    ----------
    points
        At least two distinct points; consecutive repeats are dropped.
    key
        The configuration key errors are reported under.

    Raises
    ------
    ParameterError
        Fewer than two distinct points, or non-finite coordinates.
    """

    def __init__(self, points: Sequence[tuple[float, float]], *, key: str = "scenario.csv_path") -> None:
        pts: list[tuple[float, float]] = []
        for x, y in points:
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ParameterError([(key, "path points must be finite")])
            if not pts or math.hypot(x - pts[-1][0], y - pts[-1][1]) > SAME_POINT_M:
                pts.append((float(x), float(y)))
        if len(pts) < 2:
            raise ParameterError([(key, "a path needs at least two distinct points")])
        u = [0.0]
        for (xa, ya), (xb, yb) in zip(pts, pts[1:], strict=False):
            u.append(u[-1] + math.hypot(xb - xa, yb - ya))
        self._u = u
        self._coef = [self._segments(u, [p[0] for p in pts]), self._segments(u, [p[1] for p in pts])]
        # Arc length at every sub-knot of every segment: s(u) by table plus a short quadrature.
        self._table_u: list[float] = []
        self._table_s: list[float] = []
        s = 0.0
        for i in range(len(u) - 1):
            h = (u[i + 1] - u[i]) / _SUBDIVISIONS
            for j in range(_SUBDIVISIONS):
                a = u[i] + j * h
                self._table_u.append(a)
                self._table_s.append(s)
                s += self._arc(a, a + h)
        self._table_u.append(u[-1])
        self._table_s.append(s)
        self.length_m = s

    @staticmethod
    def _segments(u: Sequence[float], v: Sequence[float]) -> list[tuple[float, float, float, float]]:
        """Per segment ``(a, b, c, d)``: ``v = a + b t + c t^2 + d t^3``, ``t = u - u_i``."""
        m = _second_derivatives(u, v)
        out = []
        for i in range(len(u) - 1):
            h = u[i + 1] - u[i]
            out.append((v[i], (v[i + 1] - v[i]) / h - h * (2.0 * m[i] + m[i + 1]) / 6.0,
                        0.5 * m[i], (m[i + 1] - m[i]) / (6.0 * h)))
        return out

    def _segment(self, u: float) -> int:
        return min(max(bisect.bisect_right(self._u, u) - 1, 0), len(self._u) - 2)

    def _eval(self, u: float) -> tuple[float, float, float, float]:
        """``(x, y, dx/du, dy/du)`` at chord parameter ``u`` (within the knots)."""
        i = self._segment(u)
        t = u - self._u[i]
        (ax, bx, cx, dx), (ay, by, cy, dy) = self._coef[0][i], self._coef[1][i]
        return (ax + t * (bx + t * (cx + t * dx)), ay + t * (by + t * (cy + t * dy)),
                bx + t * (2.0 * cx + 3.0 * t * dx), by + t * (2.0 * cy + 3.0 * t * dy))

    def _speed(self, u: float) -> float:
        _, _, dx, dy = self._eval(u)
        return math.hypot(dx, dy)

    def _arc(self, a: float, b: float) -> float:
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        return half * sum(w * self._speed(mid + half * x) for x, w in zip(_GL_X, _GL_W, strict=True))

    def _pose(self, u: float) -> Pose:
        x, y, dx, dy = self._eval(u)
        return x, y, math.atan2(dy, dx)

    def at_arclength(self, s: float) -> Pose:
        """Pose at arc length ``s``; before 0 and past :attr:`length_m` straight along the end tangents."""
        if s <= 0.0 or s >= self.length_m:
            end = 0.0 if s <= 0.0 else self._u[-1]
            x, y, th = self._pose(end)
            d = s if s <= 0.0 else s - self.length_m
            return x + d * math.cos(th), y + d * math.sin(th), th
        j = min(bisect.bisect_right(self._table_s, s) - 1, len(self._table_s) - 2)
        lo, hi = self._table_u[j], self._table_u[j + 1]
        s0, s1 = self._table_s[j], self._table_s[j + 1]
        u = lo + (hi - lo) * (s - s0) / (s1 - s0) if s1 > s0 else lo
        for _ in range(8):  # Newton on s(u) = s, kept inside the sub-interval
            err = s0 + self._arc(lo, u) - s
            speed = self._speed(u)
            if speed <= 0.0:
                break
            nxt = min(max(u - err / speed, lo), hi)
            if abs(nxt - u) < 1e-13 * max(1.0, abs(u)):
                u = nxt
                break
            u = nxt
        return self._pose(u)
