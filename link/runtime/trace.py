"""The per-cycle trace, ``trace.csv``: one row per control step.

A row is a :class:`TraceRow`, built by column name; :data:`TRACE_COLUMNS`
is its field order, the CSV header. Floats are written with ``repr``
(shortest round-tripping form), so the trace can be re-checked offline bit
for bit. Rows are streamed as they come: in wall time line-buffered, so a
crash loses nothing already stepped; in lockstep simulated time in batches
(``write_through=False``: a crash loses at most the newest batch, which a
re-run of the same seed reproduces bit for bit).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import operator
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO


@dataclass(frozen=True, slots=True)
class TraceRow:
    """One control cycle as the trace keeps it (the contract columns, in order).

    The true pose and wheel speeds (``x1_m`` ... ``wheel_*_actual_radps``)
    and the errors measured against them (``position_error_m``,
    ``cross_track_error_m``) are NaN where no truth exists (a robot). The
    ``*_est_m`` errors are the firmware's own, from its odometry estimate, and
    ``wheel_*_reported_radps`` what the drives report (their encoder
    velocity estimates): what a robot has. Errors are NaN when nothing was
    tracked (``ref_k`` -1).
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
    position_error_est_m: float
    cross_track_error_est_m: float
    wheel_left_reported_radps: float
    wheel_right_reported_radps: float


#: The contract columns, in order (the CSV header).
TRACE_COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TraceRow))

_values = operator.attrgetter(*TRACE_COLUMNS)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


#: Columns written other than by ``repr`` (which :func:`_cell` gives numbers): text as it is,
#: booleans as 1/0.
_KINDS = {f.name: f.type for f in dataclasses.fields(TraceRow)}
_SPECIAL_AT = tuple(i for i, name in enumerate(TRACE_COLUMNS) if _KINDS[name] in (str, "str", bool, "bool"))


class TraceWriter:
    """Stream :class:`TraceRow` records to a CSV file.

    Parameters
    ----------
    path
        The CSV file (created, truncated).
    write_through
        True: line-buffered, each row reaches the operating system as it is
        written (wall time: a process killed mid-run keeps every cycle it
        stepped). False: block-buffered, rows reach the file in batches and
        at :meth:`close` (lockstep: a re-run reproduces what a crash loses).

    A row that cannot be written (a full disk) raises ``OSError`` from
    :meth:`write` for its caller to count; so does the header, at the first
    row, if the disk was already full when the file was opened.
    """

    def __init__(self, path: Path, *, write_through: bool = True) -> None:
        self.path = Path(path)
        self._file: TextIO = open(self.path, "w", encoding="utf-8", newline="",  # noqa: SIM115
                                  buffering=1 if write_through else -1)
        self.rows = 0
        self._header = False
        try:
            self._write_header()
        except OSError:
            pass  # tried again with the first row, whose caller counts the failure

    def _write_header(self) -> None:
        self._file.write(",".join(TRACE_COLUMNS) + "\n")
        self._header = True

    def write(self, row: TraceRow) -> None:
        """Append one row (``OSError`` when it cannot be written; cells as :func:`_cell` gives them)."""
        if not self._header:
            self._write_header()
        values = _values(row)
        cells = list(map(repr, values))  # the number columns: repr, as _cell writes a number
        for i in _SPECIAL_AT:
            cells[i] = _cell(values[i])
        self._file.write(",".join(cells) + "\n")
        self.rows += 1

    def close(self) -> None:
        """Flush and close the file (a failing flush is not raised: the rows were counted)."""
        if not self._file.closed:
            try:
                self._file.close()
            except OSError:
                pass

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_INT_COLUMNS = frozenset(("k", "ref_k"))
_TEXT_COLUMNS = frozenset(("law", "state"))


def parse_row(cells: list[str]) -> TraceRow:
    """A :class:`TraceRow` back from its CSV cells (floats round-trip exactly through ``repr``)."""
    values: dict[str, object] = {}
    for name, cell in zip(TRACE_COLUMNS, cells, strict=True):
        if name in _INT_COLUMNS:
            values[name] = int(cell)
        elif name in _TEXT_COLUMNS:
            values[name] = cell
        elif name == "saturated":
            values[name] = cell == "1"
        else:
            values[name] = float(cell)
    return TraceRow(**values)  # type: ignore[arg-type]


def fill_trace(path: Path, fill: Callable[[TraceRow], TraceRow]) -> int:
    """Rewrite a streamed trace row by row through ``fill``, atomically (temporary file, rename).

    For what is known only after the run (the truth recorded by an emulator
    in another process). Memory stays bounded: one row at a time. Returns
    the rows written.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    n = 0
    with open(path, encoding="utf-8", newline="") as src, TraceWriter(tmp, write_through=False) as dst:
        header = src.readline().rstrip("\n").split(",")
        if tuple(header) != TRACE_COLUMNS:
            raise ValueError(f"{path}: not a trace of this version (columns {header[:3]} ...)")
        for line in src:
            if line.endswith("\n"):  # a last line cut short (a kill) is dropped, not guessed
                dst.write(fill(parse_row(line.rstrip("\n").split(","))))
                n += 1
    os.replace(tmp, path)
    return n


def read_trace(path: Path) -> list[dict[str, str]]:
    """Read a trace back as a list of dicts (strings; convert as needed)."""
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(io.StringIO(fh.read())))
