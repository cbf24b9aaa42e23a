"""A ``trace.csv`` as numpy arrays by column name (for analysis, comparisons and user tests)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import numpy.typing as npt

from link.runtime.trace import TRACE_COLUMNS

#: Columns that hold integers and text; every other column is a float (NaN where empty).
INT_COLUMNS = frozenset(("k", "ref_k", "saturated"))
TEXT_COLUMNS = frozenset(("law", "state"))

TraceArrays = dict[str, npt.NDArray[np.generic]]


def read_trace_arrays(path: Path) -> TraceArrays:
    """The columns of a trace: ``float64`` (NaN for an empty cell), ``int64`` for k, ref_k, saturated, str for text.

    Raises
    ------
    OSError
        The file cannot be read.
    ValueError
        It is not a trace of this version (its header differs from
        :data:`~link.runtime.trace.TRACE_COLUMNS`), or a cell is malformed.
    """
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) != TRACE_COLUMNS:
            raise ValueError(f"{path}: not a trace.csv of this version (header {(header or [])[:3]} ...)")
        rows = [r for r in reader if len(r) == len(header)]  # a last line cut short (a kill) is dropped
    out: TraceArrays = {}
    for j, name in enumerate(TRACE_COLUMNS):
        cells = [r[j] for r in rows]
        if name in TEXT_COLUMNS:
            out[name] = np.array(cells, dtype=str)
        elif name in INT_COLUMNS:
            out[name] = np.array([int(c) for c in cells], dtype=np.int64)
        else:
            out[name] = np.array([float(c) if c else np.nan for c in cells], dtype=np.float64)
    return out
