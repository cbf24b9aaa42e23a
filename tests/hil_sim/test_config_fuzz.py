"""Hostile configuration values end in a clear refusal or a bounded run, never a traceback or a hang.

The whole fuzz is ``difftrack bench config-fuzz`` (every key, about 1,600
cases); here the cases it once found failing, and a seeded sample of the rest,
each through the command line in a process of its own.
"""

from __future__ import annotations

import concurrent.futures
import random
from pathlib import Path

import pytest

from hil_sim.bench.config_fuzz import cases, run_case

#: Cases that once ended in a traceback (ZeroDivisionError, OverflowError) or a hang.
ONCE_FAILING = [
    ("controller.rejoin_lateral_accel_mps2", "5e-324"), ("controller.rejoin_min_time_s", "1e9"),
    ("controller.time_scaling_margin", "5e-324"), ("robot.max_wheel_accel_radps2", "5e-324"),
    ("robot.wheel_radius_m", "5e-324"), ("scenario.figure8_size_m", "5e-324"),
    ("scenario.initial_offset_x1_m", "1e9"), ("scenario.initial_offset_x2_m", "-1e300"),
    ("emulator.substep_s", "5e-324"), ("emulator.track_width_scale", "5e-324"),
    ("faults.garbage_frames_per_s", "1e9"), ("faults.garbage_frames_per_s", "1e300"),
    ("drives.gear_ratio", "5e-324"),
]


def _run_all(selected: list[tuple[str, str]], tmp_path: Path) -> list[dict]:
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda ic: run_case(ic[1][0], ic[1][1], tmp_path / f"c{ic[0]}", time_bound_s=120.0),
                             enumerate(selected)))


def test_the_cases_that_once_failed_are_refused_or_run_cleanly(tmp_path: Path) -> None:
    results = _run_all(ONCE_FAILING, tmp_path)
    assert [r for r in results if not r["ok"]] == []
    # Each of these is now refused up front, naming its key.
    assert all(r["exit"] == 2 and r["key"] in r["message"] for r in results), results


@pytest.mark.slow
def test_a_seeded_sample_of_every_keys_hostile_values_ends_cleanly(tmp_path: Path) -> None:
    sample = random.Random(20261217).sample(cases(), 16)
    assert [r for r in _run_all(sample, tmp_path) if not r["ok"]] == []
