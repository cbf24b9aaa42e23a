"""A sweep's specification (``SPEC.toml``): what to vary, what to collect, what passes.

Every key is checked when the file is read, and every problem is reported
with its key, before anything runs (:class:`SweepSpecError`). The format::

    name = "robustness"           # default: the file's stem
    seed = 7                      # every run's seed and every draw derive from it
    samples = 200                 # Monte-Carlo samples per grid point (default 1)
    plant = "realistic"           # or "ideal"
    clock = "sim"                 # lockstep (default) or "wall"
    timeout_s = 120               # a run taking longer is recorded as an error
    config = "base.toml"          # optional: a difftrack configuration file (relative to the spec)
    fields = ["tracking.rms_cross_track_error_m", "status.outcome"]
    pass = ["tracking.rms_cross_track_error_m < 0.05", "status.outcome == 'completed'"]
    keep_worst = 5                # the K worst runs keep their full run directories
    worst_by = "tracking.rms_cross_track_error_m"
    worst = "largest"             # or "smallest"
    min_pass_rate = 0.9           # optional: exit 1 below it

    [base.scenario]               # any `difftrack run` keys, as in a configuration file
    kind = "figure8"

    [[axes]]                      # a grid of values
    key = "controller.period_s"
    grid = [0.05, 0.1]

    [[axes]]                      # a grid of named sets of keys
    name = "controller"
    sets.paper = { "controller.law" = "paper" }
    sets.kanayama = { "controller.law" = "kanayama" }

    [[axes]]                      # a distribution, drawn once per sample
    key = "emulator.wheel_radius_scale[0]"     # [i]: one element of a list value
    normal = { mean = 1.0, std = 0.02 }        # or uniform / log_uniform = { low, high },
                                               # choice = { values = [...], weights = [...] }

    [summary]
    group_by = ["controller", "controller.period_s"]   # field percentiles per combination
    baseline = { axis = "model", value = "nominal" }   # paired ratios against these runs (or a list of
                                                       # such tables: ratios against each in turn)

Runs are every combination of the grid axes, ``samples`` times; sample
``i`` draws the same values (and the same run seed) at every grid point,
so grid points are compared under common random numbers. Where two axes
set the same key the later one wins.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

from hil_sim.errors import SimError
from hil_sim.run_config import RunConfig
from hil_sim.sweep.axes import DISTRIBUTIONS, Axis, check_config, is_number, parse_axis, render_value
from hil_sim.sweep.fields import field_kind

__all__ = ["DISTRIBUTIONS", "RESERVED_COLUMNS", "Axis", "Criterion", "SweepSpec", "SweepSpecError",
           "load_spec", "render_value", "spec_from_table"]

#: Columns of ``results.csv`` that are not axes or fields.
RESERVED_COLUMNS = ("id", "sample", "seed", "pass", "error", "wall_s")
_TOP_KEYS = ("name", "seed", "samples", "plant", "clock", "timeout_s", "config", "base", "axes", "fields",
             "pass", "keep_worst", "worst_by", "worst", "min_pass_rate", "summary")
_OPS = ("<=", ">=", "==", "!=", "<", ">")
_CRITERION = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*(<=|>=|==|!=|<|>)\s*(.+?)\s*$")


class SweepSpecError(SimError, ValueError):
    """A sweep specification is invalid.

    Parameters
    ----------
    violations
        ``(key, message)`` pairs, one per problem; ``key`` names the spec's
        key (``axes[2].normal.std``, ``base.scenario.kind``, ``pass[0]``).
    """

    def __init__(self, violations: Sequence[tuple[str, str]]) -> None:
        self.violations: tuple[tuple[str, str], ...] = tuple(violations)
        super().__init__("; ".join(f"{k}: {m}" for k, m in self.violations) or "invalid sweep spec")


@dataclass(frozen=True, slots=True)
class Criterion:
    """One pass criterion: ``FIELD OP VALUE`` (``tracking.rms_cross_track_error_m < 0.02``)."""

    field: str
    op: str
    value: Any
    text: str

    def holds(self, got: Any) -> bool:
        """Whether a run's value meets the criterion (a missing value never does)."""
        if got is None:
            return False
        if isinstance(self.value, (int, float)) and not isinstance(self.value, bool):
            if isinstance(got, bool) or not isinstance(got, (int, float)) or math.isnan(got):
                return False
            a, b = float(got), float(self.value)
            return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b, "==": a == b, "!=": a != b}[self.op]
        if self.op == "==":
            return bool(got == self.value)
        if self.op == "!=":
            return bool(got != self.value)
        return False


