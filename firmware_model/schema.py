"""One declaration per configuration key, and the one validation every section shares.

A configuration section is a frozen dataclass deriving from :class:`Section`
whose fields are each declared with :func:`setting`: the annotation is the
type, and the declaration holds the default, the unit, the allowed range or
choices, what ``None`` means where the type allows it, one or two sentences
of meaning, and, for a key that is a MAVLink parameter, its parameter id
(:func:`mavlink`). Everything else is derived from these declarations: the
validation on construction (:func:`violations`, one
:class:`~firmware_model.errors.ParameterError` listing every bad key), the
TOML loader (:mod:`firmware_model.schema_toml`), the defaults ``difftrack
config`` prints, the configuration reference and the MAVLink parameter table
(:mod:`link.mavlink.param_table`).

A rule that involves more than one key (a pair that must be ordered, a key
needed when another has some value) is a :class:`Rule` in the section's
``RULES`` table: the key it names, the requirement in words (shown by the
reference) and the check.

Nothing here does I/O: this package is what would be flashed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from firmware_model.errors import ParameterError

Violations = list[tuple[str, str]]

#: The field-metadata key under which :func:`setting` stores its :class:`Setting`.
SETTING = "difftrack.setting"
#: The field-metadata key under which :func:`section` marks a field holding a whole section.
SECTION = "difftrack.section"


def check(violations: Violations, key: str, ok: bool, message: str) -> None:
    """Append ``(key, message)`` to ``violations`` unless ``ok``."""
    if not ok:
        violations.append((key, message))


def raise_if(violations: Violations) -> None:
    """Raise :class:`ParameterError` when any violation was collected."""
    if violations:
        raise ParameterError(violations)


def finite_positive(x: object) -> bool:
    """True for a finite float/int strictly above zero (bools excluded)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def in_range(x: object, lo: float, hi: float, *, lo_open: bool = False) -> bool:
    """True for a finite float/int in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``), bools excluded."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return False
    return (lo < x if lo_open else lo <= x) and x <= hi


# ---------------------------------------------------------------- declarations

@dataclass(frozen=True, slots=True)
class Mavlink:
    """How a key is published as MAVLink parameter(s): :mod:`link.mavlink.param_table` reads it.

    Attributes
    ----------
    names
        The ``param_id`` of each parameter: one for a scalar key, one per
        element of a tuple key (``key[0]``, ``key[1]``, ...).
    lo, hi
        The range PARAM_SET accepts on the wire, inclusive (the key's own
        range is checked as well, when the change is applied).
    none_value
        The wire value that stands for ``None`` (disabled), if the key can be.
    read_only
        Listed and readable, never set from a ground station.
    """

    names: tuple[str, ...]
    lo: float = -math.inf
    hi: float = math.inf
    none_value: float | None = None
    read_only: bool = False


def mavlink(*names: str, lo: float = -math.inf, hi: float = math.inf, none_value: float | None = None,
            read_only: bool = False) -> Mavlink:
    """The MAVLink side of a key: its parameter id(s) and wire details (see :class:`Mavlink`)."""
    return Mavlink(names, lo, hi, none_value, read_only)


@dataclass(frozen=True, slots=True)
class Setting:
    """Everything a key declares besides its name, type and default (see :func:`setting`)."""

    doc: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[Any, ...] = ()
    none_means: str = ""
    min_items: int = 0
    mavlink: Mavlink | None = None
    details: str = ""


def setting(default: Any = dataclasses.MISSING, *, doc: str, unit: str = "", lo: float | None = None,
            hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
            choices: Iterable[Any] = (), none_means: str = "", min_items: int = 0,
            mavlink: Mavlink | None = None, details: str = "",
            default_factory: Callable[[], Any] | None = None) -> Any:
    """Declare one configuration key: a dataclass field that carries its :class:`Setting`.

    Parameters
    ----------
    default, default_factory
        The default value (``default_factory`` for a mutable one).
    doc
        What the key means, in one or two sentences.
    unit
        The unit of a number (``"m"``, ``"rad/s"``); ``""`` for none.
    lo, hi, lo_open, hi_open
        The allowed range of a number (of each element of a tuple), closed
        unless ``lo_open`` / ``hi_open``; ``None``: unbounded on that side.
    choices
        The allowed values (a string key's, or numbers besides a range).
    none_means
        Where the annotation allows ``None`` (TOML ``"none"``): what it means.
    min_items
        The fewest elements a variable-length tuple may have.
    mavlink
        The key's MAVLink parameter(s), from :func:`mavlink`.
    details
        A longer explanation ``difftrack config --explain`` prints after ``doc``.
    """
    spec = Setting(doc, unit, lo, hi, lo_open, hi_open, tuple(choices), none_means, min_items, mavlink, details)
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata={SETTING: spec})
    return dataclasses.field(default=default, metadata={SETTING: spec})


@dataclass(frozen=True, slots=True)
class Rule:
    """A requirement on one key that reads others too.

    Attributes
    ----------
    key
        The key a violation names.
    text
        The requirement in words (``"must be >= rpp_min_lookahead_m"``), as
        the reference shows it.
    check
        Given the section, the problem (a message naming the value) or ``None``.
    reads
        The other keys it reads: the rule is skipped while any of them (or
        ``key``) already has a violation of its own.
    """

    key: str
    text: str
    check: Callable[[Any], str | None]
    reads: tuple[str, ...] = ()


def rule(key: str, text: str, ok: Callable[[Any], bool], *reads: str) -> Rule:
    """A :class:`Rule` whose violation says ``text`` and the value of ``key``."""
    def check_fn(section: Any) -> str | None:
        return None if ok(section) else f"{text}, got {getattr(section, key)!r}"
    return Rule(key, text, check_fn, reads)


def section(cls: type) -> Any:
    """Declare a field of a whole configuration that holds section ``cls`` (its defaults by default)."""
    return dataclasses.field(default_factory=cls, metadata={SECTION: cls})


class Section:
    """Base of a configuration section: validates every declared key on construction.

    A subclass is a ``@dataclass(frozen=True, slots=True)`` whose fields are
    all declared with :func:`setting`; its ``RULES`` (a ``ClassVar``) hold
    the requirements that read more than one key. A whole configuration is
    one too: its fields are sections (:func:`section`) and top-level keys
    (:func:`setting`).
    """

    __slots__ = ()
    RULES: ClassVar[tuple[Rule, ...]] = ()

    def __post_init__(self) -> None:
        raise_if(violations(self))


# ---------------------------------------------------------------- types

@dataclass(frozen=True, slots=True)
class Shape:
    """One arm of a key's annotation: a scalar type, or a tuple of fixed or variable length."""

    base: type | None = None
    items: tuple[Shape, ...] = ()
    each: Shape | None = None

    @property
    def scalar(self) -> type | None:
        """The scalar type of the value, or of its elements for a tuple of scalars."""
        if self.base is not None:
            return self.base
        elements = (self.each,) if self.each is not None else self.items
        bases = {e.base for e in elements}
        return bases.pop() if len(bases) == 1 else None


def _shape(hint: Any) -> Shape:
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return Shape(each=_shape(args[0]))
        return Shape(items=tuple(_shape(a) for a in args))
    if hint not in (float, int, bool, str):
        raise TypeError(f"unsupported configuration type {hint!r}")  # a programming error
    return Shape(base=hint)


@dataclass(frozen=True, slots=True)
class Key:
    """A declared key of a section class: name, what its annotation allows, its :class:`Setting`."""

    name: str
    hint: Any
    arms: tuple[Shape, ...]
    optional: bool
    setting: Setting

    @property
    def is_tuple(self) -> bool:
        """Whether the value is a list (a tuple in code)."""
        return any(a.base is None for a in self.arms)


def _key(name: str, hint: Any, spec: Setting) -> Key:
    arms = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return Key(name, hint, tuple(_shape(a) for a in arms if a is not type(None)), type(None) in arms, spec)


_KEYS: dict[type, tuple[Key, ...]] = {}
_SECTIONS: dict[type, Mapping[str, type]] = {}


def keys_of(cls: type) -> tuple[Key, ...]:
    """The declared keys of a section class (or the top-level keys of a configuration), in field order.

    Raises
    ------
    TypeError
        For a field declared with neither :func:`setting` nor :func:`section` (a programming error).
    """
    cached = _KEYS.get(cls)
    if cached is not None:
        return cached
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(SETTING)
        if isinstance(spec, Setting):
            out.append(_key(f.name, hints[f.name], spec))
        elif SECTION not in f.metadata:
            raise TypeError(f"{cls.__name__}.{f.name} is declared with neither setting() nor section()")
    keys = _KEYS[cls] = tuple(out)
    return keys


def sections_of(cls: type) -> Mapping[str, type]:
    """The sections of a whole configuration class: field name -> section class, in field order."""
    cached = _SECTIONS.get(cls)
    if cached is None:
        fields = dataclasses.fields(cls)
        cached = _SECTIONS[cls] = types.MappingProxyType({f.name: f.metadata[SECTION]
                                                          for f in fields if SECTION in f.metadata})
    return cached


def is_number(x: object) -> bool:
    """A finite int or float, bools excluded."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an int beyond any float
        return False


_TYPE_OK: dict[type, Callable[[object], bool]] = {
    float: is_number,
    int: lambda x: isinstance(x, int) and not isinstance(x, bool),
    bool: lambda x: isinstance(x, bool),
    str: lambda x: isinstance(x, str),
}


def matches(value: object, shape: Shape) -> bool:
    """Whether ``value`` has the type ``shape`` describes (a list stands for a tuple)."""
    if shape.base is not None:
        return _TYPE_OK[shape.base](value)
    if not isinstance(value, (tuple, list)):
        return False
    if shape.each is not None:
        return all(matches(v, shape.each) for v in value)
    return len(value) == len(shape.items) and all(matches(v, s) for v, s in zip(value, shape.items, strict=True))


# ---------------------------------------------------------------- validation

def _in_bounds(x: float, s: Setting) -> bool:
    above = s.lo is None or (x > s.lo if s.lo_open else x >= s.lo)
    below = s.hi is None or (x < s.hi if s.hi_open else x <= s.hi)
    return above and below


def scalar_ok(value: object, s: Setting) -> bool:
    """Whether a scalar of the right type is one of ``s.choices`` or within ``s``'s range."""
    if any(type(c) is type(value) and c == value for c in s.choices):
        return True
    if is_number(value) and (s.lo is not None or s.hi is not None):
        return _in_bounds(value, s)  # type: ignore[arg-type]
    return not s.choices


def _message(k: Key, value: object) -> str:
    text = allowed_text(k, unit=True)
    if text.startswith("any "):  # "any number" is what the reference says; "must be a number" what an error does
        text = ("an " if text[4] in "aeiou" else "a ") + text[4:]
    return f"must be {text}, got {value!r}"


def value_violations(k: Key, value: Any, key: str) -> Violations:
    """What is wrong with ``value`` for key ``k`` (named ``key`` in the messages)."""
    if value is None:
        return [] if k.optional else [(key, _message(k, value))]
    arm = next((a for a in k.arms if matches(value, a)), None)
    if arm is None or (arm.base is not None and not scalar_ok(value, k.setting)):
        return [(key, _message(k, value))]
    if arm.base is not None:
        return []
    if len(value) < k.setting.min_items:
        return [(key, _message(k, value))]
    text = range_text(k.setting, unit=True)
    return [(f"{key}[{i}]", f"must be {text}, got {v!r}")
            for i, v in enumerate(value) if not isinstance(v, (tuple, list)) and not scalar_ok(v, k.setting)]


def violations(section: Any, only: Collection[str] | None = None) -> Violations:
    """Every violation of ``section``'s declared keys and of its ``RULES``, each naming its key.

    ``only``: the keys to check, the others known valid (a copy of a valid
    section with ``only`` changed: :func:`~firmware_model.schema_toml.replace_checked`);
    every rule is checked still.
    """
    out: Violations = []
    bad: set[str] = set()
    for k in keys_of(type(section)):
        if only is not None and k.name not in only:
            continue
        found = value_violations(k, getattr(section, k.name), k.name)
        if found:
            bad.add(k.name)
            out.extend(found)
    for r in getattr(section, "RULES", ()):
        if r.key in bad or bad.intersection(r.reads):
            continue
        problem = r.check(section)
        if problem is not None:
            out.append((r.key, problem))
    return out


# ---------------------------------------------------------------- words

def number_text(x: float) -> str:
    """A bound as the reference writes it: ``0.001``, ``1e6``, ``-35.363262``."""
    if isinstance(x, int):
        return str(x)
    text = f"{x:g}"
    if float(text) != x:
        text = repr(x)
    return text.replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def range_text(s: Setting, *, unit: bool = False) -> str:
    """``in [lo, hi]``, ``> lo``, ``<= hi``, ``one of ...`` or both; ``""`` when anything goes."""
    lo, hi = s.lo, s.hi
    if lo is not None and hi is not None:
        text = f"in {'(' if s.lo_open else '['}{number_text(lo)}, {number_text(hi)}{')' if s.hi_open else ']'}"
    elif lo is not None:
        text = f"{'>' if s.lo_open else '>='} {number_text(lo)}"
    elif hi is not None:
        text = f"{'<' if s.hi_open else '<='} {number_text(hi)}"
    else:
        text = ""
    if text and unit and s.unit:
        text += f" {s.unit}"
    if s.choices:
        listed = ", ".join(json.dumps(c) for c in s.choices)
        one = listed if len(s.choices) == 1 else f"one of {listed}"
        text = f"{text} or {one}" if text else one
    return text


_NOUNS: dict[type | None, tuple[str, str]] = {float: ("any number", "numbers"), int: ("any integer", "integers"),
                                             bool: ("true or false", "booleans"), str: ("any string", "strings"),
                                             None: ("any list", "lists")}


def _tuple_text(arm: Shape, s: Setting, bounds: str) -> str:
    plural = _NOUNS[arm.scalar][1]
    if arm.each is None:
        head = f"{len(arm.items)} {plural}"
    elif s.min_items == 1:
        head = f"a non-empty list of {plural}"
    elif s.min_items:
        head = f"a list of at least {s.min_items} {plural}"
    else:
        head = f"a list of {plural}"
    return f"{head}, each {bounds}" if bounds else head


def allowed_text(k: Key, *, unit: bool = False) -> str:
    """What key ``k`` allows, in words: range or choices (each element's for a list), and ``"none"``.

    The reference shows it (without the unit, which has a column of its
    own); a violation says ``must be`` it (with the unit).
    """
    s = k.setting
    bounds = range_text(s, unit=unit)
    listed = next((a for a in k.arms if a.base is None), None)
    bases = {a.base for a in k.arms}
    if listed is not None:
        text = _tuple_text(listed, s, bounds)
    elif int in bases and (s.lo is not None or s.hi is not None):
        text = f"an integer {bounds}"
    elif bounds:
        text = bounds
    else:
        text = _NOUNS[k.arms[0].base if k.arms else None][0]
    if k.optional:
        text += ' or "none"' + (f" ({s.none_means})" if s.none_means else "")
    return text


def type_text(hint: Any) -> str:
    """``float``, ``int``, ``bool``, ``string``, ``[float, float]``, ``[int, ...]``, ``... or "none"``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        arms = [type_text(a) for a in args if a is not type(None)] + (['"none"'] if type(None) in args else [])
        return arms[0] if len(arms) == 1 else ", ".join(arms[:-1]) + " or " + arms[-1]
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"[{type_text(args[0])}, ...]"
        return "[" + ", ".join(type_text(a) for a in args) + "]"
    return {float: "float", int: "int", bool: "bool", str: "string"}.get(hint, getattr(hint, "__name__", str(hint)))
