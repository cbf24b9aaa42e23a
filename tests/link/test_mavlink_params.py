"""The MAVLink parameter table: specs, wire encoding, validation, stability."""

from __future__ import annotations

import dataclasses
import math
import struct

import pytest
from gcs_rig import calls_in
from hypothesis import given
from hypothesis import strategies as st
from mavproxy_util import default_sections

from firmware_model.controller_config import ControllerConfig
from firmware_model.errors import ParameterError
from firmware_model.schema import keys_of
from link.mavlink.param_table import (
    DEFAULT_SPECS,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParameterTable,
    ParamSpec,
    SectionStore,
    read_key,
    shortest_float32,
    updated_sections,
)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_default_specs_names_fit_mavlink_and_are_unique() -> None:
    names = [s.name for s in DEFAULT_SPECS]
    assert len(set(names)) == len(names)
    assert all(len(n) <= 16 for n in names)


def test_default_table_reads_every_key_from_default_sections() -> None:
    table = ParameterTable.from_sections(default_sections())
    assert len(table) == len(DEFAULT_SPECS)
    # CTL_POLE_F1A is controller.poles_full_1[0]
    index = table.index_of("CTL_POLE_F1A")
    assert index is not None
    assert table.wire_value(index) == default_sections()["controller"].poles_full_1[0]


def test_default_table_indices_are_the_spec_order() -> None:
    table = ParameterTable.from_sections(default_sections())
    assert [table.index_of(s.name) for s in DEFAULT_SPECS] == list(range(len(DEFAULT_SPECS)))


def test_from_sections_missing_section_names_the_key() -> None:
    sections = default_sections()
    del sections["failsafe"]
    with pytest.raises(ParameterError) as err:
        ParameterTable.from_sections(sections)
    assert any(k == "failsafe.gcs_timeout_s" for k, _ in err.value.violations)


def test_none_value_encodes_disabled_timeout_as_zero() -> None:
    sections = default_sections()
    table = ParameterTable.from_sections(sections)
    # failsafe.battery_low_v defaults to None (off); its none_value is 0
    assert table.wire_value(table.index_of("FS_BATT_LOW_V")) == 0.0


def test_choice_encodes_failsafe_action_as_index() -> None:
    table = ParameterTable.from_sections(default_sections())
    spec = DEFAULT_SPECS[table.index_of("FS_ACTION")]
    assert spec.wire_type == MAV_PARAM_TYPE_INT32
    # "hold" is choices[0]
    assert table.wire_value(table.index_of("FS_ACTION")) == 0.0


def test_set_float_in_range_calls_apply_and_stores() -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    second = store.sections["controller"].poles_full_1[1]
    index, reason = table.set("CTL_POLE_F1A", 0.5, store.apply)
    assert reason is None and table.wire_value(index) == 0.5
    assert store.sections["controller"].poles_full_1 == (0.5, second)


def test_set_float32_noise_reaches_config_as_the_decimal_typed() -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    table.set("CTL_EPS", _f32(0.03), store.apply)  # what PARAM_SET carries for "0.03"
    assert store.sections["controller"].switch_epsilon == 0.03


@pytest.mark.parametrize(("name", "wire", "why"), [
    ("CTL_EPS", 1.5, "out of range"),
    ("CTL_EPS", math.nan, "not a finite"),
    ("CTL_EPS", math.inf, "not a finite"),
    ("FS_OVERRUNS", 2.5, "whole number"),
    ("FS_FAULT_CHK", 2.0, "0 or 1"),
    ("FS_ACTION", 3.0, "out of range"),
    ("CTL_PERIOD", 0.1, "read-only"),
])
def test_set_refused_keeps_old_value_and_says_why(name: str, wire: float, why: str) -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    index = table.index_of(name)
    before = table.wire_value(index)
    got_index, reason = table.set(name, wire, store.apply)
    assert got_index == index and reason is not None and why in reason
    assert table.wire_value(index) == before
    assert store.generation == 0


def test_set_unknown_name_has_no_index() -> None:
    table = ParameterTable.from_sections(default_sections())
    assert table.set("NO_SUCH", 1.0, None) == (None, "unknown parameter")