@dataclass(frozen=True, slots=True)
class SweepSpec:
    """A validated sweep specification (see the module docstring for the file format).

    Attributes
    ----------
    base
        ``(key, value)`` pairs every run starts from: the ``config`` file's
        keys, then ``[base]``'s, in order.
    fields
        Every report field collected: ``fields``, then those the criteria
        and ``worst_by`` read.
    """

    name: str
    seed: int = 1
    samples: int = 1
    plant: str = "realistic"
    clock: str = "sim"
    timeout_s: float | None = None
    base: tuple[tuple[str, Any], ...] = ()
    axes: tuple[Axis, ...] = ()
    fields: tuple[str, ...] = ()
    criteria: tuple[Criterion, ...] = ()
    keep_worst: int = 0
    worst_by: str | None = None
    worst: str = "largest"
    min_pass_rate: float | None = None
    group_by: tuple[str, ...] = ()
    baseline: tuple[str, Any] | None = None
    source: Path | None = None
    #: Every baseline (``[summary] baseline`` may list several); ``baseline`` is the first.
    baselines: tuple[tuple[str, Any], ...] = ()

    def base_overrides(self) -> list[str]:
        """The base as ``key=value`` overrides (what :func:`hil_sim.run_config.load_config` takes)."""
        return [f"{k}={render_value(v)}" for k, v in self.base]

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        """The axes whose values are enumerated."""
        return tuple(a for a in self.axes if a.is_grid)

    @property
    def drawn_axes(self) -> tuple[Axis, ...]:
        """The axes drawn once per sample."""
        return tuple(a for a in self.axes if not a.is_grid)

    def axis(self, name: str) -> Axis:
        """The axis called ``name``."""
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)


#: The bench's settings outside any section besides ``seed`` (``calibration_fit``): set in ``[base]`` itself.
_TOP_LEVEL_SETTINGS = frozenset(f.name for f in fields(RunConfig)
                                if f.name != "seed" and not is_dataclass(getattr(RunConfig(), f.name)))


def _flatten(table: Mapping[str, Any], where: str, problems: list[tuple[str, str]]) -> list[tuple[str, Any]]:
    """``{"scenario": {"kind": "x"}}`` -> ``[("scenario.kind", "x")]``; a top-level setting as is (not ``seed``)."""
    out: list[tuple[str, Any]] = []
    for name, value in table.items():
        if isinstance(value, Mapping):
            for key, v in value.items():
                if isinstance(v, Mapping):
                    problems.append((f"{where}{name}.{key}", "expected a value, not a table"))
                else:
                    out.append((f"{name}.{key}", v))
        elif name == "seed":
            problems.append((f"{where}seed", "each run's seed is derived from the sweep's seed; "
                                            "an axis with key = \"seed\" sets it instead"))
        elif name in _TOP_LEVEL_SETTINGS:
            out.append((name, value))
        else:
            problems.append((f"{where}{name}", "expected a section table (e.g. [base.scenario])"))
    return out


