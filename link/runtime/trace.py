"""The per-cycle trace, ``trace.csv``: one row per control step.

A row is a :class:`TraceRow`, built by column name; :data:`TRACE_COLUMNS`
is its field order, the CSV header. Floats are written with ``repr``
(shortest round-tripping form), so the trace can be re-checked offline bit
for bit; rows are streamed as they come (line-buffered) so a crash loses
nothing already stepped.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import operator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO


@dataclass(frozen=True, slots=True)
class TraceRow:
    """One control cycle as the trace keeps it (the contract columns, in order).

    The true pose and wheel speeds and the errors measured against them are
    NaN where no truth exists (a robot); ``ref_k`` is -1 when nothing was
    tracked.
    """

    k: int
    t_s: float
    law: str
    x1_m: float
    x2_m: float
    theta_rad: float
    x1_est_m: float
    x2_est_m: float
    theta_est_rad: float
    x1d_m: float
    x2d_m: float
    thetad_rad: float
    e1_full: float
    e2_full: float
    e1_comp: float
    u1_mps: float
    u2_radps: float
    wheel_left_cmd_radps: float
    wheel_right_cmd_radps: float
    wheel_left_actual_radps: float
    wheel_right_actual_radps: float
    position_error_m: float
    cross_track_error_m: float
    saturated: bool
    state: str
    ref_k: int


#: The contract columns, in order (the CSV header).
TRACE_COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TraceRow))

_values = operator.attrgetter(*TRACE_COLUMNS)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class TraceWriter:
    """Stream :class:`TraceRow` records to a CSV file."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        # Line-buffered: each row reaches the OS as it is written, so a process that is
        # killed mid-run keeps every cycle it stepped.
        self._file: TextIO = open(self.path, "w", encoding="utf-8", newline="", buffering=1)  # noqa: SIM115
        self._file.write(",".join(TRACE_COLUMNS) + "\n")
        self.rows = 0

    def write(self, row: TraceRow) -> None:
        """Append one row."""
        self._file.write(",".join(map(_cell, _values(row))) + "\n")
        self.rows += 1

    def close(self) -> None:
        """Flush and close the file."""
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_trace(path: Path) -> list[dict[str, str]]:
    """Read a trace back as a list of dicts (strings; convert as needed)."""
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(io.StringIO(fh.read())))
