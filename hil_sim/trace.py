"""The per-cycle trace, ``trace.csv``: one row per control step.

Floats are written with ``repr`` (shortest round-tripping form), so the trace
can be re-checked offline bit for bit; rows are streamed as they come so a
crash loses nothing already stepped.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TextIO

#: The contract columns (issue 2), in order; later columns are extras.
TRACE_COLUMNS: tuple[str, ...] = (
    "k", "t_s", "law",
    "x1_m", "x2_m", "theta_rad",
    "x1_est_m", "x2_est_m", "theta_est_rad",
    "x1d_m", "x2d_m", "thetad_rad",
    "e1_full", "e2_full", "e1_comp",
    "u1_mps", "u2_radps",
    "wheel_left_cmd_radps", "wheel_right_cmd_radps",
    "wheel_left_actual_radps", "wheel_right_actual_radps",
    "position_error_m", "cross_track_error_m",
    "saturated", "state", "ref_k",
)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class TraceWriter:
    """Stream rows of :data:`TRACE_COLUMNS` to a CSV file."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        # Line-buffered: each row reaches the OS as it is written, so a process that is
        # killed mid-run keeps every cycle it stepped.
        self._file: TextIO = open(self.path, "w", encoding="utf-8", newline="", buffering=1)  # noqa: SIM115
        self._file.write(",".join(TRACE_COLUMNS) + "\n")
        self.rows = 0

    def write(self, row: tuple[object, ...]) -> None:
        """Append one row (values in column order)."""
        self._file.write(",".join(map(_cell, row)) + "\n")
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
    import csv

    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(io.StringIO(fh.read())))
