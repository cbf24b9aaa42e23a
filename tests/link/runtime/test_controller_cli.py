"""``difftrack controller`` as the robot runs it: refusals before anything opens, and a run with no drives."""

from __future__ import annotations

from pathlib import Path

import pytest

from link.runtime.main import main


@pytest.mark.parametrize("key", ["faults.drop_rate=0.3", "emulator.substep_s=0.002"])
def test_bench_keys_exit_2_naming_the_key_before_any_bus_opens(key: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["--bus", "virtual:nobody", "--arm-auto", "--out", str(tmp_path / "run"), "--set", key])
    assert rc == 2
    assert key.split("=")[0] in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_nothing_to_arm_the_robot_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--bus", "virtual:nobody"]) == 2
    assert "nothing would arm the robot" in capsys.readouterr().err


def test_no_drives_on_the_bus_exits_2_after_the_wait_with_the_bus_released(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A virtual bus with nobody on it: the wait for both heartbeats runs out, the port is
    # closed (the no_leaks fixture fails the test on an open bus) and nothing is reported.
    rc = main(["--bus", "virtual:nobody", "--arm-auto", "--no-progress", "--out", str(tmp_path / "run"),
               "--ready-timeout", "0.3"])
    assert rc == 2
    assert "no heartbeat from both drives" in capsys.readouterr().err
    assert not (tmp_path / "run" / "report.json").exists()


@pytest.mark.parametrize("key", ["missing", "directory", "31 bytes"])
def test_a_bad_signing_key_exits_2_before_the_drives_bus_opens(key: str, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    # The key was read only once the drives' bus was up (can.log written, the run directory left
    # marked incomplete); now it is read first: one line, exit 2, no run directory.
    path = {"missing": tmp_path / "none.key", "directory": tmp_path}.get(key, tmp_path / "short.key")
    if key == "31 bytes":
        path.write_bytes(b"k" * 31)
    rc = main(["--bus", "virtual:nobody", "--mavlink", "udpout:127.0.0.1:9", "--no-progress",
               "--out", str(tmp_path / "run"), "--set", f"mavlink.signing_key_path={path}"])
    assert rc == 2
    err = capsys.readouterr().err
    assert f"signing key {path}" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("option", "value"), [("--duration", "nan"), ("--duration", "-1"), ("--duration", "inf"),
                                               ("--duration", "0"), ("--duration", "an hour"), ("--duration", "-inf"),
                                               ("--ready-timeout", "nan"), ("--ready-timeout", "-5")])
def test_a_duration_not_above_zero_or_not_a_number_exits_2_in_one_line_before_anything_opens(
        option: str, value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Before: --duration nan was an internal error (exit 1) once the bus was up, -1 ran and
    # wrote a run directory (exit 3).
    rc = main(["--bus", "virtual:nobody", "--arm-auto", "--no-progress", "--out", str(tmp_path / "run"),
               f"{option}={value}"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == f"difftrack controller: {option} must be a number of seconds above 0, got {value!r}\n"
    assert not (tmp_path / "run").exists()
