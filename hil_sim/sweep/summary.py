"""``summary.json`` and ``summary.md``: pass rate with its interval, percentiles, breakdowns, the worst runs.

Read back from ``results.csv`` (streamed; only the columns' values are held,
a few numbers per run). The pass rate's 95 % confidence interval is
Wilson's score interval, which stays inside [0, 1] and is sound at 0 or n
passes, unlike the normal approximation. Percentiles are numpy's
(linear interpolation between order statistics) over the runs that ran and
have the value. Along an axis drawn from a continuous distribution, runs are
put in :data:`AXIS_BINS` equal-width bins of the drawn values.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hil_sim.sweep.fields import field_kind, format_value, parse_cell
from hil_sim.sweep.results import read_rows
from hil_sim.sweep.spec import Axis, SweepSpec

__all__ = ["AXIS_BINS", "Z95", "Table", "axis_is_numeric", "load_table", "numeric_fields", "percentiles", "summarise",
           "wilson"]

#: Standard normal quantile for a two-sided 95 % interval.
Z95 = 1.959963984540054
AXIS_BINS = 5
PERCENTILES = (5, 25, 50, 75, 95)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``(0, 1)`` when ``n`` is 0)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # At k = 0 (k = n) the lower (upper) end is exactly 0 (1); rounding would leave 1e-17.
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def percentiles(values: Iterable[float]) -> dict[str, float | int | None]:
    """``n``, ``min``, ``p5`` ... ``p95``, ``max``, ``mean`` of the finite values."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    out: dict[str, float | int | None] = {"n": int(a.size)}
    if a.size == 0:
        out.update({"min": None, **{f"p{q}": None for q in PERCENTILES}, "max": None, "mean": None})
        return out
    out["min"] = float(a.min())
    for q, v in zip(PERCENTILES, np.percentile(a, PERCENTILES), strict=True):
        out[f"p{q}"] = float(v)
    out["max"] = float(a.max())
    out["mean"] = float(a.mean())
    return out


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson(k, n)
    return {"passed": k, "n": n, "rate": k / n if n else None, "ci95": [lo, hi]}


def axis_is_numeric(axis: Axis) -> bool:
    """Whether an axis's values are numbers (a continuous distribution, or numeric grid / choice values)."""
    if axis.kind in ("uniform", "normal", "log_uniform"):
        return True
    if axis.kind == "sets":
        return False
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axis.values)


@dataclass
class Table:
    """The recorded runs of a sweep, column by column (values typed)."""

    ids: list[str] = field(default_factory=list)
    samples: list[int] = field(default_factory=list)
    axes: dict[str, list[Any]] = field(default_factory=dict)
    fields: dict[str, list[Any]] = field(default_factory=dict)
    passed: list[bool] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    wall_s: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.ids)

    def numeric(self, name: str) -> np.ndarray:
        """A field's values as floats (NaN where missing or the run failed)."""
        return np.asarray([float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and not e
                           else math.nan for v, e in zip(self.fields[name], self.errors, strict=True)])


def load_table(spec: SweepSpec, path: Path, planned: set[str] | None = None) -> Table:
    """Read ``results.csv`` (only the rows of ``planned`` ids, each once)."""
    kinds = {f: field_kind(f) for f in spec.fields}
    numeric_axes = {a.name: axis_is_numeric(a) for a in spec.axes}
    t = Table(axes={a.name: [] for a in spec.axes}, fields={f: [] for f in spec.fields})
    seen: set[str] = set()
    for row in read_rows(path):
        rid = row["id"]
        if rid in seen or (planned is not None and rid not in planned):
            continue
        seen.add(rid)
        t.ids.append(rid)
        t.samples.append(int(row["sample"]))
        for name, numeric in numeric_axes.items():
            cell = row[name]
            t.axes[name].append(parse_cell(cell, "number" if numeric and not cell.startswith("[") else "text"))
        for f, kind in kinds.items():
            t.fields[f].append(parse_cell(row[f], kind))
        t.passed.append(row["pass"] == "true")
        t.errors.append(row["error"])
        t.wall_s.append(float(row["wall_s"]))
    return t


