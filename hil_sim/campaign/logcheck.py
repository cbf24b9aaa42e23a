"""The log check: every frame seen is in the log, in order, none twice; the trace has no gap.

A frame log (``can.log``, ``emulator.log``) is compared with a witness of
what its owner saw (:class:`hil_sim.campaign.witness.BusWitness`, or the
peer's log for a process that was killed). A trace (``trace.csv``) is checked
for one row per loop cycle: ``k`` = 0, 1, 2, ... with no gap, times strictly
increasing (on the period grid in simulated time) and as many rows as the
scheduler ran cycles.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import can

from hil_sim.campaign.witness import FrameKey, frame_key


@dataclass(frozen=True, slots=True)
class LogCheck:
    """The outcome of comparing one frame log with what its owner saw.

    Attributes
    ----------
    path
        The log checked.
    witnessed, logged
        Frames the owner saw (after any exclusions) and records in the log.
    missing
        Witnessed frames absent from the log (a lost record), as a multiset count.
    extra
        Records with no witnessed frame (a record written twice, or invented).
    in_order
        The records are the witnessed frames in the order they were seen.
    timestamps_monotonic
        Record timestamps never go backwards.
    first_mismatch
        Index of the first record that differs from the witness, ``None`` if none.
    lost_tail
        For a prefix check (a killed process): witnessed frames after the last
        record, i.e. not yet written when the process died.
    """

    path: str
    witnessed: int
    logged: int
    missing: int
    extra: int
    in_order: bool
    timestamps_monotonic: bool
    first_mismatch: int | None
    lost_tail: int = 0

    @property
    def ok(self) -> bool:
        """Nothing lost, nothing twice, in order, time never backwards."""
        return (self.missing == 0 and self.extra == 0 and self.in_order and self.timestamps_monotonic
                and self.lost_tail == 0)

    def as_dict(self) -> dict[str, object]:
        """Plain data for the report, with ``ok``."""
        return {**asdict(self), "ok": self.ok}


def read_log(path: str | Path) -> tuple[list[FrameKey], list[float]]:
    """Records of a python-can log file (any format :class:`can.LogReader` reads): keys and timestamps."""
    keys: list[FrameKey] = []
    stamps: list[float] = []
    with can.LogReader(str(path)) as reader:
        for msg in reader:
            keys.append(frame_key(msg, is_rx=bool(msg.is_rx)))
            stamps.append(float(msg.timestamp))
    return keys, stamps


def _first_mismatch(a: Sequence[FrameKey], b: Sequence[FrameKey]) -> int | None:
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return i
    return None if len(a) == len(b) else min(len(a), len(b))


def _is_subsequence(small: Sequence[FrameKey], big: Sequence[FrameKey]) -> bool:
    it = iter(big)
    return all(any(x == y for y in it) for x in small)


def compare(path: str | Path, witnessed: Sequence[FrameKey], logged: Sequence[FrameKey],
            stamps: Sequence[float], *, prefix: bool = False) -> LogCheck:
    """Compare log records with the witnessed frames.

    ``prefix=True`` is for a process that was killed: the log must be a
    prefix of the witness; frames after the last record are ``lost_tail``.
    """
    monotonic = all(b >= a for a, b in zip(stamps, stamps[1:], strict=False))
    if prefix:
        head = list(witnessed[:len(logged)])
        mismatch = _first_mismatch(head, logged)
        missing_c = Counter(head) - Counter(logged)
        extra_c = Counter(logged) - Counter(head)
        return LogCheck(str(path), len(witnessed), len(logged), sum(missing_c.values()),
                        sum(extra_c.values()), mismatch is None, monotonic, mismatch,
                        lost_tail=max(0, len(witnessed) - len(logged)))
    missing_c = Counter(witnessed) - Counter(logged)
    extra_c = Counter(logged) - Counter(witnessed)
    mismatch = _first_mismatch(witnessed, logged)
    in_order = mismatch is None or (not extra_c and _is_subsequence(logged, witnessed))
    return LogCheck(str(path), len(witnessed), len(logged), sum(missing_c.values()),
                    sum(extra_c.values()), in_order, monotonic, mismatch)


def check_log(path: str | Path, witnessed: Iterable[FrameKey], *,
              keep: Callable[[FrameKey], bool] | None = None, prefix: bool = False) -> LogCheck:
    """Read ``path`` and compare it with ``witnessed`` (filtered by ``keep`` when given).

    A missing or unreadable log counts every witnessed frame as missing.
    """
    seen = [f for f in witnessed if keep is None or keep(f)]
    try:
        logged, stamps = read_log(path)
    except (OSError, ValueError) as exc:
        return LogCheck(f"{path} (unreadable: {exc})", len(seen), 0, len(seen), 0, False, True, 0)
    return compare(path, seen, logged, stamps, prefix=prefix)


@dataclass(frozen=True, slots=True)
class TraceCheck:
    """One row per cycle, no gap.

    Attributes
    ----------
    rows
        Data rows in ``trace.csv``.
    cycles
        Cycles the scheduler ran (the report's ``timing.cycles``), ``None`` if
        unknown (a killed process wrote no report).
    k_contiguous
        ``k`` runs 0, 1, 2, ... without a gap or a repeat.
    t_increasing
        Cycle times strictly increase.
    t_on_grid
        Simulated time only: every time step is a whole number of periods.
    """

    path: str
    rows: int
    cycles: int | None
    k_contiguous: bool
    t_increasing: bool
    t_on_grid: bool

    @property
    def ok(self) -> bool:
        """Every check passed (and the row count matches the cycles, when known)."""
        return (self.k_contiguous and self.t_increasing and self.t_on_grid and self.rows > 0
                and (self.cycles is None or self.rows == self.cycles))

    def as_dict(self) -> dict[str, object]:
        """Plain data for the report, with ``ok``."""
        return {**asdict(self), "ok": self.ok}


def read_trace(path: str | Path) -> list[dict[str, str]]:
    """``trace.csv`` rows as dicts of strings (a torn last line, from a killed process, is dropped)."""
    with open(path, encoding="utf-8", newline="") as fh:
        text = fh.read()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    rows = list(csv.DictReader(text.splitlines()))
    return rows


def check_trace(path: str | Path, *, cycles: int | None, period_s: float, sim: bool) -> TraceCheck:
    """Check ``trace.csv`` for one row per cycle (see :class:`TraceCheck`)."""
    try:
        rows = read_trace(path)
    except OSError:
        return TraceCheck(str(path), 0, cycles, False, False, False)
    ks = [int(r["k"]) for r in rows]
    ts = [float(r["t_s"]) for r in rows]
    steps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
    on_grid = True
    if sim:
        # Lockstep times are start + slot * T, so each step is a whole number (>= 1) of periods.
        on_grid = all(round(s / period_s) >= 1 and math.isclose(s, round(s / period_s) * period_s,
                                                                abs_tol=1e-9) for s in steps)
    return TraceCheck(str(path), len(rows), cycles, ks == list(range(len(rows))),
                      all(s > 0.0 for s in steps), on_grid)
