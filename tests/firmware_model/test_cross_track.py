"""The cross-track search with its blocks skipped: the plain scan's float, for any point, hint and window."""

from __future__ import annotations

import math
import random

from firmware_model.cross_track import BLOCK, GROUP, discs, nearest_distance
from firmware_model.reference import build_reference
from firmware_model.scenario_config import ScenarioConfig


def _plain(xs: tuple[float, ...], ys: tuple[float, ...], x1: float, x2: float, i0: int, i1: int) -> float:
    """Every segment of the window, none skipped: the reference answer."""
    best = math.inf
    for j in range(i0, i1 + 1):
        ax, ay = xs[j], ys[j]
        dx, dy = xs[j + 1] - ax, ys[j + 1] - ay
        px, py = x1 - ax, x2 - ay
        den = dx * dx + dy * dy
        t = 0.0 if den == 0.0 else min(1.0, max(0.0, (px * dx + py * dy) / den))
        ex, ey = px - t * dx, py - t * dy
        best = min(best, ex * ex + ey * ey)
    return math.sqrt(best)


def _check(xs: tuple[float, ...], ys: tuple[float, ...], rng: random.Random, points: int, spread_m: float) -> int:
    """Random points around random samples, random windows and hints: equal floats; the checks made."""
    bounds = discs(xs, ys)
    last = len(xs) - 2
    for _ in range(points):
        k = rng.randrange(len(xs))
        x1 = xs[k] + rng.gauss(0.0, spread_m)
        x2 = ys[k] + rng.gauss(0.0, spread_m)
        i0 = rng.randrange(last + 1)
        i1 = rng.randrange(i0, last + 1)
        hint = rng.randrange(i0, i1 + 1)
        assert nearest_distance(xs, ys, bounds, x1, x2, hint, i0, i1) == _plain(xs, ys, x1, x2, i0, i1)
    return points


def test_blocks_give_the_plain_scans_distance_on_a_figure_eight():
    # The figure-eight crosses itself: near the crossing two far-apart stretches of the path are
    # both close, the case a wrong skip would show. Points from on the path (1 mm) to far off (1 m).
    rng = random.Random(31)
    for period_s in (0.05, 0.01):
        ref = build_reference(ScenarioConfig(kind="figure8", duration_s=20.0), period_s)
        for spread_m in (1e-3, 0.05, 1.0):
            _check(ref.x1d, ref.x2d, rng, 300, spread_m)


def test_blocks_give_the_plain_scans_distance_on_repeated_points_and_far_coordinates():
    # Repeated samples (a segment of zero length), a path 1e5 m from the origin (the rounding of
    # the discs and distances is larger there) and a point exactly on a sample.
    rng = random.Random(7)
    xs = [1e5 + 0.01 * i + (0.0 if i % 5 else 0.3 * math.sin(i)) for i in range(20 * BLOCK)]
    ys = [1e5 + math.cos(0.05 * i) for i in range(20 * BLOCK)]
    xs[40] = xs[41]
    ys[40] = ys[41]
    _check(tuple(xs), tuple(ys), rng, 400, 0.02)
    bounds = discs(xs, ys)
    assert nearest_distance(xs, ys, bounds, xs[100], ys[100], 3, 0, len(xs) - 2) == 0.0


def test_every_block_and_group_disc_holds_its_segments():
    # The skip's premise: each sample of a block or a group (both ends of each of its segments) inside its disc.
    ref = build_reference(ScenarioConfig(kind="figure8", duration_s=20.0), 0.05)
    blocks, groups = discs(ref.x1d, ref.x2d)
    assert len(blocks) == math.ceil((len(ref.x1d) - 1) / BLOCK)
    assert len(groups) == math.ceil((len(ref.x1d) - 1) / (BLOCK * GROUP))
    for j in range(len(ref.x1d) - 1):
        for cx, cy, r in (blocks[j // BLOCK], groups[j // (BLOCK * GROUP)]):
            for i in (j, j + 1):
                assert math.hypot(ref.x1d[i] - cx, ref.x2d[i] - cy) <= r
