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


class ExactSum:
    """A running sum rounded once, exactly as :func:`math.fsum` of the same values.

    Shewchuk's algorithm (the one ``math.fsum`` uses): the partials are
    non-overlapping floats whose sum is exact; their number stays small (at
    most a few dozen for any double data), so memory does not grow with the
    count of values.
    """

    __slots__ = ("_partials",)

    def __init__(self) -> None:
        self._partials: list[float] = []

    def add(self, x: float) -> None:
        """Add ``x`` exactly."""
        partials = self._partials
        i = 0
        for y in partials:
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            lo = y - (hi - x)
            if lo:
                partials[i] = lo
                i += 1
            x = hi
        partials[i:] = [x]

    @property
    def value(self) -> float:
        """The correctly rounded sum so far."""
        return math.fsum(self._partials)


class ErrorSeries:
    """RMS, max, final and settling time of one error series, kept in O(1) memory.

    The figures are those :func:`tracking_section` gives for the whole list
    (the RMS through an exact sum, as :func:`rms`).

    Parameters
    ----------
    absolute
        Take ``abs`` of each value first (cross-track errors are signed).
    wrap
        Wrap each value to (-pi, pi] first (heading errors).
    settle_threshold
        Threshold of :func:`settling_time_s` (``None``: not tracked).
    """

    __slots__ = ("absolute", "wrap", "settle_threshold", "count", "_squares", "maximum", "final", "_last_bad")

    def __init__(self, *, absolute: bool = False, wrap: bool = False, settle_threshold: float | None = None) -> None:
        self.absolute = absolute
        self.wrap = wrap
        self.settle_threshold = settle_threshold
        self.count = 0
        self._squares = ExactSum()
        self.maximum = 0.0
        self.final = 0.0
        self._last_bad = -1

    def add(self, value: float) -> None:
        """Append one step's error."""
        v = abs(value) if self.absolute else value
        if self.wrap:
            v = wrap_angle(v)
        self._squares.add(v * v)
        if self.count == 0 or v > self.maximum:
            self.maximum = v
        self.final = v
        if self.settle_threshold is not None and not abs(v) < self.settle_threshold:
            self._last_bad = self.count
        self.count += 1

    @property
    def rms(self) -> float:
        """Root mean square (0.0 before the first value)."""
        return math.sqrt(self._squares.value / self.count) if self.count else 0.0

    def settling_time_s(self, period_s: float) -> float | None:
        """As :func:`settling_time_s` over the whole series."""
        if self._last_bad == self.count - 1:
            return None
        return (self._last_bad + 1) * period_s


class TrackingFigures:
    """Position, cross-track and heading errors of a run, streamed (see :class:`ErrorSeries`)."""

    __slots__ = ("position", "cross_track", "heading")

    def __init__(self) -> None:
        self.position = ErrorSeries()
        self.cross_track = ErrorSeries(absolute=True, settle_threshold=0.01)
        self.heading = ErrorSeries(wrap=True)

    def add(self, position_error_m: float, cross_track_error_m: float, heading_error_rad: float) -> None:
        """One tracked step."""
        self.position.add(position_error_m)
        self.cross_track.add(cross_track_error_m)
        self.heading.add(heading_error_rad)

    @property
    def steps(self) -> int:
        """Steps added."""
        return self.position.count

    def section(self, period_s: float) -> TrackingSection:
        """The report's tracking section, as :func:`tracking_section` of the whole series."""
        return TrackingSection(
            rms_position_error_m=self.position.rms,
            max_position_error_m=self.position.maximum,
            final_position_error_m=self.position.final,
            rms_cross_track_error_m=self.cross_track.rms,
            max_cross_track_error_m=self.cross_track.maximum,
            final_cross_track_error_m=self.cross_track.final,
            rms_heading_error_rad=self.heading.rms,
            settling_time_s=self.cross_track.settling_time_s(period_s),
        )
