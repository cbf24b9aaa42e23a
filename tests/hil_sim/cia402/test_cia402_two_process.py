"""``difftrack controller --set drives.protocol=cia402`` against ``difftrack emulator --drives cia402``: the
deployed path on CANopen in two processes, on the interface-local udp bus on a port of this test's own.

The controller brings both drives up (NMT, SDO), passes its pre-flight, arms them through the 402 state
machine and follows the scenario to its end; udp loops every frame back to its sender, which the port
recognises as its own.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.wall

# As tests/hil_sim/test_controller_two_process.py: staleness timeouts widened for a loaded machine, and the
# bring-up's SDO time-out too; no phase lock (the drives sample on the loop's own SYNC: no stream to lock to).
COMMON = ["--set", "drives.protocol=cia402", "--set", "scenario.duration_s=4.0",
          "--set", "failsafe.encoder_timeout_s=0.3", "--set", "failsafe.heartbeat_timeout_s=0.6",
          "--set", "failsafe.max_consecutive_overruns=none", "--set", "loop.sample_sync=none",
          "--set", "cia402.sdo_timeout_s=2.0"]


def test_the_controller_brings_up_checks_arms_and_drives_canopen_drives_in_another_process(
        tmp_path: Path, free_udp_port: int) -> None:
    bus = f"udp:{free_udp_port}"
    emu = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "emulator", "--drives", "cia402", "--bus", bus,
                            "--duration", "90", *COMMON[2:]], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
    try:
        out = tmp_path / "robot"
        ctl = subprocess.run([sys.executable, "-m", "link.runtime.main", "--bus", bus, "--arm-auto",
                              "--no-progress", "--out", str(out), *COMMON],
                             capture_output=True, text=True, timeout=90)
    finally:
        emu.send_signal(signal.SIGTERM)
        _, emu_err = emu.communicate(timeout=20)
    assert ctl.returncode == 0, ctl.stdout + ctl.stderr
    assert "serving two emulated CiA 402 drives" in emu_err
    report = json.loads((out / "report.json").read_text())
    assert (report["plant"], report["completed"], report["status"]["outcome"]) == ("robot", True, "completed")
    # 16 checks: 8 per drive (identity, mode, PDO mapping, heartbeat, watchdog, units, errors, node ids).
    checks = report["preflight"]["checks"]
    assert report["preflight"]["ok"] and len(checks) == 16 and all(c["ok"] for c in checks)
    assert report["estimated_tracking"]["rms_cross_track_error_m"] < 0.05
    can = report["can"]
    assert can["frames_rejected"] == 0 and can["frames_echo"] > 0  # udp loops our own frames back
    assert [report["cia402"][side]["state"] for side in ("left", "right")] == ["OPERATION ENABLED"] * 2
