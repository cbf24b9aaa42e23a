"""Tracking figures of a run, computed from per-step series.

Position error is the distance from the true position to the
time-parametrised reference at the same step; cross-track error is the
distance to the reference *path* (see ``Reference.cross_track_error``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from link.runtime.report import TrackingSection


def rms(values: Sequence[float]) -> float:
    """Root mean square (0.0 for an empty series)."""
    if not values:
        return 0.0
    return math.sqrt(math.fsum(v * v for v in values) / len(values))


def settling_time_s(errors: Sequence[float], period_s: float, threshold: float) -> float | None:
    """Time after which ``|error|`` stays below ``threshold`` for good.

    Returns ``None`` when the last sample is still above the threshold.
    """
    last_bad = -1
    for k, e in enumerate(errors):
        if not abs(e) < threshold:
            last_bad = k
    if last_bad == len(errors) - 1:
        return None
    return (last_bad + 1) * period_s


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def tracking_section(position_errors: Sequence[float], cross_track_errors: Sequence[float],
                     heading_errors: Sequence[float], period_s: float) -> TrackingSection:
    """The report's ``tracking`` section."""
    pos = list(position_errors)
    cte = [abs(e) for e in cross_track_errors]
    return TrackingSection(
        rms_position_error_m=rms(pos),
        max_position_error_m=max(pos, default=0.0),
        final_position_error_m=pos[-1] if pos else 0.0,
        rms_cross_track_error_m=rms(cte),
        max_cross_track_error_m=max(cte, default=0.0),
        final_cross_track_error_m=cte[-1] if cte else 0.0,
        rms_heading_error_rad=rms([wrap_angle(h) for h in heading_errors]),
        settling_time_s=settling_time_s(cte, period_s, 0.01),
    )
