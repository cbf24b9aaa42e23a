"""The distance from a point to a window of a sampled path: the cross-track error's search.

:meth:`firmware_model.reference.Reference.cross_track_error` asks, every
cycle of a run (for the true pose and for the estimate), for the nearest
point of the polyline through the reference samples within a window of
segments around the tracked step: 401 segments with the default window, a
whole figure-eight at T = 0.05 s. :func:`nearest_distance` answers exactly
what the plain scan over the window answers (the same minimum of the same
squared distances, so the same float), looking at fewer segments:

- the segment at the hint first (the robot is usually near it), then the
  window in order;
- a segment whose start is far enough is skipped without its projection:
  if ``|PA|^2 > 2 (best + |AB|^2)`` then ``|PA| > sqrt(best) + |AB|`` (as
  ``(a + b)^2 <= 2 a^2 + 2 b^2``), and every point of AB is farther than
  the best so far;
- a block of :data:`BLOCK` segments (or its part in the window, at either
  end of it) is skipped when the disc that holds the block
  (:func:`block_bounds`, computed once per path) is farther than the best
  so far, with a margin (a relative 1e-6 and 1e-9 m) far above the
  rounding of the squared distances it stands for; a group of
  :data:`GROUP` blocks likewise, by its own disc, before its blocks' discs
  are looked at (:class:`Discs`).

A skipped segment is always farther than the best already found, so the
minimum, and the result, are the plain scan's. Pure; no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

__all__ = ["BLOCK", "GROUP", "Bounds", "Discs", "block_bounds", "discs", "nearest_distance"]

#: Segments per block of :func:`block_bounds`.
BLOCK = 8

#: Blocks per group (:class:`Discs`).
GROUP = 8

Bounds = tuple[tuple[float, float, float], ...]
"""Per block of segments: a disc ``(cx, cy, r)`` holding every point of them."""


class Discs(NamedTuple):
    """The discs of a path's blocks and of its groups of blocks (:func:`discs`)."""

    blocks: Bounds
    """Per block of :data:`BLOCK` segments."""
    groups: Bounds
    """Per group of :data:`GROUP` blocks (``GROUP * BLOCK`` segments)."""


def discs(xs: Sequence[float], ys: Sequence[float]) -> Discs:
    """The block and group discs of the polyline through ``xs, ys`` (:func:`block_bounds`)."""
    return Discs(block_bounds(xs, ys), block_bounds(xs, ys, BLOCK * GROUP))

_REL = 1.0 + 1e-6
_ABS_M = 1e-9


def block_bounds(xs: Sequence[float], ys: Sequence[float], size: int = BLOCK) -> Bounds:
    """A disc per block of ``size`` segments (segment ``j`` joins samples ``j`` and ``j + 1``).

    The centre is the middle of the block's bounding box, the radius the
    farthest sample of the block from it, enlarged a little (relative
    1e-9, and 1e-12 m plus 1e-13 of the coordinates' size) so that its
    rounding never makes a disc smaller than the points in it. A segment
    lies in the disc of its block, as its two ends do (a disc is convex).
    """
    out = []
    n_segments = len(xs) - 1
    for start in range(0, n_segments, size):
        px, py = xs[start:start + size + 1], ys[start:start + size + 1]
        cx, cy = 0.5 * (min(px) + max(px)), 0.5 * (min(py) + max(py))
        r = max(math.hypot(x - cx, y - cy) for x, y in zip(px, py, strict=True))
        out.append((cx, cy, r * (1.0 + 1e-9) + 1e-12 + 1e-13 * (abs(cx) + abs(cy) + r)))
    return tuple(out)


def _scan(xs: Sequence[float], ys: Sequence[float], x1: float, x2: float, j0: int, j1: int, best: float) -> float:
    """The least squared distance from ``(x1, x2)`` to segments ``j0 .. j1`` and ``best``."""
    for j in range(j0, j1 + 1):
        ax, ay = xs[j], ys[j]
        dx, dy = xs[j + 1] - ax, ys[j + 1] - ay
        px, py = x1 - ax, x2 - ay
        den = dx * dx + dy * dy
        if px * px + py * py > 2.000001 * (best + den):
            continue
        if den == 0.0:
            t = 0.0
        else:
            t = (px * dx + py * dy) / den
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
        ex, ey = px - t * dx, py - t * dy
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
    return best


def nearest_distance(xs: Sequence[float], ys: Sequence[float], bounds: Discs, x1: float, x2: float,
                     hint: int, i0: int, i1: int) -> float:
    """Distance from ``(x1, x2)`` to the polyline's segments ``i0 .. i1`` (``hint`` among them, looked at first).

    ``bounds`` is :func:`discs` of ``xs, ys``. See the module docstring.
    """
    sqrt = math.sqrt
    blocks, groups = bounds
    best = _scan(xs, ys, x1, x2, hint, hint, math.inf)
    limit = sqrt(best) * _REL + _ABS_M  # a disc farther than this is skipped (kept with best)
    b0, b1 = i0 // BLOCK, i1 // BLOCK  # the blocks of the window
    for group in range(b0 // GROUP, b1 // GROUP + 1):
        # A group's, then a block's segments in the window (all of it, or its part at either end
        # of the window), skipped when its disc is far: they lie in it as all of its segments do.
        cx, cy, r = groups[group]
        gx, gy = x1 - cx, x2 - cy
        gap = sqrt(gx * gx + gy * gy) - r
        if gap > 0.0 and gap > limit:
            continue
        first = group * GROUP
        for block in range(first if first > b0 else b0, min(first + GROUP - 1, b1) + 1):
            cx, cy, r = blocks[block]
            gx, gy = x1 - cx, x2 - cy
            gap = sqrt(gx * gx + gy * gy) - r
            if gap > 0.0 and gap > limit:
                continue
            start = block * BLOCK
            found = _scan(xs, ys, x1, x2, start if start > i0 else i0, min(start + BLOCK - 1, i1), best)
            if found < best:
                best = found
                limit = sqrt(best) * _REL + _ABS_M
    return math.sqrt(best)