def test_set_refused_by_config_validation_keeps_old_value() -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    before = store.sections["controller"].poles_full_2
    # 1.0 passes the table's range [0, 1] but the poles must lie strictly inside (0, 1)
    index, reason = table.set("CTL_POLE_F2B", 1.0, store.apply)
    assert reason is not None and table.wire_value(index) == before[1]
    assert store.sections["controller"].poles_full_2 == before


def test_set_validator_exception_is_a_refusal_not_a_crash() -> None:
    def broken(updates: object) -> str | None:
        raise RuntimeError("boom")

    table = ParameterTable.from_sections(default_sections())
    before = table.wire_value(table.index_of("CTL_EPS"))
    index, reason = table.set("CTL_EPS", before / 2, broken)
    assert reason is not None and "boom" in reason and table.wire_value(index) == before


def test_set_none_value_disables_in_config() -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    assert table.set("FS_GUIDED_TMO", 0.0, store.apply)[1] is None
    assert store.sections["failsafe"].guided_timeout_s is None


def test_set_int_param_accepts_float_carrying_whole_number() -> None:
    store = SectionStore(default_sections())
    table = ParameterTable.from_sections(store.sections)
    # MAVProxy sends every PARAM_SET as REAL32, integers included
    assert table.set("FS_OVERRUNS", 7.0, store.apply)[1] is None
    assert store.sections["failsafe"].max_consecutive_overruns == 7


def test_updated_sections_rebuilds_tuple_element_and_validates() -> None:
    sections = default_sections()
    first, second, _ = sections["controller"].poles_comp_2
    new = updated_sections(sections, {"controller.poles_comp_2[2]": 0.5})
    assert new["controller"].poles_comp_2 == (first, second, 0.5)
    assert new["robot"] is sections["robot"]
    with pytest.raises(ParameterError):
        updated_sections(sections, {"controller.poles_comp_2[2]": 0.0})


def _by_constructor(sections: dict[str, object], key: str, value: object) -> object:
    """The section ``key`` belongs to with ``value`` built by its constructor, or its violations."""
    section, rest = key.split(".")
    name, _, index = rest.partition("[")
    old = sections[section]
    if index:
        elements = list(getattr(old, name))
        elements[int(index[:-1])] = value
        value = tuple(elements)
    try:
        return dataclasses.replace(old, **{name: value})  # type: ignore[call-overload]
    except ParameterError as exc:
        return tuple((f"{section}.{k}", message) for k, message in exc.violations)


@pytest.mark.parametrize("spec", DEFAULT_SPECS, ids=lambda s: s.name)
def test_updated_sections_takes_or_refuses_each_parameter_as_the_sections_constructor_does(spec: ParamSpec) -> None:
    # Only the changed key and the section's rules are checked (the rest were valid): the same section,
    # or the same refusal, as building it again whole. Values around and beyond the wire range.
    sections = default_sections()
    for value in (spec.minimum, spec.maximum, 0.0, -1.0, 0.5, 1e9, None):  # (floats, as the table decodes them)
        if isinstance(value, float) and not math.isfinite(value):
            continue
        try:
            got: object = updated_sections(sections, {spec.key: value})[spec.key.split(".")[0]]
        except ParameterError as exc:
            got = exc.violations
        assert got == _by_constructor(sections, spec.key, value), (spec.name, value)


@pytest.mark.timeout(60)  # a count that never returns fails here, not after the suite's 10 minutes
def test_one_parameter_set_checks_its_key_and_the_rules_not_the_whole_section() -> None:
    # Function calls, a cost measure free of the clock. Copying the section is about 3 calls a field
    # (fields(), getattr, setattr); decoding the key, checking it and the two rules of [controller] a few
    # dozen. Validating every key again, as before, was about 24 calls a key (1,116 for [controller]).
    store = SectionStore(default_sections())
    n_keys = len(keys_of(ControllerConfig))
    assert calls_in(lambda: store.apply({"controller.switch_epsilon": 0.11})) < 4 * n_keys + 60
    assert store.sections["controller"].switch_epsilon == 0.11


def test_read_key_unknown_element_raises() -> None:
    with pytest.raises(ParameterError):
        read_key(default_sections(), "controller.poles_full_1[5]")


