"""Tests of the CSV pose format (firmware_model/pose_csv.py)."""

from __future__ import annotations

import math

import pytest

from firmware_model.errors import ParameterError
from firmware_model.pose_csv import MAX_ABS_VALUE, MAX_PATH_POINTS, MAX_POSE_ROWS, parse_pose_csv


def test_csv_parser_formats() -> None:
    # No header, three columns: rows are steps. Headings wrap at +-pi and are
    # unwrapped: 3.1 then -3.1 is a step of 2 pi - 6.2 = +0.0832.
    table = parse_pose_csv("0,0,3.1\n\n# comment\n0.1,0,-3.1\n")
    assert table.t_s is None
    assert table.theta_rad == (3.1, pytest.approx(2 * math.pi - 3.1, abs=1e-15))
    # Header with aliases in another order.
    table = parse_pose_csv("x1_m, theta_rad, t_s, x2_m\n1,0,0,2\n3,0,5,4\n")
    assert (table.t_s, table.x_m, table.y_m) == ((0.0, 5.0), (1.0, 3.0), (2.0, 4.0))
    # No header, four columns: t, x, y, theta.
    assert parse_pose_csv("0,1,2,3\n1,1,2,3\n").t_s == (0.0, 1.0)


@pytest.mark.parametrize("text, fragment", [
    ("0,0,0\n1,1\n", "line 2: expected 3 fields, got 2"),
    ("0,0\n1,1,0\n", "line 2: expected 2 fields, got 3"),
    ("0\n1\n", "line 1: expected 2, 3 or 4 fields, got 1"),
    ("t,x,y\n0,0,0\n1,1,0\n", "line 1: header needs x, y"),
    ("t,x,y,theta\n0,0,0,0\n0,1,0,0\n", "increase strictly"),
    ("0,0,0\n", "at least two"),
    ("x,y,speed\n0,0,0\n1,0,0\n", "line 1: unknown column"),
    ("0,0,0\n1,nan,0\n", "line 2: values must be finite"),
    ("0,0,0\n1,abc,0\n", "line 2: not a number"),
])
def test_csv_parser_errors_name_key_and_line(text: str, fragment: str) -> None:
    with pytest.raises(ParameterError) as info:
        parse_pose_csv(text)
    key, message = info.value.violations[0]
    assert key == "scenario.csv_path" and fragment in message


@pytest.mark.parametrize("text, line", [("0,0,0,0\n1,1,0,0\n2,2,0\n", 3),   # 4 then 3 fields: once an IndexError
                                        ("0,0,0\n1,0,0\n2,0,0,0\n", 3)])    # 3 then 4: once silently misread
def test_csv_rows_without_header_must_all_have_the_first_rows_width(text: str, line: int) -> None:
    with pytest.raises(ParameterError) as info:
        parse_pose_csv(text)
    assert f"line {line}: expected" in info.value.violations[0][1]


# --- bounded: a file too large is refused at the first row over the bound -------------


@pytest.mark.parametrize("value", ["1e300", "-1e300", "1.5e6"])
def test_a_value_beyond_a_million_is_refused_naming_the_line_and_the_bound(value: str) -> None:
    # 1e300 is finite, so it was accepted; its square is not (a spline's chord lengths, headings).
    with pytest.raises(ParameterError) as info:
        parse_pose_csv(f"0,0\n1,{value}\n")
    key, message = info.value.violations[0]
    assert key == "scenario.csv_path"
    assert message.startswith("line 2: ") and f"{float(value):g}" in message and f"{MAX_ABS_VALUE:g}" in message


def test_values_up_to_a_million_are_taken() -> None:
    assert parse_pose_csv(f"0,0\n{MAX_ABS_VALUE:g},-{MAX_ABS_VALUE:g}\n").x_m == (0.0, MAX_ABS_VALUE)


def test_a_path_one_point_over_the_bound_is_refused_at_that_line() -> None:
    # A header, then MAX_PATH_POINTS points: taken; one more (line MAX_PATH_POINTS + 2) is refused.
    rows = "".join(f"{i},0\n" for i in range(MAX_PATH_POINTS))
    assert len(parse_pose_csv("x,y\n" + rows).x_m) == MAX_PATH_POINTS
    with pytest.raises(ParameterError) as info:
        parse_pose_csv("x,y\n" + rows + "1e5,0\n" + "junk that is never read\n" * 3)
    message = info.value.violations[0][1]
    assert message.startswith(f"line {MAX_PATH_POINTS + 2}: more than the {MAX_PATH_POINTS} path points")


def test_timed_poses_have_their_own_larger_bound() -> None:
    # Times make no spline: up to MAX_POSE_ROWS rows (as many as a reference has steps), here without a header.
    rows = "".join(f"{i},{i},0,0\n" for i in range(MAX_POSE_ROWS))
    assert len(parse_pose_csv(rows).x_m) == MAX_POSE_ROWS > MAX_PATH_POINTS
    with pytest.raises(ParameterError) as info:
        parse_pose_csv(rows + f"{MAX_POSE_ROWS},0,0,0\n")
    assert info.value.violations[0][1].startswith(f"line {MAX_POSE_ROWS + 1}: more than the {MAX_POSE_ROWS} rows")


@pytest.mark.parametrize("text", ["0,0\r\n1,0\r\n", "0,0\r1,0\r", "0,0\n1,0"])
def test_every_line_ending_is_read(text: str) -> None:
    assert parse_pose_csv(text).x_m == (0.0, 1.0)