def _parse_criterion(i: int, text: Any, problems: list[tuple[str, str]]) -> Criterion | None:
    where = f"pass[{i}]"
    if not isinstance(text, str):
        problems.append((where, "expected a string such as \"tracking.rms_cross_track_error_m < 0.02\""))
        return None
    m = _CRITERION.match(text)
    if m is None:
        problems.append((where, f"expected FIELD OP VALUE with OP one of {' '.join(_OPS)}, got {text!r}"))
        return None
    fld, op, raw = m.groups()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip("'\"")
    try:
        kind = field_kind(fld)
    except ValueError as exc:
        problems.append((where, str(exc)))
        return None
    numeric = is_number(value)
    if op not in ("==", "!=") and not numeric:
        problems.append((where, f"{op} needs a number, got {raw!r}"))
    elif kind == "number" and not numeric:
        problems.append((where, f"{fld} is a number; compare it with a number, got {raw!r}"))
    elif kind in ("text", "flag") and numeric:
        problems.append((where, f"{fld} is {'a string' if kind == 'text' else 'true/false'}, not a number"))
    return Criterion(field=fld, op=op, value=value, text=text.strip())


def _get(table: Mapping[str, Any], key: str, kind: type | tuple[type, ...], default: Any,
         problems: list[tuple[str, str]], what: str) -> Any:
    value = table.get(key, default)
    if value is default:
        return value
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        problems.append((key, f"expected {what}, got {value!r}"))
        return default
    if not isinstance(value, kind):
        problems.append((key, f"expected {what}, got {value!r}"))
        return default
    return value


@dataclass(frozen=True, slots=True)
class _Scalar:
    """A key of one value: its type, its default, what it must be, and the check of its range."""

    kind: type | tuple[type, ...]
    default: Any
    what: str
    valid: Callable[[Any], bool]
    message: str  # str.format'ed with the value as ``v``


_SCALARS: dict[str, _Scalar] = {
    "seed": _Scalar(int, 1, "a non-negative integer", lambda v: v >= 0, "must be >= 0, got {v}"),
    "samples": _Scalar(int, 1, "a positive integer", lambda v: v >= 1, "must be >= 1, got {v}"),
    "plant": _Scalar(str, "realistic", "\"realistic\" or \"ideal\"", lambda v: v in ("realistic", "ideal"),
                     "expected \"realistic\" or \"ideal\", got {v!r}"),
    "clock": _Scalar(str, "sim", "\"sim\" or \"wall\"", lambda v: v in ("sim", "wall"),
                     "expected \"sim\" or \"wall\", got {v!r}"),
    "timeout_s": _Scalar((int, float), None, "a number of seconds",
                         lambda v: v is None or (math.isfinite(v) and v > 0), "must be > 0, got {v!r}"),
    "keep_worst": _Scalar(int, 0, "a non-negative integer", lambda v: v >= 0, "must be >= 0, got {v}"),
    "worst": _Scalar(str, "largest", "\"largest\" or \"smallest\"", lambda v: v in ("largest", "smallest"),
                     "expected \"largest\" or \"smallest\", got {v!r}"),
    "min_pass_rate": _Scalar((int, float), None, "a fraction in [0, 1]",
                             lambda v: v is None or 0.0 <= v <= 1.0, "must be in [0, 1], got {v!r}"),
}


def _scalar(table: Mapping[str, Any], key: str, problems: list[tuple[str, str]]) -> Any:
    """The value of a key of :data:`_SCALARS` (its default when absent or of the wrong type), checked."""
    s = _SCALARS[key]
    value = _get(table, key, s.kind, s.default, problems, s.what)
    if not s.valid(value):
        problems.append((key, s.message.format(v=value)))
    return value


def _base(table: Mapping[str, Any], source: Path | None, problems: list[tuple[str, str]]) -> list[tuple[str, Any]]:
    """The ``config`` file's keys, then ``[base]``'s."""
    base: list[tuple[str, Any]] = []
    config_file = _get(table, "config", str, None, problems, "a path to a configuration file")
    if config_file is not None:
        path = (source.parent if source is not None else Path.cwd()) / config_file
        try:
            base += _flatten(tomllib.loads(path.read_text(encoding="utf-8")), f"config ({path}): ", problems)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            problems.append(("config", f"{path}: {exc}"))
    base += _flatten(_get(table, "base", dict, {}, problems, "a table of sections"), "base.", problems)
    return base


