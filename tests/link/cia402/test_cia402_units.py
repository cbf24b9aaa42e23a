"""The CiA 402 boundary's unit conversions: golden vectors by hand, INTEGER32 wrap, round trips."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from link.cia402.units import DriveUnits, PositionUnwrap, UnitError, wrap_int32


def test_one_wheel_revolution_per_second_is_cpr_counts_per_second_at_gear_one() -> None:
    u = DriveUnits(8192, 1.0, 1, "counts_per_s")
    # 2 pi rad/s at the wheel = 1 rev/s at the motor = 8192 increments/s.
    assert u.target_velocity(2 * math.pi) == 8192
    assert u.wheel_radps(8192) == pytest.approx(2 * math.pi)


def test_rpm_through_a_mirrored_gearbox() -> None:
    u = DriveUnits(4096, 10.0, -1, "rpm")
    # 1 rad/s wheel -> -1 * 1 * 10 / (2 pi) = -1.591549 rev/s -> * 60 = -95.49297 rpm -> rounds to -95.
    assert u.target_velocity(1.0) == -95
    # -95 rpm -> -1 * -95 * 2 pi / (60 * 10) = 0.9948377 rad/s.
    assert u.wheel_radps(-95) == pytest.approx(95 * 2 * math.pi / 600)


def test_deci_rpm() -> None:
    u = DriveUnits(1000, 2.0, 1, "deci_rpm")
    # pi rad/s wheel -> 0.5 rev/s wheel -> 1 rev/s motor -> 60 rpm = 600 deci-rpm.
    assert u.target_velocity(math.pi) == 600
    assert u.motor_turns_per_s(600) == pytest.approx(1.0)


def test_position_counts_to_wheel_angle() -> None:
    u = DriveUnits(8192, 4.0, 1)
    # 16384 increments = 2 motor revolutions = 0.5 wheel revolution = pi rad.
    assert u.wheel_rad(16384) == pytest.approx(math.pi)
    assert DriveUnits(8192, 4.0, -1).wheel_rad(16384) == pytest.approx(-math.pi)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_speed_is_refused(bad: float) -> None:
    with pytest.raises(UnitError, match="not finite"):
        DriveUnits(8192, 1.0, 1).target_velocity(bad)


def test_a_speed_beyond_integer32_is_refused() -> None:
    # 1000 rad/s * 1000 / 2 pi * 2^30 increments = 1.7e14: far beyond 2^31 - 1.
    with pytest.raises(UnitError, match="INTEGER32"):
        DriveUnits(2**30, 1000.0, 1).target_velocity(1000.0)


def test_wrap_int32_is_the_drives_counter() -> None:
    assert wrap_int32(2**31) == -(2**31)
    assert wrap_int32(-(2**31) - 1) == 2**31 - 1
    assert wrap_int32(123) == 123
    assert DriveUnits(8192, 1.0, 1).counts_of_turns(2**31 / 8192 + 1 / 8192) == -(2**31) + 1


def test_unwrap_follows_the_counter_across_its_wrap_both_ways() -> None:
    u = PositionUnwrap()
    assert u.update(2**31 - 10) == 2**31 - 10
    # -2^31 + 5 is 15 increments further on (the short way round).
    assert u.update(-(2**31) + 5) == 2**31 + 5
    assert u.update(2**31 - 1) == 2**31 - 1  # 6 back
    u.reset()
    assert u.update(7) == 7  # a new count (the drive rebooted)


@given(st.floats(min_value=-50.0, max_value=50.0), st.sampled_from(["counts_per_s", "rpm", "deci_rpm"]),
       st.floats(min_value=0.1, max_value=100.0), st.sampled_from([1, -1]))
def test_speed_round_trip_is_within_half_a_drive_unit(w: float, unit: str, gear: float, d: int) -> None:
    u = DriveUnits(8192, gear, d, unit)
    back = u.wheel_radps(u.target_velocity(w))
    one_unit = u.wheel_radps(1) * d  # rad/s of one drive unit (positive)
    assert abs(back - w) <= 0.5 * one_unit + 1e-12
