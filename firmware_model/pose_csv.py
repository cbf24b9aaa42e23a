"""Poses and paths from CSV text: the parser behind ``scenario.kind = "csv"``.

The caller reads the file (this package does no I/O) and passes its text;
:func:`parse_pose_csv` turns it into a :class:`PoseTable`, which
:func:`firmware_model.reference.build_reference` samples at the control
period. The text is taken one line at a time (:class:`_PoseRows`, never
split into a list of lines), and bounded as it is read, so a file too large
is refused at the first row over the bound, in time and memory linear in the
bound, not in the file:

- a path (rows without times) has at most :data:`MAX_PATH_POINTS` points:
  each is a segment of the spline the path is built from (about 0.1 ms each
  on a loaded two-core machine: 10,000 points are built in about 1.5 s);
- timed poses are at most :data:`MAX_POSE_ROWS` rows (a reference has no
  more steps than that, :data:`firmware_model.reference.MAX_REFERENCE_STEPS`);
- every value is within :data:`MAX_ABS_VALUE` (m, rad, s): 1e300 is finite,
  but no robot's path, and squares of it are infinite.

The caller bounds the bytes it reads (``link.runtime.parts``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from firmware_model.errors import ParameterError

_TWO_PI = 2.0 * math.pi

#: The most points a path (a CSV without times) may have: each is a segment of its spline.
MAX_PATH_POINTS = 10_000
#: The most rows of timed poses: as many as a reference may have steps.
MAX_POSE_ROWS = 200_000
#: The largest magnitude of any value (m, rad or s): 1000 km, a thousand hours, 160,000 turns.
MAX_ABS_VALUE = 1e6

_ALIASES = {
    "t": ("t", "t_s", "time", "time_s"),
    "x": ("x", "x1", "x_m", "x1_m"),
    "y": ("y", "x2", "y_m", "x2_m"),
    "theta": ("theta", "th", "theta_rad", "heading", "heading_rad", "yaw"),
}

#: The columns of a text without a header, by the width of its first row.
_HEADERLESS = {2: ["x", "y"], 3: ["x", "y", "theta"], 4: ["t", "x", "y", "theta"]}


@dataclass(frozen=True, slots=True)
class PoseTable:
    """Poses parsed from CSV text; ``t_s`` is ``None`` when the text had no times.

    ``theta_rad`` is ``None`` when the text had no headings (a path of points).
    """

    t_s: tuple[float, ...] | None
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    theta_rad: tuple[float, ...] | None


def parse_pose_csv(text: str, *, key: str = "scenario.csv_path") -> PoseTable:
    """Parse poses from CSV text.

    Format: comma-separated rows ``t,x,y,theta`` (s, m, m, rad), ``x,y,theta``
    or ``x,y``; blank lines and lines starting with ``#`` are skipped; an
    optional header names the columns in any order (``t``/``t_s``/``time``,
    ``x``/``x1``/``x1_m``, ``y``/``x2``/``x2_m``, ``theta``/``th``/
    ``theta_rad``/``heading``/``yaw``; ``t`` needs ``theta``). Without times
    the rows are points of a path (see
    :func:`~firmware_model.reference.build_reference`). Times must increase
    strictly; headings may be wrapped (they are unwrapped afterwards).

    Raises
    ------
    ParameterError
        Under ``key``, with the line number of the first bad row.
    """
    rows = _PoseRows(key)
    for lineno, raw in enumerate(_lines(text), start=1):
        rows.add(lineno, raw)
    return rows.table()


def _lines(text: str) -> Iterator[str]:
    """The lines of ``text`` one at a time (``\\n``, ``\\r\\n`` or ``\\r`` ends), without a list of them all."""
    start, end = 0, len(text)
    while start < end:
        stop = text.find("\n", start)
        if stop < 0:
            stop = end
        line = text[start:stop]
        start = stop + 1
        if line.endswith("\r"):  # \r\n
            line = line[:-1]
        if "\r" in line:  # old Mac \r endings
            yield from line.split("\r")
        else:
            yield line


class _PoseRows:
    """The rows read so far, one line at a time; :meth:`table` checks the whole and builds it."""

    def __init__(self, key: str) -> None:
        self._key = key
        self._cols: list[str] | None = None
        self._rows: list[list[float]] = []

    def add(self, lineno: int, raw: str) -> None:
        """Take one line of the text (``lineno`` counts from 1): a comment, the header or a row."""
        line = raw.strip()
        if not line or line.startswith("#"):
            return
        fields = [f.strip() for f in line.split(",")]
        if self._cols is None and not self._rows and not _all_numbers(fields):
            self._cols = _header(fields, line, self._key, lineno)
            return
        values = self._values(fields, line, lineno)
        self._check_count(lineno, timed=len(values) == 4 if self._cols is None else "t" in self._cols)
        self._rows.append(values)

    def _check_count(self, lineno: int, *, timed: bool) -> None:
        """Refuse the row one past the bound of its kind (a path's points, timed poses)."""
        limit, what = (MAX_POSE_ROWS, "rows of timed poses") if timed else (MAX_PATH_POINTS, "path points")
        if len(self._rows) >= limit:
            hint = "" if timed else " (thin the path: points closer than the distance of a period are not needed)"
            raise ParameterError([(self._key, f"line {lineno}: more than the {limit} {what} a file may have{hint}")])

    def _values(self, fields: list[str], line: str, lineno: int) -> list[float]:
        cols, rows = self._cols, self._rows
        # Without a header the first data row fixes the width for all (2: x,y; 3: x,y,theta; 4: t,x,y,theta).
        width = len(cols) if cols is not None else (len(rows[0]) if rows else len(fields))
        if len(fields) != width or width not in (2, 3, 4):
            expected = "2, 3 or 4" if cols is None and not rows else str(width)
            raise ParameterError([(self._key, f"line {lineno}: expected {expected} fields, got {len(fields)}")])
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            raise ParameterError([(self._key, f"line {lineno}: not a number in {line!r}")]) from None
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError([(self._key, f"line {lineno}: values must be finite")])
        big = next((v for v in vals if abs(v) > MAX_ABS_VALUE), None)
        if big is not None:
            raise ParameterError([(self._key, f"line {lineno}: {big:g} is beyond the +-{MAX_ABS_VALUE:g} "
                                   "(m, rad, s) a value may have")])
        return vals

    def table(self) -> PoseTable:
        """The poses read, by column; times checked, headings unwrapped."""
        rows, key = self._rows, self._key
        cols = self._cols if self._cols is not None else _HEADERLESS[len(rows[0]) if rows else 4]
        if len(rows) < 2:
            raise ParameterError([(key, "needs at least two poses")])
        col = {name: [r[j] for r in rows] for j, name in enumerate(cols)}
        t = col.get("t")
        if t is not None and any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ParameterError([(key, "times must increase strictly")])
        theta = col.get("theta")
        return PoseTable(tuple(t) if t is not None else None, tuple(col["x"]), tuple(col["y"]),
                         tuple(unwrap_angles(theta)) if theta is not None else None)


def _all_numbers(fields: list[str]) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


def _header(fields: list[str], line: str, key: str, lineno: int) -> list[str]:
    """The canonical column names of a header line; each of x, y once, ``t`` only with ``theta``."""
    cols = [_column_name(f, key, lineno) for f in fields]
    if len(set(cols)) != len(cols) or not {"x", "y"} <= set(cols) or ("t" in cols and "theta" not in cols):
        raise ParameterError([(key, f"line {lineno}: header needs x, y (and optionally theta, "
                               f"or t and theta), each once: {line!r}")])
    return cols


def _column_name(field: str, key: str, lineno: int) -> str:
    name = field.lower()
    for canon, aliases in _ALIASES.items():
        if name in aliases:
            return canon
    raise ParameterError([(key, f"line {lineno}: unknown column {field!r}")])


def unwrap_angles(angles: Sequence[float]) -> list[float]:
    """Continuous copy of ``angles``: each step is brought into [-pi, pi)."""
    out: list[float] = []
    for a in angles:
        if out:
            n = round((a - out[-1]) / _TWO_PI)
            a = a - n * _TWO_PI if n else a
        out.append(a)
    return out
