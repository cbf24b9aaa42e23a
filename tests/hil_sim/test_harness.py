"""End-to-end runs of the harness: ideal and realistic plants in simulated time."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import can
import pytest

from hil_sim.cli import main
from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config
from link.runtime.trace import TRACE_COLUMNS

CONTRACT_COLUMNS = ("k", "t_s", "law", "x1_m", "x2_m", "theta_rad", "x1_est_m", "x2_est_m",
                    "theta_est_rad", "x1d_m", "x2d_m", "thetad_rad", "e1_full", "e2_full", "e1_comp",
                    "u1_mps", "u2_radps", "wheel_left_cmd_radps", "wheel_right_cmd_radps")

NO_LIMITS = ["robot.max_wheel_speed_radps=none", "robot.max_wheel_accel_radps2=none"]
#: The paper's controller as published: none of the improvements of issue 7.
PAPER_AS_PUBLISHED = ["controller.local_origin=false", "controller.rejoin=false",
                      "controller.time_scaling=false"]


def _run(tmp_path: Path, name: str, overrides: list[str], *, plant: str = "ideal") -> dict:
    cfg = load_config(None, overrides)
    result = run(cfg, RunOptions(plant=plant, clock="sim", out_dir=tmp_path / name,
                                 progress=False, plot=False))
    return result.report


def test_run_cli_ideal_sim_writes_report_and_trace_with_contract_names(tmp_path: Path) -> None:
    out = tmp_path / "cli"
    rc = main(["run", "--plant", "ideal", "--clock", "sim", "--no-progress", "--no-plot",
               "--out", str(out), "--set", "scenario.duration_s=3.0",
               "--set", "controller.poles_full_1=[0.3,0.7]"])
    assert rc == 0
    report = json.loads((out / "report.json").read_text())
    for key in ("scenario", "controller", "period_s", "steps", "tracking", "commutation", "limits"):
        assert key in report
    for key in ("rms_position_error_m", "max_position_error_m", "final_position_error_m",
                "rms_cross_track_error_m", "max_cross_track_error_m", "final_cross_track_error_m",
                "rms_heading_error_rad"):
        assert isinstance(report["tracking"][key], float)
    assert set(report["commutation"]) >= {"switches", "steps_full", "steps_complementary"}
    assert set(report["limits"]) >= {"saturated_steps", "peak_wheel_speed_radps"}
    assert report["config"]["controller"]["poles_full_1"] == [0.3, 0.7]
    with open(out / "trace.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys())[:len(CONTRACT_COLUMNS)] == CONTRACT_COLUMNS
    assert tuple(rows[0].keys()) == TRACE_COLUMNS
    # One row per cycle, k = 0, 1, 2, ... with no gap; 3 s at T = 0.05 s is 60 steps of the
    # reference, driven to their end (time scaling slows the clock while the robot joins from
    # the 0.1 m offset: more cycles than steps), each tracked cycle a row with ref_k >= 0.
    assert [int(r["k"]) for r in rows] == list(range(len(rows)))
    assert report["status"] == {"outcome": "completed", "reason": "the reference's end was reached",
                                "exit_code": 0, "progress": 1.0, "tracked_steps": report["steps"],
                                "reference_steps": 60, "triggers": []}
    assert report["steps"] == sum(int(r["ref_k"]) >= 0 for r in rows) >= 60


@pytest.mark.parametrize("kind", ["circle", "figure8"])
def test_ideal_plant_without_limits_tracks_to_rounding_from_an_offset(tmp_path: Path, kind: str) -> None:
    report = _run(tmp_path, kind, [f"scenario.kind={kind}", "scenario.initial_offset_x2_m=0.1",
                                   *NO_LIMITS, *PAPER_AS_PUBLISHED])
    assert report["completed"]
    assert report["tracking"]["final_position_error_m"] < 1e-9
    assert report["commutation"]["switches"] < 50


def test_ideal_plant_on_a_line_keeps_the_lateral_offset(tmp_path: Path) -> None:
    # Theorem 4.7 case 1: w_tilde is active on a straight line and the
    # cross-track offset is never corrected (equations.md).
    report = _run(tmp_path, "line", ["scenario.kind=line", "scenario.initial_offset_x2_m=0.1", *NO_LIMITS,
                                     *PAPER_AS_PUBLISHED])
    assert report["tracking"]["final_cross_track_error_m"] == pytest.approx(0.1, abs=1e-9)


def test_bad_config_value_exits_2_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--plant", "ideal", "--clock", "sim", "--out", str(tmp_path / "x"),
               "--set", "controller.poles_full_2=[0.5,1.5,0.2]"])
    assert rc == 2
    assert "controller.poles_full_2" in capsys.readouterr().err


@pytest.mark.parametrize("duration", ["nan", "-1", "inf", "-inf", "0", "soon"])
def test_run_with_a_duration_not_above_zero_or_not_a_number_exits_2_in_one_line_writing_nothing(
        duration: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Before: nan and inf were internal errors (exit 1), -1 and 0 ran and wrote a run
    # directory (exit 3), text printed argparse's usage block.
    rc = main(["run", "--plant", "ideal", "--clock", "sim", "--no-progress", "--no-plot",
               "--out", str(tmp_path / "run"), f"--duration={duration}"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("difftrack run: --duration must be")
    assert repr(duration) in err
    assert not (tmp_path / "run").exists()


def test_realistic_sim_twice_with_one_seed_gives_byte_identical_traces(tmp_path: Path) -> None:
    noise = ["scenario.duration_s=4.0", "emulator.encoder_pos_noise_counts=2.0", "seed=7"]
    _run(tmp_path, "a", noise, plant="realistic")
    _run(tmp_path, "b", noise, plant="realistic")
    _run(tmp_path, "c", [*noise[:-1], "seed=8"], plant="realistic")
    a = (tmp_path / "a" / "trace.csv").read_bytes()
    assert a == (tmp_path / "b" / "trace.csv").read_bytes()
    assert a != (tmp_path / "c" / "trace.csv").read_bytes()


def test_realistic_can_counters_match_the_can_log(tmp_path: Path) -> None:
    report = _run(tmp_path, "log", ["scenario.duration_s=2.0"], plant="realistic")
    c = report["can"]
    records = list(can.LogReader(str(tmp_path / "log" / "can.log")))
    tx = [m for m in records if not m.is_rx]
    rx = [m for m in records if m.is_rx]
    # Every frame the firmware sent is in the log once, and every frame it
    # received (decoded, rejected or unknown) likewise.
    assert len(tx) == c["frames_tx"]
    assert len(rx) == c["frames_rx"] + c["frames_rejected"] + c["frames_unknown"]
    assert c["log_records"] == len(records)
    # The log is in time order.
    stamps = [m.timestamp for m in records]
    assert stamps == sorted(stamps)


def _wall_run(tmp_path: Path, name: str, bus: str, overrides: list[str]) -> dict:
    cfg = load_config(None, overrides)
    return run(cfg, RunOptions(plant="realistic", clock="wall", bus=bus, out_dir=tmp_path / name,
                               progress=False, plot=False)).report


@pytest.mark.wall
def test_udp_two_process_run_tracks_like_the_in_process_run_and_ends_cleanly(tmp_path: Path,
                                                                             free_udp_port: int) -> None:
    # A port of this test's own, free when the test starts (a fixed one met other runs' frames).
    # Staleness timeouts widened: this test is about two processes working
    # together, not about riding out a loaded CI machine's scheduling stalls.
    common = ["scenario.duration_s=6.0", "scenario.initial_offset_x2_m=0.0",
              "failsafe.encoder_timeout_s=0.3", "failsafe.heartbeat_timeout_s=0.6",
              "failsafe.max_consecutive_overruns=none"]
    local = _wall_run(tmp_path, "local", "virtual", common)
    remote = _wall_run(tmp_path, "udp", f"udp:{free_udp_port}", common)
    assert local["completed"], local["events"]
    assert remote["completed"], remote["events"]
    assert remote["emulator_exit_code"] == 0
    # The emulator process saw every setpoint the controller sent (loopback,
    # no faults): its rx count equals the controller's tx count.
    assert remote["emulator"]["frames_rx"] == remote["can"]["frames_tx"]
    # Close tracking: both follow the same path within a few millimetres of
    # each other (the runs differ only in scheduling jitter).
    a = local["tracking"]["rms_cross_track_error_m"]
    b = remote["tracking"]["rms_cross_track_error_m"]
    assert b < 0.02 and a < 0.02
    assert abs(a - b) < 0.01
