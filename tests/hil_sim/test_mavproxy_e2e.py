"""MAVProxy as a real ground station for ``difftrack run --mavlink``: a person's session, end to end.

The run is the CLI's main job in its own process (realistic plant on the
virtual bus, wall clock); MAVProxy is a second process on a loopback port of
this test's own, driven through its stdin and gated on what it prints.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "link"))
from mavproxy_util import MavproxyProcess, free_udp_port, mavproxy_script  # noqa: E402

from link.mavlink import LocalOrigin, MavlinkConfig  # noqa: E402
from link.mavlink.param_table import DEFAULT_SPECS  # noqa: E402

pytestmark = [pytest.mark.wall,
              pytest.mark.skipif(mavproxy_script() is None, reason="mavproxy.py not installed")]


def _mission_file(path: Path, points: list[tuple[float, float]]) -> None:
    # MAVProxy scales every waypoint by 1e7 whatever its frame, so waypoints go
    # in a global frame, converted through the endpoint's published origin.
    cfg = MavlinkConfig()
    origin = LocalOrigin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
    lines = ["QGC WPL 110"]
    for seq, (north, east) in enumerate([(0.0, 0.0), *points]):
        lat, lon = origin.to_global(north, east)
        lines.append(f"{seq}\t{int(seq == 0)}\t{0 if seq == 0 else 3}\t16\t0\t0\t0\t0\t{lat:.9f}\t{lon:.9f}\t0\t1")
    path.write_text("\n".join(lines) + "\n")


def test_mavproxy_arms_flies_a_mission_in_auto_on_the_emulator_then_holds(tmp_path: Path) -> None:
    port = free_udp_port()
    out = tmp_path / "run"
    home = tmp_path / "home"
    home.mkdir()
    # The robot starts at (0, 0.1) heading pi/4 (the figure-eight's start plus
    # the default offset); the mission goes 1 m along x1, then 1 m along x2.
    points = [(1.0, 0.0), (1.0, 1.0)]
    _mission_file(home / "mission.txt", points)
    log = open(tmp_path / "run.out", "w")
    run = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "run", "--mavlink", f"udpout:127.0.0.1:{port}",
                            "--out", str(out), "--no-progress", "--no-plot", "--duration", "90",
                            "--set", "failsafe.encoder_timeout_s=0.3", "--set", "failsafe.heartbeat_timeout_s=0.6"],
                           stdout=log, stderr=subprocess.STDOUT)
    mp = MavproxyProcess(f"udpin:127.0.0.1:{port}", home)
    idle = lambda: None  # noqa: E731 - the vehicle runs in its own process
    try:
        assert mp.wait_for(["online system 1", "Mode HOLD"], 30, idle), mp.output
        # Every parameter of the table (the robot's default sections; the emulator runs the same).
        assert mp.wait_for([f"Received {len(DEFAULT_SPECS)} parameters"], 30, idle), mp.output
        mark = mp.mark()
        mp.send("param set CTL_EPS 0.006")
        mp.send("param fetch CTL_EPS")
        assert mp.wait_for(["CTL_EPS"], 10, idle, since=mark), mp.output
        mark = mp.mark()
        mp.send("arm throttle")
        assert mp.wait_for(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"], 15, idle, since=mark), mp.output
        mark = mp.mark()
        mp.send(f"wp load {home / 'mission.txt'}")
        assert mp.wait_for(["Sent all 3 waypoints"], 15, idle, since=mark), mp.output
        mark = mp.mark()
        mp.send("auto")
        assert mp.wait_for(["Mode AUTO"], 15, idle, since=mark), mp.output
        # MISSION_CURRENT moves on to the last waypoint (MAVProxy prints it), then
        # the vehicle announces the path's end.
        assert mp.wait_for(["waypoint 2", "AP: mission complete"], 60, idle, since=mark), mp.output
        mp.pump_for(1.0, idle)
        mark = mp.mark()
        mp.send("mode HOLD")
        assert mp.wait_for(["Mode HOLD"], 15, idle, since=mark), mp.output
        mp.pump_for(1.0, idle)
    finally:
        mp.close()
        if run.poll() is None:
            run.send_signal(signal.SIGINT)  # the run ends cleanly and writes its outputs
        try:
            rc = run.wait(timeout=30)
        except subprocess.TimeoutExpired:
            run.kill()
            run.wait()
            raise
        log.close()
    assert rc == 0, (tmp_path / "run.out").read_text()
    report = json.loads((out / "report.json").read_text())
    states = [e["to"] for e in report["events"] if e["from"] != e["to"]]
    assert states[:3] == ["ARMING", "HOLD", "AUTO"] and states[-1] == "HOLD", states
    # the change is in the report's parameter log: when, which parameter, which key, from what to what
    (change,) = report["mavlink"]["parameter_log"]
    assert (change["name"], change["key"], change["old"], change["new"]) == (
        "CTL_EPS", "controller.switch_epsilon", 0.005, 0.006)
    assert 0.0 < change["time_s"] < 90.0
    assert report["mavlink"]["param_changes"] == 1 and report["mavlink"]["mission_uploads"] == 1
    # The robot drove the mission: its true pose ended near the last waypoint.
    rows = (out / "trace.csv").read_text().splitlines()
    header = rows[0].split(",")
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert abs(float(last["x1_m"]) - 1.0) < 0.05 and abs(float(last["x2_m"]) - 1.0) < 0.05, last
    assert (out / "telemetry.tlog").stat().st_size > 0
