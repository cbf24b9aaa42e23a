"""The UMBmark reference: the square counter-clockwise, then clockwise, from the origin."""

from __future__ import annotations

import math

import pytest

from firmware_model.reference import build_reference
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.umbmark import UMBMARK_SIDE_M, umbmark_path, umbmark_waypoints


def test_waypoints_go_round_the_square_both_ways() -> None:
    s = UMBMARK_SIDE_M
    pts = umbmark_waypoints()
    assert pts[0] == (0.0, 0.0) and pts[-1] == (s, 0.0)
    # Cross products of consecutive legs: four left turns (> 0), then four right turns (< 0).
    turns = []
    for a, b, c in zip(pts, pts[1:], pts[2:], strict=False):
        turns.append((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]))
    assert [t > 0 for t in turns] == [True] * 4 + [False] * 4


def test_path_turns_a_full_lap_left_then_back_and_ends_heading_along_x1() -> None:
    path = umbmark_path(2.0, 0.3)
    # Sampled along its length the heading climbs to +2 pi (four left corners) and returns to 0.
    headings = [path.at_arclength(s)[2] for s in (i * path.length_m / 4000 for i in range(4001))]
    assert max(headings) == pytest.approx(2.0 * math.pi, abs=1e-9)
    assert headings[-1] == pytest.approx(0.0, abs=1e-9)
    x, y, _ = path.end_pose()
    assert (x, y) == pytest.approx((2.0, 0.0), abs=1e-9)


def test_the_scenario_kind_builds_a_reference() -> None:
    ref = build_reference(ScenarioConfig(kind="umbmark", duration_s=90.0), 0.05)
    assert ref.kind == "umbmark" and ref.n_steps == 1800
    # It spans both squares: x2 from -side to +side (to the few micrometres plant_consistent's
    # re-integration departs from the blended corners, firmware_model.reference).
    assert max(ref.x2d) == pytest.approx(UMBMARK_SIDE_M, abs=1e-4)
    assert min(ref.x2d) == pytest.approx(-UMBMARK_SIDE_M, abs=1e-4)
