"""Per-cycle timing measurements of the fixed-rate loop, and their summary.

:class:`TimingLog` keeps, in storage allocated once before the loop starts
(``array`` buffers, used as a ring when a run outlasts them), for every
cycle: the slot on the grid ``start + k * T``, the wake-up time, the wake-up
lateness, the compute time, the age of the encoder sample used and the time
the commands left. The scheduler writes the first four; the loop body writes
the other two through :meth:`TimingLog.note_sensor_age` and
:meth:`TimingLog.note_command_sent`, and hands the scheduler's phase lock
(:mod:`link.runtime.phase_lock`) the receive times of the two wheels'
newest encoder frames through :meth:`TimingLog.note_encoder_times`. A cycle
whose lateness exceeds ``late_fraction`` of T is counted as *late*, with
when it happened. :meth:`TimingLog.summary` gives the report's ``timing``
section; :func:`timing_section` adds the figures measured on the drives'
side of the bus (command intervals, watchdog trips, the sample-to-actuation
delay) and the bus load.

Percentiles
-----------
Nearest rank, no interpolation: the p-th percentile of ``n`` samples is the
``ceil(p / 100 * n)``-th smallest (the smallest sample with at least p % of
the samples at or below it), so every figure is a value that was observed.
With fewer than 1000 samples the p99.9 is therefore the maximum. Missing
samples (NaN: no encoder sample used, no command sent) are left out; a
figure with no sample is ``None``.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol, TypeGuard, cast, runtime_checkable

from firmware_model.feedback import DriveFeedback
from firmware_model.schema import Violations, check, finite_positive, raise_if
from link.busload import BusLoadSection
from link.runtime.report import DelaySection, SampleSyncSummary, TimingSection, TimingSummary

SERIES = ("slot", "wake_s", "lateness_s", "compute_s", "sensor_age_s", "command_time_s")

SUMMARY_KEYS = ("clock", "period_s", "cycles", "overruns", "skipped_slots", "lateness_p50_s",
                "lateness_p99_s", "lateness_p999_s", "lateness_max_s", "compute_p50_s",
                "compute_p99_s", "sensor_age_p50_s", "sensor_age_p99_s", "sensor_age_max_s",
                "late_threshold_s", "late_cycles", "late_first_s", "late_last_s", "late_worst_s",
                "late_worst_at_s", "late_at_s")

LATE_TIMES_KEPT = 16
"""Late cycles whose times the report lists (the first ones; counts and the worst cover the run)."""

EMULATOR_KEYS = ("command_interval_p50_s", "command_interval_p99_abs_error_s", "watchdog_trips")

_NAN = math.nan


def percentile(values: Iterable[float], p: float) -> float | None:
    """Nearest-rank percentile (see the module docstring); NaNs are dropped.

    Parameters
    ----------
    values
        Samples in any order.
    p
        Percentile in [0, 100]; 0 gives the minimum, 100 the maximum.

    Returns
    -------
    float or None
        ``None`` when there is no finite-or-infinite (non-NaN) sample.
    """
    if not 0.0 <= p <= 100.0:
        raise ValueError(f"percentile must be in [0, 100], got {p!r}")
    data = sorted(v for v in values if not math.isnan(v))
    if not data:
        return None
    rank = max(1, math.ceil(p / 100.0 * len(data)))
    return data[rank - 1]


class TimingLog:
    """Preallocated per-cycle timing storage for one run.

    Parameters
    ----------
    capacity
        Cycles kept; later cycles overwrite the oldest.
    period_s
        The loop period T.
    clock
        ``"wall"`` (monotonic clock) or ``"sim"`` (lock-step simulated time).
    late_fraction
        A cycle later than this fraction of T is counted as late.
    """

    def __init__(self, capacity: int, period_s: float, clock: str, *, late_fraction: float = 0.1) -> None:
        v: Violations = []
        check(v, "capacity", isinstance(capacity, int) and capacity >= 1, f"must be >= 1, got {capacity!r}")
        check(v, "period_s", finite_positive(period_s), f"must be > 0, got {period_s!r}")
        check(v, "late_fraction", finite_positive(late_fraction) and late_fraction <= 1.0,
              f"must be in (0, 1], got {late_fraction!r}")
        raise_if(v)
        self.capacity = capacity
        self.period_s = float(period_s)
        self.clock = clock
        self.cycles = 0
        self.overruns = 0
        self.skipped_slots = 0
        self.lateness_max_s: float | None = None
        self._row = -1
        self._slot = array("q", bytes(8 * capacity))
        self._wake = array("d", bytes(8 * capacity))
        self._late = array("d", bytes(8 * capacity))
        self._compute = array("d", [_NAN]) * capacity
        self._age = array("d", [_NAN]) * capacity
        self._cmd = array("d", [_NAN]) * capacity
        self.sensor_age_max_s: float | None = None
        #: The current cycle's encoder frames (wheel 0 left / 1 right, receive time), for the phase lock.
        self.encoder_arrivals: Sequence[tuple[int, float]] = ()
        #: What the scheduler's phase lock did (set by the scheduler at the end of a run).
        self.sample_sync: SampleSyncSummary | None = None
        self.late_threshold_s = late_fraction * self.period_s
        self.late_cycles = 0
        self.late_worst_s: float | None = None
        self.late_worst_at_s: float | None = None
        self.late_last_s: float | None = None
        self._late_at = array("d", [_NAN]) * LATE_TIMES_KEPT
        self._first_wake_s: float | None = None

    # -- writers (scheduler) ---------------------------------------------------

    def begin_cycle(self, slot: int, wake_s: float, lateness_s: float) -> None:
        """Open the row of a new cycle (called by the scheduler at wake-up)."""
        i = self.cycles % self.capacity
        self._row = i
        self.cycles += 1
        self._slot[i] = slot
        self._wake[i] = wake_s
        self._late[i] = lateness_s
        self._compute[i] = _NAN
        self._age[i] = _NAN
        self._cmd[i] = _NAN
        self.encoder_arrivals = ()
        if self.lateness_max_s is None or lateness_s > self.lateness_max_s:
            self.lateness_max_s = lateness_s
        if self._first_wake_s is None:
            self._first_wake_s = wake_s
        if lateness_s > self.late_threshold_s:
            self._note_late(wake_s - self._first_wake_s, lateness_s)

    def _note_late(self, at_s: float, lateness_s: float) -> None:
        if self.late_cycles < LATE_TIMES_KEPT:
            self._late_at[self.late_cycles] = at_s
        self.late_cycles += 1
        self.late_last_s = at_s
        if self.late_worst_s is None or lateness_s > self.late_worst_s:
            self.late_worst_s, self.late_worst_at_s = lateness_s, at_s

    def end_cycle(self, compute_s: float) -> None:
        """Close the current row with the cycle's compute time (NaN: not measured)."""
        if self._row >= 0:
            self._compute[self._row] = compute_s

    def add_overrun(self, skipped_slots: int) -> None:
        """Count one overrun that skipped ``skipped_slots`` (>= 1) grid slots."""
        self.overruns += 1
        self.skipped_slots += skipped_slots

    # -- writers (loop body) -----------------------------------------------------

    def note_sensor_age(self, age_s: float) -> None:
        """Age of the encoder sample this cycle used (the older of the two wheels)."""
        if self._row >= 0:
            self._age[self._row] = age_s
            if age_s == age_s and (self.sensor_age_max_s is None or age_s > self.sensor_age_max_s):
                self.sensor_age_max_s = age_s

    def note_encoder_arrivals(self, arrivals: Sequence[tuple[int, float]]) -> None:
        """The encoder frames this cycle took: (wheel, receive time), wheel 0 left and 1 right.

        On the cycle's time base; the scheduler's phase lock reads them after
        the cycle (:func:`note_encoder_arrivals` fills them from a drive port).
        """
        self.encoder_arrivals = arrivals

    def note_command_sent(self, time_s: float) -> None:
        """When this cycle's wheel commands left (after the last one), on the loop's time base."""
        if self._row >= 0:
            self._cmd[self._row] = time_s

    # -- readers -------------------------------------------------------------------

    @property
    def recorded(self) -> int:
        """Cycles whose rows are still held (the newest ``capacity``)."""
        return min(self.cycles, self.capacity)

    def series(self, name: str) -> list[float]:
        """One per-cycle series, oldest first, for plots and analysis.

        ``name`` is one of :data:`SERIES`; ``slot`` values are returned as floats.
        """
        buffers: dict[str, array[Any]] = {"slot": self._slot, "wake_s": self._wake, "lateness_s": self._late,
                   "compute_s": self._compute, "sensor_age_s": self._age, "command_time_s": self._cmd}
        if name not in buffers:
            raise KeyError(f"unknown series {name!r} (known: {', '.join(SERIES)})")
        buf, n = buffers[name], self.recorded
        if self.cycles <= self.capacity:
            return [float(x) for x in buf[:n]]
        start = self.cycles % self.capacity
        return [float(x) for x in buf[start:]] + [float(x) for x in buf[:start]]

    def summary(self) -> TimingSummary:
        """The report's ``timing`` section, loop side (keys :data:`SUMMARY_KEYS`).

        Percentiles cover the cycles held (all of them unless the run
        outlasted ``capacity``); counts, the maxima and the late cycles cover
        the run (``late_at_s``: the first :data:`LATE_TIMES_KEPT` late cycles,
        ``late_*_s`` times from the run's first cycle).
        """
        n = self.recorded
        late, compute, age = self._late[:n], self._compute[:n], self._age[:n]
        late_at = [float(x) for x in self._late_at[:min(self.late_cycles, LATE_TIMES_KEPT)]]
        return {
            "clock": self.clock,
            "period_s": self.period_s,
            "cycles": self.cycles,
            "overruns": self.overruns,
            "skipped_slots": self.skipped_slots,
            "lateness_p50_s": percentile(late, 50.0),
            "lateness_p99_s": percentile(late, 99.0),
            "lateness_p999_s": percentile(late, 99.9),
            "lateness_max_s": self.lateness_max_s,
            "compute_p50_s": percentile(compute, 50.0),
            "compute_p99_s": percentile(compute, 99.0),
            "sensor_age_p50_s": percentile(age, 50.0),
            "sensor_age_p99_s": percentile(age, 99.0),
            "sensor_age_max_s": self.sensor_age_max_s,
            "late_threshold_s": self.late_threshold_s,
            "late_cycles": self.late_cycles,
            "late_first_s": late_at[0] if late_at else None,
            "late_last_s": self.late_last_s,
            "late_worst_s": self.late_worst_s,
            "late_worst_at_s": self.late_worst_at_s,
            "late_at_s": late_at,
        }


