"""A TOML table to a section: the values converted by the declared types, unknown keys refused.

:func:`section_from_mapping` turns a parsed TOML table into a section
(:class:`firmware_model.schema.Section`): ``"none"`` becomes ``None`` where
the type allows it, integers become floats where the key is a number, lists
become tuples; every unknown key and every bad value is reported at once, in
one :class:`~firmware_model.errors.ParameterError` naming the full key
(``drives.gear_ratio``), an unknown key with the nearest known one
(:func:`unknown`). Reading files is not done here (this package does no
I/O): see :mod:`link.runtime.runtime_config`.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

from firmware_model.errors import ParameterError
from firmware_model.schema import Key, Section, Shape, Violations, keys_of, matches, raise_if, violations

T = TypeVar("T")


def nearest(name: str, known: Iterable[str]) -> str | None:
    """The one of ``known`` nearest to ``name`` (:mod:`difflib`'s ratio at least 0.6), if any."""
    near = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return near[0] if near else None


def unknown(name: str, known: Iterable[str], what: str = "key") -> str:
    """The message for an unknown ``name``: the nearest of ``known`` if one is near, else all of them."""
    candidates = sorted(known)
    near = nearest(name, candidates)
    if near is not None:
        return f"unknown {what}; did you mean {near}?"
    return f"unknown {what} (known: {', '.join(candidates)})"


def _coerce(value: Any, shape: Shape) -> Any:
    """``value`` in ``shape``'s Python form where it fits (int -> float, list -> tuple), else unchanged."""
    if shape.base is float and isinstance(value, int) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:  # beyond any float: left for the validation to refuse
            return value
    if shape.base is None and isinstance(value, (list, tuple)):
        if shape.each is not None:
            return tuple(_coerce(v, shape.each) for v in value)
        if len(value) == len(shape.items):
            return tuple(_coerce(v, s) for v, s in zip(value, shape.items, strict=True))
        return tuple(value)
    return value


def from_toml(k: Key, value: Any) -> Any:
    """A TOML value as key ``k``'s Python value (``"none"`` -> ``None`` where allowed); validation is the section's."""
    if k.optional and isinstance(value, str) and value == "none":
        return None  # TOML has no null: the string "none" disables
    for arm in k.arms:
        converted = _coerce(value, arm)
        if matches(converted, arm):
            return converted
    return _coerce(value, k.arms[0]) if k.arms else value


def section_from_mapping(cls: type[T], mapping: Mapping[str, Any], section: str) -> T:
    """Build the section ``cls`` from a TOML table.

    Parameters
    ----------
    cls
        A section class (its fields declared with :func:`~firmware_model.schema.setting`).
    mapping
        The table; keys absent here take the declared defaults.
    section
        The table's name, prefixed to every key in the messages.

    Raises
    ------
    ParameterError
        Listing every unknown key, badly typed value and range violation.
    """
    if not isinstance(mapping, Mapping):
        raise ParameterError([(section, f"expected a table, got {mapping!r}")])
    keys = {k.name: k for k in keys_of(cls)}
    violations: Violations = []
    kwargs: dict[str, Any] = {}
    for name, value in mapping.items():
        k = keys.get(name)
        if k is None:
            violations.append((f"{section}.{name}", unknown(f"{section}.{name}", (f"{section}.{n}" for n in keys))))
            continue
        kwargs[name] = from_toml(k, value)
    raise_if(violations)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ParameterError((key if key.startswith(section + ".") else f"{section}.{key}", message)
                             for key, message in exc.violations) from None


def replace_checked(obj: T, section: str, changes: Mapping[str, Any]) -> T:
    """A copy of section ``obj`` with ``changes`` (TOML values) applied and validated.

    Only the changed values are converted and checked, with every rule of the
    section (``RULES``): the others are ``obj``'s, checked when it was built,
    so the copy is exactly what the constructor would give, or the same
    :class:`~firmware_model.errors.ParameterError`. A ground station's
    PARAM_SET is one call, inside a control cycle: validating the whole
    ``[controller]`` again cost 0.35 ms a set, 130 overruns at T = 10 ms
    under a flood of 500 sets a second. A section whose class adds checks of
    its own (a ``__post_init__`` other than :class:`~firmware_model.schema.Section`'s)
    is built by its constructor.
    """
    keys = {k.name: k for k in keys_of(type(obj))}
    unknown_names = [name for name in changes if name not in keys]
    if unknown_names:
        return section_from_mapping(type(obj), changes, section)  # (raises, naming each)
    values = {name: from_toml(keys[name], value) for name, value in changes.items()}
    try:
        if getattr(type(obj), "__post_init__", None) is not Section.__post_init__:
            return dataclasses.replace(obj, **values)  # type: ignore[type-var]
        new = _copy_with(obj, values)
        raise_if(violations(new, only=values))
        return new
    except ParameterError as exc:
        raise ParameterError((key if key.startswith(section + ".") else f"{section}.{key}", message)
                             for key, message in exc.violations) from None


def _copy_with(obj: T, values: Mapping[str, Any]) -> T:
    """A copy of the frozen dataclass ``obj`` with ``values``, its constructor not run (no validation)."""
    cls = type(obj)
    new = object.__new__(cls)
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        object.__setattr__(new, f.name, values[f.name] if f.name in values else getattr(obj, f.name))
    return new
