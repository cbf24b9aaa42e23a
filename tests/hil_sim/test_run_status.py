"""Every run tells the truth: one meaning of status in summary, report and exit code; failures in one line.

Outcomes and exit codes (README, "Exit codes"): completed 0, failsafe 1, bad
input 2, duration cap 3, operator (signal, ground station) 4.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from hil_sim.cli import main
from link.runtime.trace import read_trace

SHORT = ["--set", "scenario.duration_s=2.0"]


def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def test_a_run_that_reaches_the_references_end_is_completed_exit_0_at_100_percent(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT]) == 0
    status = _report(out)["status"]
    assert (status["outcome"], status["exit_code"], status["progress"]) == ("completed", 0, 1.0)
    assert "completed: the reference's end was reached; 100.0 % of 40 steps (exit 0)" in capsys.readouterr().out


def test_the_duration_cap_before_the_end_is_named_exit_3_with_the_progress_reached(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    # 1 s of a 2 s reference, less the time to arm: at most half of it.
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), "--duration", "1",
                 *SHORT]) == 3
    report = _report(out)
    assert report["completed"] is False
    assert report["status"]["outcome"] == "duration" and 0.0 < report["status"]["progress"] <= 0.5
    assert "stopped at the duration cap: the duration cap of 1 s was reached" in capsys.readouterr().out


def test_a_reference_slowed_past_its_time_cap_is_a_time_cap_exit_3_not_completed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Wheels limited to 2.5 rad/s: the figure-eight (up to ~9 rad/s) re-timed to its 3x cap covers
    # about 3 x 2.5 / 9 of the path; the run once said "completed: the reference's end was reached".
    out = tmp_path / "run"
    assert main(["run", "--clock", "sim", "--plant", "ideal", "--no-progress", "--no-plot", "--out", str(out),
                 "--set", "robot.max_wheel_speed_radps=2.5"]) == 3
    status = _report(out)["status"]
    assert status["outcome"] == "time_cap" and 0.5 < status["progress"] < 0.95
    assert status["tracked_steps"] == 3 * status["reference_steps"]
    assert "re-timed reference reached its cap of 3x its nominal time" in capsys.readouterr().out


def test_a_failsafe_that_stops_the_robot_is_named_in_the_summary_exit_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    rc = main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT,
               "--set", "faults.error_raise_start_s=1.0", "--set", "faults.error_raise_duration_s=0.5"])
    assert rc == 1
    status = _report(out)["status"]
    assert status["outcome"] == "failsafe" and "left drive reports error" in status["reason"]
    # The summary's status names the triggers by their stable names, then says what each saw.
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.lstrip().startswith("status"))
    assert "stopped by a failsafe [drive_error_left" in line and "]: left drive reports error" in line


def test_the_firmwares_own_view_is_in_every_trace_row_and_report(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT]) == 0
    report = _report(out)
    tracked = [r for r in read_trace(out / "trace.csv") if int(r["ref_k"]) >= 0]
    assert tracked and report["steps"] == len(tracked)
    for row in tracked:
        # Estimated errors and the drives' reported speeds exist in every tracked row; with the
        # emulator's truth the true errors too, and the estimate stays close to them (odometry
        # of a 2 s run drifts by well under a centimetre).
        for column in ("position_error_est_m", "cross_track_error_est_m", "wheel_left_reported_radps",
                       "position_error_m"):
            assert row[column] not in ("", "nan"), column
        assert abs(float(row["position_error_est_m"]) - float(row["position_error_m"])) < 0.01
    est, true = report["estimated_tracking"], report["tracking"]
    assert est["rms_position_error_m"] == pytest.approx(true["rms_position_error_m"], abs=0.005)


def test_a_mission_run_ended_by_sigint_is_an_operator_stop_exit_4_with_nothing_tracked(
        tmp_path: Path, free_udp_port: int) -> None:
    # `difftrack run --mavlink` waits for a ground station; Ctrl-C (here SIGINT) is its documented end.
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "run", "--mavlink",
                             f"udpout:127.0.0.1:{free_udp_port}", "--no-progress", "--no-plot", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "trace.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 4, stdout + stderr
    status = _report(out)["status"]
    assert (status["outcome"], status["reason"], status["tracked_steps"]) == ("operator", "stopped by SIGINT", 0)
    assert "nothing was tracked" in stdout and "0 / 0 / 0 m" not in stdout
    # run.mcap was finished (its summary read) with the MAVLink channel: the robot's heartbeats, sent.
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        sent = [json.loads(m.data) for _s, _c, m in reader.iter_messages(topics=["/mavlink"])]
    assert sent and {(m["name"], m["rx"]) for m in sent} >= {("HEARTBEAT", False)}


@pytest.mark.parametrize("argv, needle", [
    (["run", "--bus", "foo:bar"], "unknown interface 'foo'"),
    (["run", "--config", "{tmp}"], "is a directory, not a config file"),
    (["run", "--config", "/dev/zero"], "not a config file"),
    (["run", "--out", "{tmp}/afile"], "a file is in the way"),
    (["run", "--out", "{tmp}/afile/below"], "a file is in the way"),
    (["run", "--set", "scenario.kind=hexagon"], "scenario.kind"),
    (["controller", "--bus", "bogus", "--arm-auto"], "unknown interface 'bogus'"),
])
def test_a_failure_the_user_causes_is_one_line_exit_2_and_leaves_no_run_directory(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    (tmp_path / "afile").write_text("not a directory\n")
    out = tmp_path / "out"
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(out)]
    assert main([*argv, "--no-progress", "--clock", "sim"] if argv[0] == "run" else [*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not out.exists()


def test_a_bad_signing_key_is_refused_before_the_emulator_starts(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    # read only after the plant was up before (can.log written, directory marked incomplete)
    out = tmp_path / "out"
    assert main(["run", "--mavlink", "udpout:127.0.0.1:9", "--no-progress", "--out", str(out),
                 "--set", f"mavlink.signing_key_path={tmp_path / 'none.key'}"]) == 2
    err = capsys.readouterr().err
    assert "signing key" in err and "No such file" in err and "Traceback" not in err
    assert not out.exists()


def test_socketcan_without_kernel_can_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Here the kernel has no CAN (no AF_CAN); on a machine with it, vcan-missing-here fails the same way
    # unless someone made one: then this test has nothing to show.
    import socket

    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        pytest.skip("this kernel has SocketCAN: the bus may open")
    except (OSError, AttributeError):
        pass
    out = tmp_path / "robot"
    assert main(["controller", "--bus", "socketcan:vcan0", "--arm-auto", "--no-progress", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "could not open bus 'socketcan:vcan0'" in err and "Traceback" not in err
    assert not out.exists()


def test_a_reused_run_directory_keeps_no_stale_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--clock", "sim", "--no-progress", "--out", str(out), *SHORT]) == 0
    assert (out / "plot.png").exists()
    first = _report(out)
    # The same directory again without a plot: the old plot is gone, the report is the new run's.
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT,
                 "--set", "scenario.kind=circle"]) == 0
    assert not (out / "plot.png").exists()
    assert _report(out)["scenario"] == "circle" != first["scenario"]


def test_every_run_writes_the_configuration_it_ran_with(tmp_path: Path) -> None:
    from hil_sim.run_config import load_config

    out = tmp_path / "run"
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT,
                 "--set", "controller.switch_epsilon=0.006"]) == 0
    assert "run-config.toml" in _report(out)["outputs"]
    again = load_config(out / "run-config.toml")
    assert again.controller.switch_epsilon == 0.006 and again == load_config(None, [
        "scenario.duration_s=2.0", "controller.switch_epsilon=0.006"])


def test_the_live_line_labels_estimated_errors_when_there_is_no_truth(capsys: pytest.CaptureFixture[str]) -> None:
    from link.runtime.progress import Progress

    Progress(True, 10, "difftrack robot/wall", estimated=True).update(5, 10, 1.0, "AUTO", "full", 0.012, 0.003)
    Progress(True, 10, "difftrack realistic/sim").update(5, 10, 1.0, "AUTO", "full", 0.012, 0.003)
    err = capsys.readouterr().err
    assert "[ 50.0%]" in err and "pos_err(est) =  0.0120 m" in err and "pos_err=  0.0120 m" in err


def test_a_mission_run_is_labelled_as_the_mission_it_tracked_with_its_own_progress(tmp_path: Path) -> None:
    from hil_sim.harness import RunOptions, run
    from hil_sim.run_config import load_config
    from link.runtime.parts import build_loop, load_reference
    from link.runtime.report import summary_table

    config = load_config(None, ["scenario.duration_s=2.0"])
    loop = build_loop(config, load_reference(config))
    assert loop.set_mission(((1.0, 0.0), (1.0, 1.0), (0.0, 1.0))) is None
    result = run(config, RunOptions(plant="realistic", clock="sim", out_dir=tmp_path, progress=False, plot=True),
                 loop=loop)
    report = result.report
    assert report["reference"] == {"label": "mission (3 waypoints)", "steps": loop.reference.n_steps,
                                   "mission": True}
    assert report["status"]["outcome"] == "completed" and report["status"]["progress"] == 1.0
    assert report["status"]["reference_steps"] == loop.reference.n_steps != 40  # not the 2 s scenario's
    assert "mission (3 waypoints) / paper" in summary_table(report)


def test_two_sigterms_in_a_row_still_leave_a_whole_report(tmp_path: Path) -> None:
    # The signal handlers stay until report.json is written (atomically): a second SIGTERM while the
    # run winds down is one more request to stop, not the end of the process.
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "run", "--clock", "sim", "--no-progress",
                             "--no-plot", "--out", str(out), "--set", "scenario.duration_s=600",
                             "--set", "controller.period_s=0.01"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while (not (out / "trace.csv").exists() or (out / "trace.csv").stat().st_size < 200_000) \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    # Exit 4 (the operator's stop), or killed by the second SIGTERM once the report was out and the
    # handlers given back: either way the report is whole.
    assert proc.returncode in (4, -signal.SIGTERM), stdout + stderr
    report = _report(out)  # whole, valid JSON
    assert report["status"]["reason"] == "stopped by SIGTERM" and report["trace_rows"] > 300
    assert not list(out.glob(".*.tmp"))  # the atomic write left no temporary file


def test_a_run_whose_limits_clip_most_steps_says_so_in_its_summary_and_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # T = 1 ms with the poles made for 50 ms on the emulated drives: nearly every step clipped
    # (99.9 % when measured); the run used to say nothing of it
    out = tmp_path / "run"
    main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out),
          "--set", "controller.period_s=0.001", "--set", "scenario.duration_s=1"])
    limits = _report(out)["limits"]
    assert limits["warning"] is not None and "clipped" in limits["warning"]
    assert "WARNING: wheel limits" in capsys.readouterr().out
    # the default run at T = 0.05 s clips nothing and warns of nothing
    main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(tmp_path / "default"), *SHORT])
    assert _report(tmp_path / "default")["limits"]["warning"] is None