def _axes(table: Mapping[str, Any], base_cfg: RunConfig | None, base_over: list[str],
          problems: list[tuple[str, str]]) -> list[Axis]:
    """The axes, each checked against the base; their names unique and none a reserved column."""
    axes: list[Axis] = []
    raw_axes = _get(table, "axes", list, [], problems, "an array of tables ([[axes]])")
    for i, raw in enumerate(raw_axes):
        axis = parse_axis(i, raw, base_cfg, base_over, problems)
        if axis is not None:
            axes.append(axis)
    names = [a.name for a in axes]
    for n in sorted({n for n in names if names.count(n) > 1}):
        problems.append(("axes", f"two axes are called {n!r} (give one a name)"))
    for n in names:
        if n in RESERVED_COLUMNS:
            problems.append(("axes", f"{n!r} is a column of results.csv already; name the axis otherwise"))
    return axes


def _listed_fields(table: Mapping[str, Any], problems: list[tuple[str, str]]) -> list[str]:
    """The ``fields`` listed: report keys, each once."""
    fields: list[str] = []
    for i, f in enumerate(_get(table, "fields", list, [], problems, "a list of report keys")):
        if not isinstance(f, str):
            problems.append((f"fields[{i}]", f"expected a report key, got {f!r}"))
            continue
        try:
            field_kind(f)
        except ValueError as exc:
            problems.append((f"fields[{i}]", str(exc)))
            continue
        if f not in fields:
            fields.append(f)
    return fields


def _worst_by(table: Mapping[str, Any], keep_worst: int, fields: list[str],
              problems: list[tuple[str, str]]) -> str | None:
    """The numeric field ranking the runs (added to ``fields``), which ``keep_worst`` needs."""
    worst_by: str | None = _get(table, "worst_by", str, None, problems, "a report key")
    if worst_by is None:
        if keep_worst > 0:
            problems.append(("worst_by", "keep_worst needs worst_by (the field that ranks the runs)"))
        return None
    try:
        if field_kind(worst_by) not in ("number", "any"):
            problems.append(("worst_by", f"{worst_by} is not a number"))
    except ValueError as exc:
        problems.append(("worst_by", str(exc)))
    if worst_by not in fields:
        fields.append(worst_by)
    return worst_by


def spec_from_table(table: Mapping[str, Any], *, name: str, source: Path | None = None) -> SweepSpec:
    """Validate a parsed spec.

    Parameters
    ----------
    table
        The spec's TOML, parsed.
    name
        The sweep's name when the table gives none.
    source
        The spec file (its directory resolves ``config``).

    Raises
    ------
    SweepSpecError
        Naming every bad key.
    """
    problems: list[tuple[str, str]] = []
    for k in table:
        if k not in _TOP_KEYS:
            problems.append((k, f"unknown key (known: {', '.join(_TOP_KEYS)})"))
    name = _get(table, "name", str, name, problems, "a string")
    seed, samples, plant, clock, timeout = [_scalar(table, k, problems)
                                            for k in ("seed", "samples", "plant", "clock", "timeout_s")]
    base = _base(table, source, problems)
    base_over = [f"{k}={render_value(v)}" for k, v in base]
    base_cfg = check_config(base_over, "base.", problems)
    axes = _axes(table, base_cfg, base_over, problems)
    names = [a.name for a in axes]
    fields = _listed_fields(table, problems)
    criteria = [crit for i, t in enumerate(_get(table, "pass", list, [], problems, "a list of criteria"))
                if (crit := _parse_criterion(i, t, problems)) is not None]
    fields += [crit.field for crit in criteria if crit.field not in fields]
    keep_worst = _scalar(table, "keep_worst", problems)
    worst_by = _worst_by(table, keep_worst, fields, problems)
    worst, min_rate = [_scalar(table, k, problems) for k in ("worst", "min_pass_rate")]
    for f in fields:
        if f in names or f in RESERVED_COLUMNS:
            problems.append(("fields", f"{f!r} is also an axis or a column of results.csv"))
    group_by, baselines = _parse_summary(_get(table, "summary", dict, {}, problems, "a table"), axes, problems)
    if problems:
        raise SweepSpecError(problems)
    return SweepSpec(name=name, seed=seed, samples=samples, plant=plant, clock=clock,
                     timeout_s=None if timeout is None else float(timeout), base=tuple(base), axes=tuple(axes),
                     fields=tuple(fields), criteria=tuple(criteria), keep_worst=keep_worst, worst_by=worst_by,
                     worst=worst, min_pass_rate=None if min_rate is None else float(min_rate),
                     group_by=group_by, baseline=baselines[0] if baselines else None, source=source,
                     baselines=baselines)