def command_interval_stats(intervals_s: Sequence[float], period_s: float) -> dict[str, float | None]:
    """Figures of the command intervals the emulator saw on its side of the bus.

    Parameters
    ----------
    intervals_s
        Time between successive wheel commands as received by the emulator.
    period_s
        The loop period T.

    Returns
    -------
    dict
        ``command_interval_p50_s`` (nearest-rank median of the intervals) and
        ``command_interval_p99_abs_error_s`` (nearest-rank p99 of
        ``|interval - T|``); ``None`` when there is no interval.
    """
    return {
        "command_interval_p50_s": percentile(intervals_s, 50.0),
        "command_interval_p99_abs_error_s": percentile((abs(x - period_s) for x in intervals_s), 99.0),
    }


@runtime_checkable
class ArrivalSource(Protocol):
    """A drive port that tells when each encoder frame arrived (the CAN drive port does)."""

    def encoder_arrivals(self) -> list[tuple[int, float]]:
        """(wheel, receive time) of every encoder frame since the last call."""
        ...


def is_arrival_source(port: object) -> TypeGuard[ArrivalSource]:
    """``isinstance(port, ArrivalSource)``, asked of the port's class first: every cycle asks it.

    The same answer: a class that has the method makes every instance one
    (the class check, cached by the ABC machinery, about 30 times cheaper
    than a protocol's ``isinstance`` in Python 3.11, which walks the
    protocol's members each time); any other object gets ``isinstance``
    itself (an instance may carry the method as an attribute).
    """
    return issubclass(type(port), ArrivalSource) or isinstance(port, ArrivalSource)