def numeric_fields(spec: SweepSpec, table: Table) -> list[str]:
    """The collected fields that hold numbers."""
    out = []
    for f in spec.fields:
        kind = field_kind(f)
        if kind == "number" or (kind == "any" and any(isinstance(v, float) for v in table.fields[f])):
            out.append(f)
    return out


def _categories(axis: Axis, seen: Sequence[Any]) -> list[Any]:
    """The values of a categorical axis, in the spec's order (then any other seen)."""
    out = list(axis.values)
    for v in seen:
        if v not in out:
            out.append(v)
    return out


def _select(table: Table, mask: np.ndarray, numeric: list[str]) -> dict[str, Any]:
    n = int(mask.sum())
    k = int(np.asarray(table.passed)[mask].sum()) if n else 0
    out = _rate(k, n)
    out["p50"] = {f: _median(table.numeric(f)[mask]) for f in numeric}
    return out


def _median(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else None


def _axis_breakdown(spec: SweepSpec, table: Table, numeric: list[str]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for axis in spec.axes:
        col = table.axes[axis.name]
        rows: list[dict[str, Any]] = []
        if axis.kind in ("uniform", "normal", "log_uniform"):
            vals = np.asarray([v if isinstance(v, float) else math.nan for v in col], dtype=float)
            finite = vals[np.isfinite(vals)]
            if finite.size:
                edges = np.linspace(float(finite.min()), float(finite.max()), AXIS_BINS + 1)
                for i in range(AXIS_BINS):
                    lo, hi = edges[i], edges[i + 1]
                    mask = (vals >= lo) & ((vals < hi) if i < AXIS_BINS - 1 else (vals <= hi))
                    rows.append({"bin": [float(lo), float(hi)], **_select(table, mask, numeric)})
        else:
            keys = [format_value(v) for v in col]
            for value in _categories(axis, col):
                mask = np.asarray([k == format_value(value) for k in keys], dtype=bool)
                rows.append({"value": value, **_select(table, mask, numeric)})
        out[axis.name] = rows
    return out


def _groups(spec: SweepSpec, table: Table, numeric: list[str]) -> list[dict[str, Any]]:
    names = list(spec.group_by) + list(dict.fromkeys(a for a, _ in spec.baselines))
    if not names:
        return []
    keys = list(zip(*(map(format_value, table.axes[n]) for n in names), strict=True)) if len(table) else []
    out = []
    for combo in itertools.product(*(_categories(spec.axis(n), table.axes[n]) for n in names)):
        key = tuple(format_value(v) for v in combo)
        mask = np.asarray([k == key for k in keys], dtype=bool)
        if not mask.any():
            continue
        entry: dict[str, Any] = {"values": dict(zip(names, combo, strict=True)), **_rate(
            int(np.asarray(table.passed)[mask].sum()), int(mask.sum()))}
        entry["fields"] = {f: percentiles(table.numeric(f)[mask].tolist()) for f in numeric}
        out.append(entry)
    return out


def _cells(table: Table, i: int, names: Sequence[str]) -> tuple[str, ...]:
    """Run ``i``'s values of the axes ``names``, as text."""
    return tuple(format_value(table.axes[n][i]) for n in names)


def _add_ratios(bucket: dict[str, list[float]], data: dict[str, np.ndarray], i: int, j: int) -> None:
    """Each field of run ``i`` over its partner ``j``'s, where both are finite and the partner's is not 0."""
    for f, values in data.items():
        a, b = values[i], values[j]
        if math.isfinite(a) and math.isfinite(b) and b != 0.0:
            bucket[f].append(a / b)


def _paired(spec: SweepSpec, table: Table, numeric: list[str]) -> list[dict[str, Any]]:
    """Each run's fields over its partner's at each baseline (same sample, same other grid values), in turn.

    With several baselines, a baseline's ratios are grouped by ``group_by``
    and the other baselines' axes too (each entry says its ``baseline``).
    """
    if not len(table):
        return []
    return [entry for baseline in spec.baselines for entry in _paired_to(spec, table, numeric, baseline)]


def _paired_to(spec: SweepSpec, table: Table, numeric: list[str], baseline: tuple[str, Any]
               ) -> list[dict[str, Any]]:
    """Each run's fields over its partner's at ``baseline``, grouped (see :func:`_paired`)."""
    b_axis, b_value = baseline
    by = [*spec.group_by, *dict.fromkeys(a for a, _ in spec.baselines if a != b_axis)]
    grid = [a.name for a in spec.grid_axes if a.name != b_axis]
    bkey = format_value(b_value)
    data = {f: table.numeric(f) for f in numeric}
    partner = {(table.samples[i], *_cells(table, i, grid)): i for i in range(len(table))
               if format_value(table.axes[b_axis][i]) == bkey}
    groups: dict[tuple[str, ...], dict[str, list[float]]] = {}
    labels: dict[tuple[str, ...], dict[str, Any]] = {}
    for i in range(len(table)):
        value = table.axes[b_axis][i]
        j = partner.get((table.samples[i], *_cells(table, i, grid)))
        if format_value(value) == bkey or j is None:
            continue
        gkey = (*_cells(table, i, by), format_value(value))
        labels[gkey] = {**{g: table.axes[g][i] for g in by}, b_axis: value}
        _add_ratios(groups.setdefault(gkey, {f: [] for f in numeric}), data, i, j)
    order = [tuple(format_value(v) for v in combo) for combo in itertools.product(
        *(_categories(spec.axis(n), table.axes[n]) for n in (*by, b_axis)))]
    several = len(spec.baselines) > 1
    return [{"values": labels[g], "ratios": {f: percentiles(r) for f, r in groups[g].items()},
             **({"baseline": {"axis": b_axis, "value": b_value}} if several else {})}
            for g in order if g in groups]


def _worst(spec: SweepSpec, table: Table) -> list[dict[str, Any]]:
    if spec.worst_by is None or spec.keep_worst == 0:
        return []
    vals = table.numeric(spec.worst_by)
    order = [i for i in np.argsort(-vals if spec.worst == "largest" else vals, kind="stable")
             if math.isfinite(vals[i])]
    return [{"id": table.ids[i], "value": float(vals[i]), "sample": table.samples[i],
             "axes": {a.name: table.axes[a.name][i] for a in spec.axes}} for i in order[:spec.keep_worst]]


def summarise(spec: SweepSpec, table: Table, *, planned: int) -> dict[str, Any]:
    """The summary document (what ``summary.json`` holds, less what the sweep adds: engine, wall time, worst dirs)."""
    numeric = numeric_fields(spec, table)
    errors = [e for e in table.errors if e]
    fields: dict[str, Any] = {}
    for f in spec.fields:
        if f in numeric:
            fields[f] = percentiles(table.numeric(f).tolist())
        else:
            counts: dict[str, int] = {}
            for v, e in zip(table.fields[f], table.errors, strict=True):
                if not e:
                    counts[format_value(v)] = counts.get(format_value(v), 0) + 1
            fields[f] = {"counts": counts}
    return {
        "name": spec.name,
        "runs": {"planned": planned, "recorded": len(table), "errors": len(errors),
                 "timeouts": sum(1 for e in errors if e.startswith("timeout")), "passed": sum(table.passed)},
        "criteria": [c.text for c in spec.criteria],
        "pass_rate": {**_rate(sum(table.passed), len(table)), "interval": "Wilson score, 95 %"},
        "fields": fields,
        "axes": _axis_breakdown(spec, table, numeric),
        "groups": _groups(spec, table, numeric),
        "paired": _paired(spec, table, numeric),
        "worst": _worst(spec, table),
        "run_wall_s": percentiles(table.wall_s),
        "errors_seen": _error_kinds(errors),
    }


def _error_kinds(errors: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for e in errors:
        kind = e.split(":", 1)[0]
        out[kind] = out.get(kind, 0) + 1
    return out
