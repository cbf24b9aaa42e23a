"""``difftrack calibrate`` on a lockstep UMBmark run of a robot whose geometry is off (issue 29's target)."""

from __future__ import annotations

import csv
import io
import json
import shutil
import tomllib
from pathlib import Path

import pytest

from hil_sim.calibrate import main
from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_calibrate")

R0, B0 = 0.05, 0.30
#: The emulated robot: left wheel 0.5 % larger, track 2 % wider than the configuration says.
MODEL_ERROR = ["emulator.wheel_radius_scale=[1.005,1.0]", "emulator.track_width_scale=1.02"]
TRUE = {"wheel_radius_left_m": R0 * 1.005, "wheel_radius_right_m": R0, "track_width_m": B0 * 1.02}


#: The robot's own estimator on during the run, fed by the emulated RTK GPS (5 Hz, 2 cm, 100 ms):
#: the run's calibration.toml is its online estimate of the same geometry.
ONLINE = ["localisation.enabled=true", "gnss.enabled=true", "emulator_gnss.enabled=true", "calibration_fit=true"]


@pytest.fixture(scope="module")
def umbmark_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The square both ways (about 86 s at 0.3 m/s), lockstep, the realistic plant, the GPS fused."""
    out = tmp_path_factory.mktemp("umbmark")
    run(load_config(None, ["scenario.kind=umbmark", "scenario.duration_s=87", *MODEL_ERROR, *ONLINE]),
        RunOptions(plant="realistic", clock="sim", out_dir=out, progress=False, plot=False))
    return out


def _calibrate(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    return main(list(argv), out=out, err=err), out.getvalue(), err.getvalue()


def _tables(path: Path) -> dict[str, dict[str, float]]:
    return {name: {k: float(v) for k, v in table.items()}
            for name, table in tomllib.loads(path.read_text(encoding="utf-8")).items()}


def _section(path: Path) -> dict[str, float]:
    robot = tomllib.loads(path.read_text(encoding="utf-8"))["robot"]
    return {k: float(v) for k, v in robot.items()}


def _assert_targets(got: dict[str, float]) -> None:
    # The targets: both radii within 0.1 %, the track width within 0.3 %.
    assert got["wheel_radius_left_m"] == pytest.approx(TRUE["wheel_radius_left_m"], rel=1e-3)
    assert got["wheel_radius_right_m"] == pytest.approx(TRUE["wheel_radius_right_m"], rel=1e-3)
    assert got["track_width_m"] == pytest.approx(TRUE["track_width_m"], rel=3e-3)


@pytest.mark.slow
def test_umbmark_run_recovers_the_radii_within_0_1_and_the_track_within_0_3_percent(
        umbmark_run: Path, tmp_path: Path) -> None:
    section = tmp_path / "robot.toml"
    rc, out, _ = _calibrate(str(umbmark_run), "--write", str(section), "--online")
    assert rc == 0
    assert "wheels from can.log" in out and "online estimator" in out
    _assert_targets(_section(section))
    # The [robot] section as printed is a configuration the robot loads: its radii and track width.
    printed = out[out.index("[robot]"):out.index("written:")]
    robot = load_config(None, [f"robot.{k}={v}" for k, v in tomllib.loads(printed)["robot"].items()]).robot
    assert robot.radii_m == pytest.approx((TRUE["wheel_radius_left_m"], TRUE["wheel_radius_right_m"]), rel=1e-3)


@pytest.mark.slow
def test_the_runs_own_online_estimate_agrees_with_the_offline_fit(umbmark_run: Path, tmp_path: Path) -> None:
    # The fusion learnt the geometry from the GPS during the run (its calibration.toml); the fit used
    # the CAN log and the true pose afterwards. Each of the online values is within three of its own
    # sigmas of the fit, and within 0.2 % (radii) and 0.5 % (track) of the truth: the two agree.
    section = tmp_path / "fit.toml"
    rc, out, _ = _calibrate(str(umbmark_run), "--write", str(section))
    assert rc == 0 and "the run's own estimate" in out
    online, fit = _tables(umbmark_run / "calibration.toml"), _section(section)
    for key, tolerance in (("wheel_radius_left_m", 2e-3), ("wheel_radius_right_m", 2e-3), ("track_width_m", 5e-3)):
        assert abs(online["robot"][key] - fit[key]) < 3 * online["uncertainty"][key]
        assert online["robot"][key] == pytest.approx(TRUE[key], rel=tolerance)
    # The bench's own check (calibration_fit) in report.json says the same: the fit's relative error
    # against the truth as the command's, the fusion's as its calibration.toml's.
    check = json.loads((umbmark_run / "report.json").read_text())["calibration"]
    assert check["fit_left_error"] == pytest.approx(fit["wheel_radius_left_m"] / TRUE["wheel_radius_left_m"] - 1,
                                                    abs=1e-9)
    assert check["online_track_error"] == pytest.approx(
        online["robot"]["track_width_m"] / TRUE["track_width_m"] - 1, abs=1e-9)


@pytest.mark.slow
def test_without_a_can_log_the_reported_wheel_speeds_still_meet_the_targets(umbmark_run: Path,
                                                                          tmp_path: Path) -> None:
    # The trace alone: the drives' velocity estimates integrated over the cycles.
    d = tmp_path / "trace-only"
    d.mkdir()
    for name in ("trace.csv", "run-config.toml"):
        shutil.copy(umbmark_run / name, d / name)
    section = tmp_path / "robot.toml"
    rc, out, _ = _calibrate(str(d), "--write", str(section))
    assert rc == 0 and "reported speeds" in out
    _assert_targets(_section(section))


@pytest.mark.slow
def test_a_can_log_with_a_pose_record_on_another_clock_is_aligned(umbmark_run: Path, tmp_path: Path) -> None:
    # The robot's case: the CAN log and a motion-capture-like CSV whose clock is 100 s ahead.
    poses = tmp_path / "mocap.csv"
    with open(umbmark_run / "trace.csv", encoding="utf-8", newline="") as src, \
            open(poses, "w", encoding="utf-8", newline="") as dst:
        w = csv.writer(dst)
        w.writerow(["time", "x", "y", "yaw", "quality"])
        for row in csv.DictReader(src):
            w.writerow([float(row["t_s"]) + 100.0, row["x1_m"], row["x2_m"], row["theta_rad"], "1"])
    section = tmp_path / "robot.toml"
    rc, out, err = _calibrate("--can-log", str(umbmark_run / "can.log"), "--poses", str(poses),
                              "--write", str(section))
    assert rc == 0, err
    _assert_targets(_section(section))
    # The offset was estimated: the log is on the run's simulated clock, so -100 s to the 0.1 ms searched.
    assert "(their times -100.0000 s)" in out or "(their times -99.9999 s)" in out
    # Given an offset that puts the two apart, the command says so rather than guessing.
    rc, _, err = _calibrate("--can-log", str(umbmark_run / "can.log"), "--poses", str(poses),
                            "--pose-time-offset-s", "0")
    assert rc == 2 and "one clock" in err


@pytest.mark.parametrize(("argv", "says"), [
    ([], "nothing to calibrate"),
    (["--can-log", "a.log"], "in pairs"),
])
def test_bad_invocations_say_why_and_return_2(argv: list[str], says: str) -> None:
    rc, out, err = _calibrate(*argv)
    assert rc == 2 and says in err and out == ""


def test_a_run_without_a_true_pose_is_refused(tmp_path: Path) -> None:
    # A robot's trace has NaN in the true-pose columns: nothing to fit against.
    trace = tmp_path / "trace.csv"
    trace.write_text("t_s,x1_m,x2_m,theta_rad,wheel_left_reported_radps,wheel_right_reported_radps\n"
                     + "".join(f"{0.05 * k},nan,nan,nan,1.0,1.0\n" for k in range(40)), encoding="utf-8")
    rc, _, err = _calibrate(str(tmp_path))
    assert rc == 2 and "CalibrationInputError" in err


def test_difftrack_calibrate_is_a_command_of_the_difftrack_line(capsys: pytest.CaptureFixture[str]) -> None:
    from hil_sim.cli import COMMANDS
    from hil_sim.cli import main as difftrack

    assert COMMANDS["calibrate"].target == "hil_sim.commands.calibrate:main"
    assert difftrack(["calibrate"]) == 2 and "nothing to calibrate" in capsys.readouterr().err
