"""SplinePath: the curvature-continuous path through a file's points, by arc length."""

from __future__ import annotations

import math

import pytest

from firmware_model.errors import ParameterError
from firmware_model.spline_path import SplinePath


def _circle_points(n: int) -> list[tuple[float, float]]:
    # One lap of the unit circle centred at (0, 1), from the origin heading +x1.
    return [(math.sin(2 * math.pi * i / (n - 1)), 1 - math.cos(2 * math.pi * i / (n - 1))) for i in range(n)]


def test_spline_through_a_coarse_circle_stays_on_it_between_the_points() -> None:
    # 100 points 6.3 cm apart: a cubic spline's error is O(h^4 / R^3) ~ 1.6e-5 m at
    # most; away from the ends (where the natural end conditions bend it) it is far
    # below that. Its length is the lap's, 2 pi, to the same order.
    path = SplinePath(_circle_points(100))
    assert path.length_m == pytest.approx(2 * math.pi, abs=1e-4)
    for j in range(100, 901):
        x, y, th = path.at_arclength(path.length_m * j / 1000)
        assert math.hypot(x, y - 1) == pytest.approx(1.0, abs=1e-6)
        # The heading is the tangent: the radius direction plus 90 degrees.
        assert math.remainder(th - (math.atan2(y - 1, x) + math.pi / 2), 2 * math.pi) == pytest.approx(0, abs=1e-5)


def test_spline_curvature_has_no_jump_at_the_points() -> None:
    # Through the corners of a square: a polyline's heading jumps by pi/2 at a
    # corner (curvature pi/2 / delta either side); the spline's heading rate on
    # both sides of each point agrees to the curvature's slope times delta.
    path = SplinePath([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    delta = 1e-4
    knots = path._table_s[16:-1:16]  # the arc length at each interior point (16 sub-knots a segment)
    assert len(knots) == 2
    for s in knots:
        before, at, after = (path.at_arclength(s + k * delta)[2] for k in (-1, 0, 1))
        assert (after - at) / delta == pytest.approx((at - before) / delta, abs=0.01)


def test_spline_goes_straight_on_past_both_ends_along_their_tangents() -> None:
    path = SplinePath(_circle_points(40))
    for s, end in ((-0.5, 0.0), (path.length_m + 0.5, path.length_m)):
        x0, y0, th0 = path.at_arclength(end)
        x, y, th = path.at_arclength(s)
        d = s - end
        assert (x, y, th) == (pytest.approx(x0 + d * math.cos(th0)), pytest.approx(y0 + d * math.sin(th0)), th0)


def test_two_points_are_a_straight_line_and_repeated_points_are_dropped() -> None:
    path = SplinePath([(0.0, 0.0), (0.0, 0.0), (3.0, 4.0), (3.0, 4.0)])
    assert path.length_m == pytest.approx(5.0, abs=1e-12)
    x, y, th = path.at_arclength(2.5)
    assert (x, y, th) == (pytest.approx(1.5), pytest.approx(2.0), pytest.approx(math.atan2(4, 3)))


@pytest.mark.parametrize("points", [[(1.0, 1.0)], [(1.0, 1.0), (1.0, 1.0)], [(0.0, 0.0), (math.nan, 1.0)]])
def test_fewer_than_two_distinct_finite_points_are_refused_naming_the_key(points: list[tuple[float, float]]) -> None:
    with pytest.raises(ParameterError) as info:
        SplinePath(points)
    assert info.value.violations[0][0] == "scenario.csv_path"