def test_paramspec_rejects_long_or_lowercase_names() -> None:
    with pytest.raises(ValueError):
        ParamSpec("A" * 17, "controller.period_s")
    with pytest.raises(ValueError):
        ParamSpec("ctl", "controller.period_s")


def test_float_spec_wire_type_is_real32() -> None:
    assert ParamSpec("X", "controller.period_s").wire_type == MAV_PARAM_TYPE_REAL32


@given(st.floats(min_value=-1e30, max_value=1e30, allow_nan=False))
def test_shortest_float32_has_the_same_float32(x: float) -> None:
    f = _f32(x)
    assert _f32(shortest_float32(f)) == f


#: The table as it was written by hand before it was derived from the declarations: what ground
#: stations know (name, key, kind, wire range, none value, read-only), index by index.
def _poles(name: str, key: str, letters: str) -> list[tuple]:
    return [(f"{name}{c}", f"{key}[{i}]", "float", 0.0, 1.0, None, False) for i, c in enumerate(letters)]


_WIRE_CONTRACT = [
    ("CTL_PERIOD", "controller.period_s", "float", -math.inf, math.inf, None, True),
    *_poles("CTL_POLE_F1", "controller.poles_full_1", "AB"),
    *_poles("CTL_POLE_F2", "controller.poles_full_2", "ABC"),
    ("CTL_POLE_C1", "controller.pole_comp_1", "float", 0.0, 1.0, None, False),
    *_poles("CTL_POLE_C2", "controller.poles_comp_2", "ABC"),
    ("CTL_EPS", "controller.switch_epsilon", "float", 0.0, 1.0, None, False),
    ("RBT_WHL_RAD", "robot.wheel_radius_m", "float", -math.inf, math.inf, None, True),
    ("RBT_TRACK", "robot.track_width_m", "float", -math.inf, math.inf, None, True),
    ("RBT_SPD_MAX", "robot.max_wheel_speed_radps", "float", 0.1, 1000.0, 0.0, False),
    ("RBT_ACC_MAX", "robot.max_wheel_accel_radps2", "float", 0.1, 10000.0, 0.0, False),
    ("FS_ENC_TMO", "failsafe.encoder_timeout_s", "float", 0.001, 10.0, 0.0, False),
    ("FS_HB_TMO", "failsafe.heartbeat_timeout_s", "float", 0.01, 10.0, 0.0, False),
    ("FS_FAULT_CHK", "failsafe.drive_fault_check", "bool", -math.inf, math.inf, None, False),
    ("FS_OVERRUNS", "failsafe.max_consecutive_overruns", "int", 0, 1000, -1.0, False),
    ("FS_BATT_LOW_V", "failsafe.battery_low_v", "float", 0.1, 100.0, 0.0, False),
    ("FS_GCS_ENABLE", "failsafe.gcs_required", "bool", -math.inf, math.inf, None, False),
    ("FS_GCS_TMO", "failsafe.gcs_timeout_s", "float", 0.5, 120.0, None, False),
    ("FS_GUIDED_TMO", "failsafe.guided_timeout_s", "float", 0.05, 60.0, 0.0, False),
    ("FS_ACTION", "failsafe.failsafe_action", "choice", -math.inf, math.inf, None, False),
    ("FS_ARM_TMO", "failsafe.arming_timeout_s", "float", 0.05, 10.0, None, False),
    ("FS_CMD_RETRY", "failsafe.command_retry_s", "float", 0.01, 5.0, None, False),
    # Issue 26, appended (every index before stays): the external pose's triggers.
    ("FS_POSE_TMO", "failsafe.pose_timeout_s", "float", 0.05, 60.0, 0.0, False),
    ("FS_POSE_REJ_TMO", "failsafe.pose_rejected_timeout_s", "float", 0.05, 60.0, 0.0, False),
    ("FS_POSE_ACTION", "failsafe.pose_action", "choice", -math.inf, math.inf, None, False),
]


def test_the_table_derived_from_the_declarations_is_the_wire_contract_index_by_index() -> None:
    got = [(s.name, s.key, s.kind, s.minimum, s.maximum, s.none_value, s.read_only) for s in DEFAULT_SPECS]
    assert got == _WIRE_CONTRACT
    (action,) = (s for s in DEFAULT_SPECS if s.name == "FS_ACTION")
    assert action.choices == ("hold", "disarm", "estop")
