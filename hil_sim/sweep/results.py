"""``results.csv``: one row per run, appended as each run finishes; the sweep's journal for resuming.

Columns: ``id``, ``sample``, ``seed``, one per axis (its effective value),
one per collected field, ``pass``, ``error`` (empty when the run ran),
``wall_s``. Rows are in the order the runs finished; everything but
``wall_s`` is a function of the run alone, so the file sorted by ``id`` is
the same whatever the number of workers. A row is flushed as it is written:
a sweep that is stopped keeps every finished run, and the next invocation
skips them (a last line cut short by the stop is dropped first).
"""

from __future__ import annotations

import csv
import fcntl
import io
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from hil_sim.errors import SimError
from hil_sim.sweep.fields import format_value
from hil_sim.sweep.plan import RunTask
from hil_sim.sweep.spec import SweepSpec
from hil_sim.sweep.task import RunOutcome

__all__ = ["RESULTS_FILE", "Journal", "ResultsError", "columns", "make_row", "passes", "read_rows", "sweep_lock"]

RESULTS_FILE = "results.csv"


class ResultsError(SimError):
    """``results.csv`` belongs to another sweep (other columns), or another sweep is writing it."""


def columns(spec: SweepSpec) -> list[str]:
    """The header of a spec's ``results.csv``."""
    return ["id", "sample", "seed", *(a.name for a in spec.axes), *spec.fields, "pass", "error", "wall_s"]


def passes(spec: SweepSpec, values: Sequence[Any], error: str | None) -> bool:
    """Whether a run passed: it ran, and every criterion holds (no criteria: it ran)."""
    if error is not None:
        return False
    by_field = dict(zip(spec.fields, values, strict=True))
    return all(c.holds(by_field[c.field]) for c in spec.criteria)


def make_row(spec: SweepSpec, task: RunTask, outcome: RunOutcome) -> list[str]:
    """A run's row of ``results.csv`` (cells as text, :func:`~hil_sim.sweep.fields.format_value`)."""
    ok = passes(spec, outcome["values"], outcome["error"])
    return [task.id, str(task.sample), str(task.seed), *(format_value(v) for v in task.axis_values),
            *(format_value(v) for v in outcome["values"]), format_value(ok), outcome["error"] or "",
            f"{outcome['wall_s']:.4f}"]


def read_rows(path: Path) -> Iterator[dict[str, str]]:
    """The rows of a ``results.csv`` as dicts of text (streamed)."""
    with open(path, newline="", encoding="utf-8") as fh:
        yield from csv.DictReader(fh)


class Journal:
    """The results file of one sweep directory: what it holds already, and appending to it.

    Parameters
    ----------
    path
        ``results.csv``.
    header
        The columns this sweep writes (:func:`columns`).
    """

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = Path(path)
        self.header = header
        self._fh: IO[str] | None = None
        self._writer: Any = None

    def recorded(self, *, drop_errors: bool = False) -> set[str]:
        """The ids already in the file (creating it with its header if absent).

        A last line cut short (a sweep killed while writing) is removed first.
        With ``drop_errors`` the rows of runs that failed are removed too (they
        run again).

        Raises
        ------
        ResultsError
            The file has another header: it is another sweep's.
        """
        if not self.path.exists() or self.path.stat().st_size == 0:
            with open(self.path, "w", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow(self.header)
            return set()
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as fh:
                fh.truncate(cut)
            data = data[:cut]
        reader = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
        head = next(reader, None)
        if head != self.header:
            raise ResultsError(f"{self.path} has the columns of another sweep ({', '.join(head or [])}); "
                               "give this one its own --out, or remove the file")
        ids: set[str] = set()
        kept: list[list[str]] = []
        dropped = 0
        error_col = self.header.index("error")
        for row in reader:
            if len(row) != len(self.header):
                continue
            if drop_errors and row[error_col]:
                dropped += 1
                continue
            ids.add(row[0])
            if drop_errors:
                kept.append(row)
        if dropped:
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(self.header)
                w.writerows(kept)
            os.replace(tmp, self.path)
        return ids

    def __enter__(self) -> Journal:
        self._fh = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115 - closed in __exit__
        self._writer = csv.writer(self._fh)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def write(self, row: Sequence[str]) -> None:
        """Append one row and flush it."""
        assert self._fh is not None, "open the journal with 'with'"
        self._writer.writerow(row)
        self._fh.flush()


class sweep_lock:  # noqa: N801 - used as a context manager, like open()
    """An exclusive lock on a sweep directory (two sweeps never write one ``results.csv``).

    Raises
    ------
    ResultsError
        Another process holds it.
    """

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / ".sweep.lock"
        self._fh: IO[bytes] | None = None

    def __enter__(self) -> sweep_lock:
        self._fh = open(self.path, "wb")  # noqa: SIM115 - closed in __exit__
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._fh.close()
            self._fh = None
            raise ResultsError(f"another sweep is writing to {self.path.parent}") from exc
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

