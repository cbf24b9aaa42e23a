"""The robot's configuration: its sections only, the defaults in code, errors naming keys."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from firmware_model.errors import ParameterError
from link.runtime.runtime_config import RUNTIME_SECTIONS, RuntimeConfig, dump_toml, load_config


def test_the_loaded_defaults_are_the_defaults_in_code() -> None:
    # No defaults file: with no file and no override the loader builds what the code declares.
    assert load_config() == RuntimeConfig()


def test_a_robot_has_no_emulator_no_faults_and_no_seed() -> None:
    assert set(RUNTIME_SECTIONS) == {"robot", "controller", "estimator", "localisation", "scenario", "failsafe",
                                     "loop", "drives", "cia402", "mavlink", "gnss", "imu"}
    assert "[faults]" not in dump_toml(load_config())


@pytest.mark.parametrize("override, key", [
    ("faults.drop_rate=0.3", "faults.drop_rate"),
    ("emulator.vel_lag_tau_s=0.02", "emulator.vel_lag_tau_s"),
    ("seed=3", "seed"),
    ("drives.bogus=1", "drives.bogus"),
])
def test_bench_keys_and_unknown_keys_are_refused_on_the_robot_naming_the_key(override: str, key: str) -> None:
    with pytest.raises(ParameterError) as info:
        load_config(None, [override])
    assert [k for k, _ in info.value.violations] == [key]


@pytest.mark.parametrize("override, key, near", [
    ("controler.period_s=0.1", "controler.period_s", "controller.period_s"),   # a misspelt section
    ("controller.perod_s=0.1", "controller.perod_s", "controller.period_s"),   # a misspelt key
    ("drives.node_id_lft=3", "drives.node_id_lft", "drives.node_id_left"),
])
def test_an_unknown_key_is_refused_naming_it_and_the_nearest_known_key(override: str, key: str, near: str) -> None:
    with pytest.raises(ParameterError) as info:
        load_config(None, [override])
    assert info.value.violations == ((key, f"unknown {'section' if key.startswith('controler') else 'key'}; "
                                           f"did you mean {near}?"),)


def test_an_unknown_key_with_nothing_near_lists_the_known_ones() -> None:
    with pytest.raises(ParameterError) as info:
        load_config(None, ["robot.zzz=1"])
    ((key, message),) = info.value.violations
    assert key == "robot.zzz" and message.startswith("unknown key (known: robot.max_wheel_accel_radps2, ")
    # A bench section on the robot: nothing near, so the robot's sections are listed.
    with pytest.raises(ParameterError) as info:
        load_config(None, ["faults.drop_rate=0.3"])
    assert info.value.violations == (("faults.drop_rate", "unknown section (known: cia402, controller, drives, "
                                                          "estimator, failsafe, gnss, imu, localisation, loop, "
                                                          "mavlink, "
                                                          "robot, scenario)"),)


def test_a_misspelt_section_in_a_file_is_named_with_the_file_and_the_nearest_section(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text("[controler]\nperiod_s = 0.1\n")
    with pytest.raises(ParameterError) as info:
        load_config(path)
    assert info.value.violations == ((f"{path}:controler", "unknown section or key; did you mean controller?"),)


def test_a_file_with_a_bench_section_is_refused_naming_file_and_section(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text("[faults]\ndrop_rate = 0.3\n")
    with pytest.raises(ParameterError) as info:
        load_config(path)
    assert info.value.violations[0][0] == f"{path}:faults"


def test_the_benchs_configuration_is_the_robots_plus_its_own_sections() -> None:
    from hil_sim.run_config import SECTIONS, RunConfig
    from hil_sim.run_config import load_config as load_bench

    bench_only = {"emulator", "emulator_gnss", "emulator_imu", "faults", "emulated_pose"}
    assert set(SECTIONS) == set(RUNTIME_SECTIONS) | bench_only
    bench = load_bench(None, ["faults.drop_rate=0.3", "seed=4"])
    assert isinstance(bench, RuntimeConfig) and isinstance(bench, RunConfig)
    assert (bench.faults.drop_rate, bench.seed) == (0.3, 4)
    # The robot's sections are the same values either way.
    robot = load_config()
    assert all(getattr(robot, name) == getattr(load_bench(), name) for name in RUNTIME_SECTIONS)


@pytest.mark.parametrize("text", ["line\nbreak", 'a "quote"', "back\\slash", "tab\tand\x7fdel", "é€😀", ""])
def test_a_dumped_string_reads_back_as_the_same_string(text: str) -> None:
    # A newline in a value (a csv path, a url) once made invalid TOML.
    import dataclasses

    cfg = dataclasses.replace(RuntimeConfig(), scenario=dataclasses.replace(RuntimeConfig().scenario, csv_path=text))
    assert tomllib.loads(dump_toml(cfg))["scenario"]["csv_path"] == text


def test_a_csv_that_is_not_utf8_is_refused_naming_the_key(tmp_path: Path) -> None:
    from link.runtime.parts import load_reference

    path = tmp_path / "path.csv"
    path.write_bytes(b"x,y,theta\n0,0,0\n1,0,\xff\n")
    with pytest.raises(ParameterError) as info:
        load_reference(load_config(None, ["scenario.kind=csv", f"scenario.csv_path={str(path)!r}".replace("'", '"')]))
    assert info.value.violations[0][0] == "scenario.csv_path" and "not UTF-8" in info.value.violations[0][1]