def note_encoder_arrivals(log: TimingLog, port: object, feedback: Sequence[DriveFeedback]) -> None:
    """Hand ``log`` the encoder frames of this cycle for the phase lock.

    Every frame's receive time from a port that keeps them
    (:class:`ArrivalSource`), else the newest frame of each wheel from its
    feedback (a frame superseded within one poll is then not seen).
    """
    if is_arrival_source(port):
        log.note_encoder_arrivals(port.encoder_arrivals())
    else:
        log.note_encoder_arrivals([(w, fb.encoder_time_s) for w, fb in enumerate(feedback)
                                   if fb.encoder_time_s is not None])


@runtime_checkable
class DelayProbe(Protocol):
    """A drive port that can measure the sample-to-actuation delay on the drives' side (the bench's)."""

    def sample_to_actuation(self) -> DelaySection | None:
        """The delay figures of the run, after the port was closed; ``None``: not measurable."""
        ...


def measured_delay(port: object) -> DelaySection | None:
    """``port``'s sample-to-actuation figures when it can measure them (:class:`DelayProbe`), else ``None``."""
    return port.sample_to_actuation() if isinstance(port, DelayProbe) else None


def timing_section(log: TimingLog, *, command_intervals_s: Sequence[float] | None,
                   watchdog_trips: int | None, sample_to_actuation: DelaySection | None = None,
                   bus_load: BusLoadSection | None = None) -> TimingSection:
    """The whole ``timing`` section: the loop's summary plus the drives' side and the bus.

    ``command_intervals_s`` and ``watchdog_trips`` are ``None`` when no
    emulator measured them (a real robot); their keys are then ``None``.
    ``sample_sync`` (what the phase lock did), ``sample_to_actuation`` (both
    CAN logs of a run with its emulator in another process) and ``bus_load``
    appear only when known.
    """
    stats = (command_interval_stats(command_intervals_s, log.period_s) if command_intervals_s is not None
             else {"command_interval_p50_s": None, "command_interval_p99_abs_error_s": None})
    section: dict[str, object] = {**log.summary(), **stats, "watchdog_trips": watchdog_trips}
    if log.sample_sync is not None:
        section["sample_sync"] = log.sample_sync
    if sample_to_actuation is not None:
        section["sample_to_actuation"] = sample_to_actuation
    if bus_load is not None:
        section["bus_load"] = bus_load
    return cast(TimingSection, section)


