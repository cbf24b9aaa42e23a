"""The one validation every section shares: types, ranges, choices, "none", elements, rules, TOML values."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import pytest

from firmware_model.errors import ParameterError
from firmware_model.schema import Rule, Section, keys_of, number_text, rule, setting
from firmware_model.schema_toml import from_toml, replace_checked, section_from_mapping


@dataclass(frozen=True, slots=True)
class _Probe(Section):
    """A section with one key of each kind the schema knows."""

    gain: float = setting(0.5, lo=0.0, hi=1.0, lo_open=True, doc="A gain in (0, 1].")
    count: int = setting(3, lo=1, hi=10, doc="A count.")
    limit_s: float | None = setting(1.0, unit="s", lo=0.0, lo_open=True, none_means="no limit", doc="A limit.")
    mode: str = setting("a", choices=("a", "b"), doc="A mode.")
    sign: int = setting(1, choices=(1, -1), doc="A sign.")
    on: bool = setting(True, doc="A switch.")
    pair: tuple[float, float] = setting((0.2, 0.4), lo=0.0, hi=1.0, doc="A pair.")
    ids: tuple[int, ...] | None = setting(None, lo=0, min_items=1, none_means="none at all", doc="Some ids.")
    delay: float | str | None = setting(None, lo=0.0, choices=("auto",), none_means="off", doc="A delay.")
    low: float = setting(0.1, doc="The low end.")
    high: float = setting(0.9, doc="The high end.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("high", "must be above low", lambda c: c.high > c.low, "low"),
    )


def _keys(**values: object) -> list[str]:
    with pytest.raises(ParameterError) as info:
        _Probe(**values)  # type: ignore[arg-type]
    return [k for k, _ in info.value.violations]


def test_the_defaults_are_valid_and_every_field_is_a_declared_key() -> None:
    assert _Probe().gain == 0.5
    assert [k.name for k in keys_of(_Probe)] == [f.name for f in dataclasses.fields(_Probe)]


@pytest.mark.parametrize("name, value", [
    ("gain", 0.0), ("gain", 1.5), ("gain", math.nan), ("gain", "x"), ("gain", True), ("gain", None),
    ("count", 0), ("count", 2.0), ("count", True), ("limit_s", 0.0), ("limit_s", math.inf),
    ("mode", "c"), ("mode", 1), ("sign", 0), ("sign", True), ("on", 1), ("pair", (0.5,)), ("pair", "ab"),
    ("ids", ()), ("delay", -1.0), ("delay", "soon"), ("low", 10**400),
])
def test_a_bad_value_is_refused_naming_its_key(name: str, value: object) -> None:
    assert _keys(**{name: value}) == [name]


def test_an_element_out_of_range_is_named_by_its_index() -> None:
    assert _keys(pair=(0.5, 2.0)) == ["pair[1]"]
    assert _keys(ids=(1, -1, 2)) == ["ids[1]"]


@pytest.mark.parametrize("name, value", [
    ("gain", 1), ("gain", 1.0), ("limit_s", None), ("delay", "auto"), ("delay", 0.0), ("delay", None),
    ("ids", (0, 3)), ("pair", [0.0, 1.0]), ("sign", -1),
])
def test_a_value_in_range_or_a_choice_or_none_where_allowed_is_taken(name: str, value: object) -> None:
    assert getattr(_Probe(**{name: value}), name) == value  # type: ignore[arg-type]


def test_every_violation_is_listed_at_once_and_says_what_is_allowed() -> None:
    with pytest.raises(ParameterError) as info:
        _Probe(gain=2.0, limit_s=-1.0, mode="z")
    assert info.value.violations == (
        ("gain", "must be in (0, 1], got 2.0"),
        ("limit_s", 'must be > 0 s or "none" (no limit), got -1.0'),
        ("mode", 'must be one of "a", "b", got \'z\''),
    )


def test_a_rule_runs_only_when_the_keys_it_reads_are_valid_themselves() -> None:
    assert _keys(low=0.5, high=0.4) == ["high"]
    assert _keys(low="x", high=0.0) == ["low"]  # the rule would compare a string: skipped


def test_a_field_declared_without_setting_is_a_programming_error() -> None:
    @dataclass(frozen=True)
    class Bare:
        x: float = 1.0

    with pytest.raises(TypeError, match="Bare.x"):
        keys_of(Bare)


@pytest.mark.parametrize("name, toml, python", [
    ("gain", 1, 1.0), ("limit_s", "none", None), ("pair", [0, 1], (0.0, 1.0)), ("ids", [1, 2], (1, 2)),
    ("delay", 2, 2.0), ("delay", "auto", "auto"), ("mode", "none", "none"),  # mode cannot be none: kept, refused
])
def test_toml_values_take_the_declared_python_types(name: str, toml: object, python: object) -> None:
    (key,) = (k for k in keys_of(_Probe) if k.name == name)
    converted = from_toml(key, toml)
    assert converted == python and type(converted) is type(python)


def test_a_table_is_built_naming_keys_with_their_section_and_suggesting_the_nearest() -> None:
    assert section_from_mapping(_Probe, {"gain": 1, "ids": [4]}, "probe").ids == (4,)
    with pytest.raises(ParameterError) as info:
        section_from_mapping(_Probe, {"gian": 0.5, "count": 0}, "probe")
    assert info.value.violations == (("probe.gian", "unknown key; did you mean probe.gain?"),)
    with pytest.raises(ParameterError) as info:
        section_from_mapping(_Probe, {"count": 0}, "probe")
    assert [k for k, _ in info.value.violations] == ["probe.count"]


def test_replace_checked_validates_the_copy() -> None:
    assert replace_checked(_Probe(), "probe", {"gain": 0.25}).gain == 0.25
    with pytest.raises(ParameterError):
        replace_checked(_Probe(), "probe", {"gain": 0.0})


def _constructed(changes: dict[str, object]) -> _Probe | tuple[tuple[str, str], ...]:
    """What the constructor makes of the defaults with ``changes``: the section, or its violations."""
    try:
        return dataclasses.replace(_Probe(), **changes)  # type: ignore[arg-type]
    except ParameterError as exc:
        return tuple((f"probe.{key}", message) for key, message in exc.violations)


@pytest.mark.parametrize("changes", [
    {"gain": 0.25}, {"gain": 0.0}, {"pair": (0.1, 2.0)}, {"ids": (1, -1)}, {"limit_s": None},
    {"high": 0.05}, {"low": 0.95, "high": 0.05}, {"low": "x"}, {"gain": 2.0, "high": 0.0, "count": 0},
    {"mode": "b", "sign": -1, "on": False, "delay": "auto"},
])
def test_replace_checked_checks_only_what_changed_and_finds_what_the_constructor_finds(
        changes: dict[str, object]) -> None:
    # The defaults are valid, so only the changed keys and the rules can be wrong: the copy (or its
    # refusal, every violation named with the section) is the constructor's. (Python values, which the
    # TOML conversion keeps as they are.)
    try:
        got: object = replace_checked(_Probe(), "probe", changes)
    except ParameterError as exc:
        got = exc.violations
    assert got == _constructed(changes)


@pytest.mark.parametrize("x, text", [(0.001, "0.001"), (1e6, "1e6"), (1e-5, "1e-5"), (10, "10"),
                                     (-35.363262, "-35.363262"), (2**63 - 1, "9223372036854775807")])
def test_bounds_are_written_short_and_exact(x: float, text: str) -> None:
    assert number_text(x) == text