def _parse_summary(raw: Mapping[str, Any], axes: list[Axis],
                   problems: list[tuple[str, str]]) -> tuple[tuple[str, ...], tuple[tuple[str, Any], ...]]:
    for k in raw:
        if k not in ("group_by", "baseline"):
            problems.append((f"summary.{k}", "unknown key (known: group_by, baseline)"))
    by_name = {a.name: a for a in axes}
    group_by = raw.get("group_by", [])
    if not isinstance(group_by, list) or not all(isinstance(g, str) for g in group_by):
        problems.append(("summary.group_by", "expected a list of axis names"))
        group_by = []
    for g in group_by:
        if g not in by_name:
            problems.append(("summary.group_by", f"no axis called {g!r} (axes: {', '.join(by_name) or 'none'})"))
        elif not by_name[g].is_grid and by_name[g].kind != "choice":
            problems.append(("summary.group_by", f"{g!r} is drawn from a continuous distribution; "
                                                 "group by grid or choice axes"))
    raw_baseline = raw.get("baseline")
    listed = raw_baseline if isinstance(raw_baseline, list) else [] if raw_baseline is None else [raw_baseline]
    baselines = []
    for i, baseline in enumerate(listed):
        where = "summary.baseline" if isinstance(raw_baseline, Mapping) else f"summary.baseline[{i}]"
        parsed = _parse_baseline(baseline, by_name, group_by, where, problems)
        if parsed is not None:
            baselines.append(parsed)
    return tuple(group_by), tuple(baselines)


def _parse_baseline(baseline: Any, by_name: Mapping[str, Axis], group_by: list[str], where: str,
                    problems: list[tuple[str, str]]) -> tuple[str, Any] | None:
    """One ``{ axis = NAME, value = VALUE }`` of ``[summary] baseline``; ``None`` (and a problem) when bad."""
    if not isinstance(baseline, Mapping) or set(baseline) != {"axis", "value"}:
        problems.append((where, "expected { axis = NAME, value = VALUE } (or a list of them)"))
        return None
    axis = by_name.get(baseline["axis"])
    if axis is None or not axis.is_grid:
        problems.append((f"{where}.axis", f"expected the name of a grid axis, got {baseline['axis']!r}"))
    elif baseline["value"] not in axis.values:
        problems.append((f"{where}.value", f"{baseline['value']!r} is not a value of axis {axis.name!r}"))
    elif axis.name in group_by:
        problems.append((f"{where}.axis", "the baseline's axis cannot also be in group_by"))
    else:
        return str(baseline["axis"]), baseline["value"]
    return None


def load_spec(path: Path) -> SweepSpec:
    """Read and validate a ``SPEC.toml``.

    Raises
    ------
    SweepSpecError
        The file cannot be read, is not TOML, or has bad keys (each named).
    """
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepSpecError([(str(path), "spec file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepSpecError([(str(path), f"cannot be read: {exc}")]) from exc
    except tomllib.TOMLDecodeError as exc:
        raise SweepSpecError([(str(path), f"not valid TOML: {exc}")]) from exc
    return spec_from_table(table, name=path.stem, source=path.resolve())
