"""difftrack replay: a CAN log decoded into a trace; on a run's own can.log it reproduces the run."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import can
import numpy as np
import pytest

from hil_sim.cli import main
from hil_sim.trace_arrays import read_trace_arrays

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_replay")


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The main job in lockstep (realistic plant: the emulator on the virtual bus), as a user runs it."""
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "--clock", "sim", "--out", str(out), "--no-progress", "--no-plot"]) == 0
    return out


def test_replay_of_a_runs_can_log_reproduces_its_wheel_commands_and_odometry(lockstep_run: Path) -> None:
    # The replay reads run-config.toml beside the log (geometry, drives, start
    # pose) and decodes every frame. Odometry: the same float32 encoder values,
    # converted and integrated in the same order as the firmware did, so the
    # same floats. Commands: the float64 command the trace holds went on the
    # wire as a float32 in turns/s, so they agree to float32 rounding,
    # |cmd| * 2^-24 (relative) and a little more for the 2 pi conversions.
    assert main(["replay", str(lockstep_run / "can.log"), "--out", str(lockstep_run / "replay")]) == 0
    run = read_trace_arrays(lockstep_run / "trace.csv")
    rep = read_trace_arrays(lockstep_run / "replay" / "trace.csv")
    assert len(rep["k"]) == len(run["k"]) > 400
    np.testing.assert_allclose(rep["t_s"], run["t_s"], rtol=0, atol=1e-6)  # candump keeps microseconds
    for side in ("left", "right"):
        cmd_run, cmd_rep = run[f"wheel_{side}_cmd_radps"], rep[f"wheel_{side}_cmd_radps"]
        assert np.all(np.abs(cmd_rep - cmd_run) <= 1.5 * 2.0**-24 * np.abs(cmd_run) + 1e-12)
        assert np.array_equal(rep[f"wheel_{side}_reported_radps"], run[f"wheel_{side}_reported_radps"])
    for col in ("x1_est_m", "x2_est_m", "theta_est_rad"):
        assert np.array_equal(rep[col], run[col]), col
    summary = json.loads((lockstep_run / "replay" / "replay.json").read_text())
    assert summary["cycles"] == len(run["k"]) and summary["odometry_reorigins"] == 0
    assert summary["frames"]["Set_Input_Vel"] == 2 * len(run["k"])
    assert (lockstep_run / "replay" / "plot.png").stat().st_size > 0


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_replay_reads_the_other_formats_python_can_writes(lockstep_run: Path, tmp_path: Path, suffix: str) -> None:
    # The same frames converted with python-can's own writer: the same cycles and odometry.
    converted = tmp_path / f"robot{suffix}"
    with can.LogReader(str(lockstep_run / "can.log")) as reader, can.Logger(str(converted)) as writer:
        for msg in reader:
            writer.on_message_received(msg)
    (tmp_path / "run-config.toml").write_bytes((lockstep_run / "run-config.toml").read_bytes())
    assert main(["replay", str(converted), "--no-plot"]) == 0
    rep = read_trace_arrays(tmp_path / "robot-replay" / "trace.csv")
    run = read_trace_arrays(lockstep_run / "trace.csv")
    assert len(rep["k"]) == len(run["k"])
    np.testing.assert_allclose(rep["x1_est_m"], run["x1_est_m"], rtol=0, atol=1e-12)


def _frame(t: float, arb_id: int, data: bytes) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=arb_id, data=data, is_extended_id=False)


def test_a_field_log_without_a_run_starts_at_the_origin_and_drives_by_its_encoders(tmp_path: Path) -> None:
    # A hand-made log of another host on nodes 3 and 4 (ids node << 5 | cmd),
    # absolute wall-clock stamps: both wheels turn 0.1 / (2 pi) turn per 20 ms
    # cycle, i.e. 0.1 rad at the wheel (5 rad/s, within the 12 rad/s limit the
    # plausibility check allows twice of), straight on, so each cycle the robot
    # moves r * 0.1 rad = 0.005 m along +x1 (the first sample is the count's origin).
    log = tmp_path / "field.log"
    t0 = 1_700_000_000.0
    frames = []
    for i in range(11):
        t = t0 + 0.02 * i
        pos = 0.1 * i / (2 * np.pi)
        for node in (3, 4):
            frames.append(_frame(t, node << 5 | 0x01, struct.pack("<IBBBB", 0, 8, 0, 0, 0)))
            frames.append(_frame(t + 0.001, node << 5 | 0x09, struct.pack("<ff", pos, 0.0)))
        for node in (3, 4):
            frames.append(_frame(t + 0.002, node << 5 | 0x0D, struct.pack("<ff", 1.0, 0.0)))
    with can.Logger(str(log)) as writer:
        for f in frames:
            writer.on_message_received(f)
    rc = main(["replay", str(log), "--set", "drives.node_id_left=3", "--set", "drives.node_id_right=4",
               "--out", str(tmp_path / "out")])
    assert rc == 0
    rep = read_trace_arrays(tmp_path / "out" / "trace.csv")
    assert len(rep["k"]) == 11
    assert rep["t_s"][0] == pytest.approx(0.002, abs=1e-6)  # from the log's first frame
    # Cycle k's odometry has the samples up to k: 0.1 k rad at each wheel, 0.005 k m.
    np.testing.assert_allclose(rep["x1_est_m"], 0.005 * np.arange(11), rtol=0, atol=1e-7)
    np.testing.assert_allclose(rep["x2_est_m"], 0.0, atol=1e-12)
    # 1 turn/s at the motor, gear 1: 2 pi rad/s at each wheel.
    np.testing.assert_allclose(rep["wheel_left_cmd_radps"], 2 * np.pi, rtol=1e-7)
    assert set(rep["state"]) == {"CLOSED_LOOP_CONTROL"}


def test_replay_of_what_is_not_a_log_is_refused_with_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "notes.txt"
    bad.write_text("not a CAN log\n")
    assert main(["replay", str(bad)]) == 2
    assert "difftrack replay" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.log")]) == 2
    assert main(["replay", str(bad), "--start", "1,2"]) == 2
