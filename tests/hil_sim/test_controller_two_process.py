"""``difftrack controller`` against ``difftrack emulator``: the deployed path in two processes.

The controller is the robot's runtime alone (no bench module is loaded, see
tests/link/runtime/test_layering.py); the emulator is the bench's, in its own
process on the interface-local udp bus, on a port of this test's own. The
controller draws no plot (a robot has no use for one); ``difftrack plot``
draws it afterwards from the run directory, as on a laptop.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

pytestmark = pytest.mark.wall

# Staleness timeouts widened: this test is about two processes working together,
# not about riding out a loaded CI machine's scheduling stalls.
COMMON = ["--set", "scenario.duration_s=4.0", "--set", "failsafe.encoder_timeout_s=0.3",
          "--set", "failsafe.heartbeat_timeout_s=0.6", "--set", "failsafe.max_consecutive_overruns=none"]


def test_controller_tracks_the_emulator_in_another_process_and_plots_later(tmp_path: Path,
                                                                          free_udp_port: int) -> None:
    bus = f"udp:{free_udp_port}"
    emu = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus, "--duration", "60",
                            *COMMON], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        out = tmp_path / "robot"
        ctl = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", bus, "--arm-auto",
                              "--no-progress", "--out", str(out), *COMMON],
                             capture_output=True, text=True, timeout=60)
    finally:
        emu.send_signal(signal.SIGTERM)
        _, emu_err = emu.communicate(timeout=20)
    assert ctl.returncode == 0, ctl.stdout + ctl.stderr
    assert "estimated: odometry" in ctl.stdout
    report = json.loads((out / "report.json").read_text())
    assert (report["plant"], report["clock"], report["bus"], report["completed"]) == ("robot", "wall", bus, True)
    assert report["tracking"] is None
    # 4 s at T = 0.05 s is 80 steps of the reference, driven to its end: time scaling slows its
    # clock while the robot joins from the default 0.1 m lateral offset, so more cycles track it.
    assert report["status"]["outcome"] == "completed" and report["status"]["progress"] == 1.0
    assert report["status"]["reference_steps"] == 80 and report["steps"] >= 80
    est = report["estimated_tracking"]
    assert est["max_position_error_m"] < 0.15 and est["rms_cross_track_error_m"] < 0.05
    assert report["can"]["frames_rejected"] == 0 and report["can"]["frames_tx"] > 0
    assert "plot.png" not in report["outputs"] and not (out / "plot.png").exists()
    assert "done; frames rx" in emu_err
    # The robot recorded run.mcap: every frame of can.log, its estimate, no truth (a robot has none).
    with open(out / "run.mcap", "rb") as f:
        counts = Counter(c.topic for _s, c, _m in make_reader(f).iter_messages())
    assert counts["/can"] == report["can"]["log_records"] and counts["/pose/estimate"] == report["trace_rows"]
    assert "/pose/true" not in counts and report["recording"]["dropped"] == 0

    drawn = subprocess.run([sys.executable, "-m", "hil_sim.cli", "plot", str(out)], capture_output=True,
                           text=True, timeout=120)
    assert drawn.returncode == 0, drawn.stderr
    assert (out / "plot.png").stat().st_size > 10_000


def test_a_failsafe_is_on_the_controllers_stderr_while_it_runs_stamped_with_the_cycle_that_tripped(
        tmp_path: Path, free_udp_port: int) -> None:
    # The emulator ends itself 3 s after it starts (as if its process died): the controller's drives
    # fall silent, the supervisor trips, and the console says so at once, not when the process ends
    # (it holds in FAILSAFE until --duration 4 ends it, several seconds later).
    bus = f"udp:{free_udp_port}"
    emu = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus, "--duration", "3",
                            *COMMON], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out = tmp_path / "robot"
    ctl = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", bus, "--arm-auto",
                            "--duration", "4", "--out", str(out), *COMMON],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen_running: list[str] = []
    try:
        assert ctl.stderr is not None
        for line in ctl.stderr:
            if " TRIGGER " in line and ctl.poll() is None:
                seen_running.append(line.rstrip("\n"))
        ctl.wait(timeout=60)
    finally:
        for p in (ctl, emu):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=20)
    report = json.loads((out / "report.json").read_text())
    trip = next(e for e in report["events"] if e["to"] == "FAILSAFE")
    assert report["status"]["outcome"] == "failsafe" and ctl.returncode == 1
    # The first trigger line names the report's first trigger and carries the tripping cycle's run time.
    assert seen_running, trip
    assert f"t={trip['time_s']:8.3f} TRIGGER" in seen_running[0], (seen_running, trip)
    assert f" {trip['triggers'][0]}: " in seen_running[0], (seen_running, trip)