def write_timing_csv(log: TimingLog, path: Path) -> None:
    """Write the cycles ``log`` holds, one row each (``timing.csv``: :data:`SERIES` columns).

    Floats are written with ``repr``; a missing sample (no encoder sample
    used, no command sent) is an empty cell.
    """
    columns = [log.series(name) for name in SERIES]
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(SERIES) + "\n")
        for values in zip(*columns, strict=True):
            fh.write(",".join(("" if math.isnan(v) else repr(v)) if i else str(int(v))
                              for i, v in enumerate(values)) + "\n")


def read_timing_csv(path: Path, *, period_s: float, clock: str, overruns: int = 0,
                    skipped_slots: int = 0) -> TimingLog:
    """A :class:`TimingLog` back from ``timing.csv`` (counts that the file does not hold are given)."""
    with open(path, encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    header = lines[0].split(",") if lines else []
    if tuple(header) != SERIES:
        raise ValueError(f"{path}: not a timing log (columns {header}, expected {list(SERIES)})")
    log = TimingLog(max(1, len(lines) - 1), period_s, clock)
    for line in lines[1:]:
        cells = line.split(",")
        value = [math.nan if c == "" else float(c) for c in cells]
        log.begin_cycle(int(value[0]), value[1], value[2])
        log.end_cycle(value[3])
        log.note_sensor_age(value[4])
        log.note_command_sent(value[5])
    log.overruns, log.skipped_slots = overruns, skipped_slots
    return log
