"""The MAVProxy parameter-file row's own part: the files it loads and how it judges what MAVProxy and the vehicle said.

The row itself (MAVProxy, the emulator and the deployed controller at
T = 10 ms, 25 s) runs in ``difftrack bench faults --only param_file_mavproxy``.
"""

from __future__ import annotations

from pathlib import Path

from hil_sim.campaign.mavproxy_cases import (
    PARAM_FILE_FACTOR,
    PARAM_FILE_LOADS,
    ParamFileStation,
    _findings,
    gain_files,
)
from hil_sim.run_config import load_config


def test_the_files_hold_every_gain_pole_at_the_robots_value_and_one_percent_off(tmp_path: Path) -> None:
    config = load_config(None, [])
    gains, (off, back) = gain_files(config, tmp_path)
    # The controller's poles: two full-law sets (2 + 3) and two complementary-law sets (1 + 3).
    assert len(gains) == 9 and gains["CTL_POLE_C1"] == config.controller.pole_comp_1
    lines = {p: dict(line.split() for line in p.read_text().splitlines()) for p in (off, back)}
    for name, value in gains.items():
        assert float(lines[back][name]) == round(value, 6)
        assert float(lines[off][name]) == round(value * PARAM_FILE_FACTOR, 6)


def _station(loaded: list[tuple[int, int]], *, auto: bool = True) -> ParamFileStation:
    station = ParamFileStation({f"CTL_POLE_{i}": 0.5 for i in range(9)}, connected=True, fetched=True,
                               in_auto=auto, loads_sent=PARAM_FILE_LOADS)
    station.loaded = loaded
    return station


def test_every_load_changing_every_gain_and_every_set_accepted_passes() -> None:
    all_changed = [(9, 9)] * PARAM_FILE_LOADS
    report = {"mavlink": {"param_sets_accepted": 9 * PARAM_FILE_LOADS}, "status": {"progress": 1.0}}
    figures, checks = _findings(_station(all_changed), report)
    assert all(checks.values()) and figures["param_file"]["sets_written"] == 72


def test_a_load_that_changed_less_a_set_not_accepted_or_no_auto_each_fail() -> None:
    all_changed = [(9, 9)] * PARAM_FILE_LOADS
    ok = {"mavlink": {"param_sets_accepted": 72}, "status": {"progress": 1.0}}
    _, checks = _findings(_station([*all_changed[:-1], (9, 8)]), ok)
    assert not checks[f"{PARAM_FILE_LOADS} loads, each changing all 9 gains"]
    _, checks = _findings(_station(all_changed), {"mavlink": {"param_sets_accepted": 71}, "status": {"progress": 1.0}})
    assert not checks["every set accepted (param_sets_accepted)"]
    _, checks = _findings(_station([], auto=False), None)  # MAVProxy never got there, the vehicle wrote no report
    assert not any(checks.values())
