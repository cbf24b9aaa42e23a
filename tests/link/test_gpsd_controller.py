"""``difftrack controller`` reading a real gpsd fed by ``difftrack emulator`` in its own process: the GPS path.

emulator (its own process, ``--bus udp:PORT``) -> NMEA datagrams -> gpsd
(``udp://127.0.0.1:PORT``, a JSON port of this test's own) -> the
controller's gpsd reader -> the fusion; the emulator's gyro as HIGHRES_IMU
over MAVLink to the controller's ``[imu]`` link; a ground station (pymavlink
on a port of its own) sees GPS_RAW_INT. The true error is scored afterwards
from the emulator's ``truth.csv`` (:func:`hil_sim.truth_file.true_tracking`).
Wall clock, several processes: few, and tolerant of a loaded machine.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from gpsd_util import free_port, gpsd_udp, require
from pymavlink import mavutil  # type: ignore[import-untyped]

from hil_sim.truth_file import true_tracking

pytestmark = pytest.mark.wall

# The robot 2 % / 1 % off in its wheel radii and 3 % in its track width: odometry alone drifts.
MODEL_ERROR = ["--set", "emulator.wheel_radius_scale=[1.02,0.99]", "--set", "emulator.track_width_scale=1.03"]
# Staleness widened: this is about processes working together, not a loaded machine's stalls.
LENIENT = ["--set", "scenario.duration_s=8.0", "--set", "failsafe.encoder_timeout_s=0.3",
           "--set", "failsafe.heartbeat_timeout_s=0.6", "--set", "failsafe.max_consecutive_overruns=none"]


@dataclasses.dataclass(frozen=True)
class Ports:
    bus: int
    gpsd: int
    nmea: int
    imu: int
    gcs: int


def _ports(bus: int) -> Ports:
    return Ports(bus, free_port(), free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM),
                 free_port(socket.SOCK_DGRAM))


def _controller_args(p: Ports, out: Path, *extra: str, gyro: bool = True) -> list[str]:
    return [sys.executable, "-m", "hil_sim.cli", "controller", "--bus", f"udp:{p.bus}", "--arm-auto",
            "--no-progress", "--out", str(out), "--mavlink", f"udpout:127.0.0.1:{p.gcs}", *LENIENT,
            "--set", "localisation.enabled=true", "--set", f"localisation.gyro={str(gyro).lower()}",
            "--set", "gnss.enabled=true", "--set", f"gnss.port={p.gpsd}",
            "--set", f"imu.url=udpin:127.0.0.1:{p.imu}", *extra]


def _emulator(p: Ports, tmp: Path, duration_s: float) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", f"udp:{p.bus}", "--duration", str(duration_s),
         "--truth", str(tmp / "truth.csv"), *LENIENT, *MODEL_ERROR,
         "--set", "emulator_gnss.enabled=true", "--set", f"emulator_gnss.udp_port={p.nmea}",
         "--set", "emulator_imu.enabled=true", "--set", f"emulator_imu.url=udpout:127.0.0.1:{p.imu}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen[str]) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    return err


def test_the_controller_fuses_gpsd_fixes_and_the_gyro_and_reports_gps_raw_int(tmp_path: Path,
                                                                             free_udp_port: int) -> None:
    require("gpsd")
    p = _ports(free_udp_port)
    out = tmp_path / "robot"
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{p.gcs}", source_system=255)
    with gpsd_udp(p.gpsd, p.nmea, tmp_path):
        emu = _emulator(p, tmp_path, 90.0)
        try:
            ctl = subprocess.Popen(_controller_args(p, out, "--duration", "11"), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
            raw = None
            deadline = time.monotonic() + 60.0
            while ctl.poll() is None and time.monotonic() < deadline:
                msg = gcs.recv_match(type="GPS_RAW_INT", blocking=True, timeout=0.5)
                if msg is not None and msg.fix_type == 6:
                    raw = msg
            log, _ = ctl.communicate(timeout=60)
        finally:
            _stop(emu)
            gcs.close()
    assert ctl.returncode == 0, log[-2500:]
    report = json.loads((out / "report.json").read_text())
    loc = report["localisation"]
    gpsd, imu = loc["sources"]["gpsd"], loc["sources"]["imu"]
    # The 8 s reference ends before the 11 s cap: completed. About 9 s of the run at 5 Hz: some 45
    # fixes; at least half taken and fused, whatever the load.
    assert gpsd["taken"] >= 25 and gpsd["connects"] >= 1 and loc["fused"] >= 20
    assert imu["taken"] >= 500 and loc["gyro"]["fused"] >= 100
    # GPS_RAW_INT: RTK fixed (6) about the origin HOME_POSITION publishes (the default CMAC field).
    assert raw is not None and abs(raw.lat - round(-35.363262e7)) < 2000 and abs(raw.lon - round(149.165237e7)) < 2000
    truth = true_tracking(out, tmp_path / "truth.csv")
    assert truth["rms_cross_track_error_m"] < 0.04


def test_gpsd_killed_mid_run_fires_the_pose_failsafe_and_the_outputs_stay_whole(tmp_path: Path,
                                                                               free_udp_port: int) -> None:
    require("gpsd")
    p = _ports(free_udp_port)
    out = tmp_path / "robot"
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{p.gcs}", source_system=255)
    # The gyro off: the GPS is the run's only external source, so when gpsd dies nothing comes.
    args = _controller_args(p, out, "--duration", "14", gyro=False)   # pose_timeout_s 1.0 s, pose_action continue
    with gpsd_udp(p.gpsd, p.nmea, tmp_path) as gpsd:
        emu = _emulator(p, tmp_path, 90.0)
        try:
            ctl = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not (out / "trace.csv").exists():
                time.sleep(0.1)
            time.sleep(4.0)
            os.killpg(gpsd.pid, signal.SIGKILL)      # gpsd gone mid-run
            log, _ = ctl.communicate(timeout=90)
        finally:
            _stop(emu)
            gcs.close()
    assert (out / "report.json").exists(), log[-3000:]
    report = json.loads((out / "report.json").read_text())
    fired = [t for e in report["events"] for t in e.get("triggers", [])]
    assert "pose_source_stale" in fired, log
    assert report["localisation"]["sources"]["gpsd"]["events"]["closed"] + \
        report["localisation"]["sources"]["gpsd"]["events"]["refused"] >= 1
    # The outputs whole: every file the report lists is there, the trace has its rows.
    assert all((out / name).exists() for name in report["outputs"])
    rows = (out / "trace.csv").read_text().splitlines()
    assert len(rows) - 1 == report["trace_rows"] > 40
