"""Report fields: dotted paths into :class:`~link.runtime.report.RunReport`, checked against its type.

A sweep collects values such as ``tracking.rms_cross_track_error_m`` or
``status.outcome`` from each run's report. The path is checked against the
``TypedDict`` declarations when the spec is read (a misspelt field is an
error before anything runs), and read from the report after each run.
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from typing import Any, Union, get_args, get_origin, get_type_hints, is_typeddict

from link.runtime.report import RunReport

__all__ = ["FieldKind", "field_kind", "format_value", "parse_cell", "read_field"]

#: What a field holds, for the CSV and the summary: ``"number"`` (int or float), ``"text"``, ``"flag"`` (bool).
FieldKind = str


def _unwrap(tp: Any) -> Any:
    """``X | None`` -> ``X`` (a union of several non-None types is returned as it is)."""
    origin = get_origin(tp)
    if origin is Union or origin is types.UnionType:
        rest = [a for a in get_args(tp) if a is not type(None)]
        return rest[0] if len(rest) == 1 else tp
    return tp


def _leaf_kind(tp: Any, path: str) -> FieldKind:
    if tp is bool:
        return "flag"
    if tp in (int, float):
        return "number"
    if tp is str:
        return "text"
    if tp is Any:
        return "any"
    if is_typeddict(tp) or get_origin(tp) in (dict, Mapping):
        raise ValueError(f"{path} is a section of the report, not a value (name one of its keys)")
    if get_origin(tp) is list:
        raise ValueError(f"{path} is a list in the report, not a value")
    raise ValueError(f"{path} has a type the sweep cannot collect ({tp!r})")


def field_kind(path: str) -> FieldKind:
    """The kind of value at ``path`` in a run's report.

    Parameters
    ----------
    path
        Dotted keys, e.g. ``tracking.rms_cross_track_error_m``. Below a
        section declared as a free dictionary (``emulator``, ``faulty_bus``)
        any key is accepted, its kind ``"any"``.

    Returns
    -------
    str
        ``"number"``, ``"text"``, ``"flag"`` or ``"any"``.

    Raises
    ------
    ValueError
        The path names no key of the report, or a section rather than a value.
    """
    parts = path.split(".")
    if not path or any(not p for p in parts):
        raise ValueError(f"{path!r} is not a dotted report key (e.g. tracking.rms_cross_track_error_m)")
    tp: Any = RunReport
    for i, part in enumerate(parts):
        tp = _unwrap(tp)
        here = ".".join(parts[:i])
        if is_typeddict(tp):
            hints = get_type_hints(tp)
            if part not in hints:
                where = f"in {here}" if here else "at the top of report.json"
                raise ValueError(f"{path}: no key {part!r} {where} (known: {', '.join(hints)})")
            tp = hints[part]
        elif tp is Any or get_origin(tp) in (dict, Mapping):
            return "any"
        else:
            raise ValueError(f"{path}: {here} is a value, it has no key {part!r}")
    return _leaf_kind(_unwrap(tp), path)


def read_field(report: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` in a report, or ``None`` where the report has none (e.g. no tracking)."""
    value: Any = report
    for part in path.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return None
        value = value[part]
    if isinstance(value, (Mapping, list)):
        return None
    return value


def format_value(value: Any) -> str:
    """A value as one CSV cell: floats exact (``repr``), booleans ``true``/``false``, ``None`` empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else repr(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def parse_cell(text: str, kind: FieldKind) -> Any:
    """A CSV cell back as a value of ``kind`` (see :func:`format_value`); empty is ``None``."""
    if text == "":
        return None
    if kind == "number":
        return float(text)
    if kind == "flag":
        return text == "true"
    if kind == "any":
        try:
            return float(text)
        except ValueError:
            return text
    return text

