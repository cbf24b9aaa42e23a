"""Scenario files bounded before they are read whole: a path CSV or a mission file too large is refused in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_model.errors import ParameterError
from firmware_model.pose_csv import MAX_PATH_POINTS
from link.runtime.parts import LARGE_FILE_LINES, MAX_SCENARIO_FILE_BYTES, load_reference
from link.runtime.runtime_config import load_config


def _csv_config(path: Path) -> list[str]:
    return ["scenario.kind=csv", f'scenario.csv_path="{path}"', "scenario.duration_s=2.0"]


def test_a_path_file_larger_than_the_bound_is_refused_before_it_is_read(tmp_path: Path) -> None:
    # A sparse file one byte over the bound: its size is seen before a byte is read (a 10^6-row CSV,
    # 25 MB, took 104 s and 1.93 GB before the run started).
    path = tmp_path / "huge.csv"
    with path.open("wb") as f:
        f.truncate(MAX_SCENARIO_FILE_BYTES + 1)
    with pytest.raises(ParameterError) as info:
        load_reference(load_config(None, _csv_config(path)))
    key, message = info.value.violations[0]
    assert key == "scenario.csv_path" and f"larger than the {MAX_SCENARIO_FILE_BYTES // 2**20} MiB" in message


def test_a_million_short_rows_under_the_byte_bound_are_refused_at_the_first_point_over_the_bound(
        tmp_path: Path) -> None:
    path = tmp_path / "dense.csv"
    path.write_text("0,1\n1,0\n" * 500_000, encoding="utf-8")  # 10^6 rows, 4 MB
    with pytest.raises(ParameterError) as info:
        load_reference(load_config(None, _csv_config(path)))
    assert info.value.violations[0][1].startswith(f"line {MAX_PATH_POINTS + 1}: more than the {MAX_PATH_POINTS}")


def test_a_large_path_file_that_is_taken_is_announced_with_its_time(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    lines = LARGE_FILE_LINES + 1
    path.write_text("".join(f"{0.01 * i:.2f},0\n" for i in range(lines)), encoding="utf-8")
    said: list[str] = []
    ref = load_reference(load_config(None, _csv_config(path)), notify=said.append)
    assert ref.kind == "csv"
    assert len(said) == 1 and said[0].startswith(f"path file {path}: {lines} lines") and " built in " in said[0]


def test_a_mission_file_of_more_items_than_an_upload_may_have_is_refused_naming_the_key(tmp_path: Path) -> None:
    # mavlink.mission_max_items (200, home included) bounds an upload; a file is held to the same.
    config = load_config(None, ["scenario.kind=mission_file", f'scenario.mission_path="{tmp_path / "m.txt"}"'])
    items = config.mavlink.mission_max_items + 1
    rows = ["QGC WPL 110"] + ["\t".join(map(str, (i, int(i == 0), 1, 16, 0, 0, 0, 0, float(i), 0.0, 0.0, 1)))
                              for i in range(items)]
    (tmp_path / "m.txt").write_text("\n".join(rows) + "\n", encoding="utf-8")
    with pytest.raises(ParameterError) as info:
        load_reference(config)
    key, message = info.value.violations[0]
    # The header is line 1, home (item 0) line 2: item 200, the 201st, is on line 202.
    assert key == "scenario.mission_path" and message.startswith(f"line {items + 1}: more items than mavlink.")
