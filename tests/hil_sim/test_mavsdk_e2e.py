"""MAVSDK, a second real ground station, against ``difftrack run --mavlink``: a session end to end.

The vehicle is the CLI's main job in its own process (realistic plant on the
virtual bus, wall clock) with the deployed bridge and the real supervisor;
MAVSDK-Python 4.1.0 (the native binding, ``libcmavsdk``) connects to it on a
loopback port of this test's own. Every wait has a deadline and returns as
soon as its condition holds; the staleness timeouts are widened as in the
MAVProxy test, for a loaded machine.

What is asserted, and what is not
---------------------------------
MAVSDK picks its conventions from the HEARTBEAT's autopilot field. The
vehicle presents itself as an ArduPilot-compatible rover, so MAVSDK
encodes integer parameters C-cast, sends ArduRover mode numbers for
``hold()``, ``start_mission()`` and ``offboard.start()``, and expects item
0 of a raw mission to be home. The test uses those calls, but judges the
vehicle by what the vehicle says: the mode in its HEARTBEAT (read through
``mavlink_direct``), its STATUSTEXTs, its report, the true pose in its
trace. MAVSDK's own names and encodings are kept out of the assertions:
its flight-mode enum is PX4's (GUIDED shows as OFFBOARD, AUTO as MISSION),
``hold()`` and ``start_mission()`` send PX4's main/sub-mode pairs to any
autopilot other than ArduPilot, and its mission progress counts differently
from MISSION_CURRENT; none of that is the vehicle's behaviour.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK-Python (mavsdk) is not installed")

from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.logging import log_subscribe, log_unsubscribe  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityBodyYawspeed  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

from link.mavlink import DEFAULT_SPECS, MODE_AUTO, MODE_GUIDED, MODE_HOLD, LocalOrigin, MavlinkConfig  # noqa: E402

pytestmark = pytest.mark.wall

#: The mission's 3 waypoints (north, east) in metres: from the start (0, 0.1) heading pi/4,
#: turns of 35-60 deg that the default 0.3 m corners pass within 2.3 cm (a path that dropped
#: the first waypoint would pass 13.8 cm from it).
WAYPOINTS = [(0.6, 0.5), (1.2, 0.6), (1.6, 1.1)]
GUIDED_TARGET = (1.0, 1.5)


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _until(condition: Callable[[], bool], timeout_s: float, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step_s)
    return condition()


class Session:
    """MAVSDK's plugins on the first autopilot it finds, and what the vehicle says (modes, texts)."""

    def __init__(self, port: int) -> None:
        self.log: list[str] = []
        log_subscribe(lambda level, message, file, line: bool(self.log.append(message)) or True)
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = self.mavsdk.first_autopilot(60.0)
        assert system is not None, self.log[-20:]
        self.system = system
        self.telemetry, self.param, self.action = Telemetry(system), Param(system), Action(system)
        self.mission, self.offboard, self.direct = MissionRaw(system), Offboard(system), MavlinkDirect(system)
        self.texts: list[str] = []
        self.modes: list[int] = []  # HEARTBEAT.custom_mode as the vehicle sends it
        self.telemetry.subscribe_status_text(lambda st, _: self.texts.append(st.text))
        self.direct.subscribe_message("HEARTBEAT", lambda m, _: self._heartbeat(m))

    def _heartbeat(self, msg: Any) -> None:
        if msg.system_id == 1 and msg.component_id == 1:
            self.modes.append(int(json.loads(msg.fields_json)["custom_mode"]))

    def mode(self) -> int | None:
        return self.modes[-1] if self.modes else None

    def said(self, start: str, since: int = 0) -> bool:
        return any(t.startswith(start) for t in self.texts[since:])

    def north_east(self) -> tuple[float, float]:
        p = self.telemetry.position_velocity_ned().position
        return p.north_m, p.east_m

    def speed(self) -> float:
        v = self.telemetry.position_velocity_ned().velocity
        return math.hypot(v.north_m_s, v.east_m_s)

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG through ``mavlink_direct``; the final COMMAND_ACK's result."""
        fields = {"target_system": 1, "target_component": 1, "command": command, "confirmation": 0,
                  **{f"param{i + 1}": (params[i] if i < len(params) else 0.0) for i in range(7)}}
        ack = self.direct.send_command(MavlinkMessage("COMMAND_LONG", 0, 0, 1, 1, json.dumps(fields)))
        return int(json.loads(ack.fields_json)["result"])

    def close(self) -> None:
        self.mavsdk.destroy()
        log_unsubscribe()


@pytest.fixture
def vehicle(tmp_path: Path) -> Iterator[tuple[int, Path, subprocess.Popen[bytes]]]:
    port = _free_udp_port()
    out = tmp_path / "run"
    log = open(tmp_path / "run.out", "wb")  # noqa: SIM115 - closed below
    run = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "run", "--mavlink", f"udpout:127.0.0.1:{port}",
                            "--out", str(out), "--no-progress", "--no-plot", "--duration", "150",
                            "--set", "failsafe.encoder_timeout_s=0.3", "--set", "failsafe.heartbeat_timeout_s=0.6"],
                           stdout=log, stderr=subprocess.STDOUT)
    try:
        yield port, out, run
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)  # the run ends cleanly and writes its outputs
        try:
            run.wait(timeout=30)
        except subprocess.TimeoutExpired:
            run.kill()
            run.wait()
        log.close()


def _mission_items(origin: LocalOrigin) -> list[MissionItem]:
    """Home as item 0 (what an ArduPilot vehicle expects of a raw mission), then the waypoints."""
    items = []
    for seq, (north, east) in enumerate([(0.0, 0.0), *WAYPOINTS]):
        lat, lon = origin.to_global(north, east)
        items.append(MissionItem(seq, 6 if seq else 0, 16, int(seq == 0), 1, 0.0, 0.0, 0.0, math.nan,
                                 int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, 0))  # frame 6: GLOBAL_REL_ALT_INT
    return items


def test_mavsdk_connects_tunes_arms_flies_a_mission_holds_and_drives_guided(
        vehicle: tuple[int, Path, subprocess.Popen[bytes]]) -> None:
    port, out, run = vehicle
    cfg = MavlinkConfig()
    origin = LocalOrigin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
    s = Session(port)
    try:
        assert s.system.autopilot_type() is Autopilot.ARDUPILOT  # the identity the HEARTBEAT claims
        # telemetry: armable (SYS_STATUS PREARM_CHECK), home, a position on the map (GLOBAL_POSITION_INT)
        assert _until(lambda: s.telemetry.health().is_armable, 20), s.log[-20:]
        assert _until(lambda: s.telemetry.health().is_home_position_ok, 20)
        home = s.telemetry.home()
        assert (home.latitude_deg, home.longitude_deg) == pytest.approx((origin.lat_deg, origin.lon_deg), abs=1e-7)
        lat, lon = origin.to_global(0.0, 0.1)  # the robot's start: the figure-eight's plus the 0.1 m offset
        assert _until(lambda: math.isfinite(s.telemetry.position().latitude_deg), 10)
        pos = s.telemetry.position()
        assert (pos.latitude_deg, pos.longitude_deg) == pytest.approx((lat, lon), abs=2e-7)
        assert _until(lambda: s.mode() == MODE_HOLD, 10)
        # all parameters, by their types
        params = s.param.get_all_params()
        ints = {p.name for p in params.int_params}
        floats = {p.name for p in params.float_params}
        assert ints == {spec.name for spec in DEFAULT_SPECS if spec.kind != "float"}
        assert floats == {spec.name for spec in DEFAULT_SPECS if spec.kind == "float"}
        # set and read back a float and an integer
        s.param.set_param_float("CTL_EPS", 0.0125)
        assert s.param.get_param_float("CTL_EPS") == pytest.approx(0.0125, rel=1e-7)  # a float32
        s.param.set_param_int("FS_OVERRUNS", 7)
        assert s.param.get_param_int("FS_OVERRUNS") == 7
        # arm: the ACK waits for the drives
        s.action.arm()
        assert _until(lambda: s.telemetry.armed(), 10)
        # a raw mission of home + 3 waypoints, flown in AUTO
        s.mission.upload_mission(_mission_items(origin))
        mark = len(s.texts)
        s.mission.start_mission()
        assert _until(lambda: s.mode() == MODE_AUTO, 10), s.modes[-5:]
        assert _until(lambda: s.said("mission complete", mark), 60), s.texts[mark:]
        # hold
        s.action.hold()
        assert _until(lambda: s.mode() == MODE_HOLD, 10)
        # GUIDED through MAVSDK's offboard: a velocity setpoint (body frame), streamed at 20 Hz
        s.offboard.set_velocity_body(VelocityBodyYawspeed(0.3, 0.0, 0.0, 0.0))
        s.offboard.start()
        assert _until(lambda: s.mode() == MODE_GUIDED, 10)
        assert _until(lambda: abs(s.speed() - 0.3) < 0.03, 5), s.speed()
        # ... then a position setpoint: behind the robot, so it turns to face it, then drives there
        s.offboard.set_position_ned(PositionNedYaw(*GUIDED_TARGET, 0.0, 0.0))
        target_reached = _until(lambda: math.dist(s.north_east(), GUIDED_TARGET) < 0.05 and s.speed() < 0.01, 30)
        assert target_reached, (s.north_east(), s.speed())
        s.offboard.stop()
        assert _until(lambda: s.mode() == MODE_HOLD, 10)
        # the setpoint timeout: GUIDED, one velocity setpoint, and nothing after it
        assert s.command(176, 1, MODE_GUIDED) == 0  # DO_SET_MODE GUIDED: ACCEPTED
        assert _until(lambda: s.mode() == MODE_GUIDED, 10)
        mark = len(s.texts)
        setpoint = {"time_boot_ms": 0, "target_system": 1, "target_component": 1, "coordinate_frame": 8,
                    "type_mask": 4039, "x": 0, "y": 0, "z": 0, "vx": 0.3, "vy": 0, "vz": 0, "afx": 0, "afy": 0,
                    "afz": 0, "yaw": 0, "yaw_rate": 0}  # BODY_NED velocity only, as MAVProxy's "velocity"
        s.direct.send_message(MavlinkMessage("SET_POSITION_TARGET_LOCAL_NED", 0, 0, 1, 1, json.dumps(setpoint)))
        assert _until(lambda: s.speed() > 0.1, 5), s.speed()
        assert _until(lambda: s.said("guided setpoint timed out", mark), 10), s.texts[mark:]
        assert _until(lambda: s.speed() < 0.01, 5), s.speed()
        assert s.mode() == MODE_GUIDED  # stopped, still in GUIDED (ArduPilot Rover's behaviour)
    finally:
        s.close()
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
        run.wait(timeout=30)
    report = json.loads((out / "report.json").read_text())
    log = [(c["name"], c["old"], c["new"]) for c in report["mavlink"]["parameter_log"]]
    assert ("CTL_EPS", 0.005, 0.0125) in log and ("FS_OVERRUNS", 3, 7) in log
    assert report["mavlink"]["mission_uploads"] == 1 and report["mavlink"].get("internal_errors", 0) == 0
    # the true pose (the emulator's) passed within 5 cm of each waypoint
    rows = (out / "trace.csv").read_text().splitlines()
    header = rows[0].split(",")
    ix, iy = header.index("x1_m"), header.index("x2_m")
    truth = [(float(r.split(",")[ix]), float(r.split(",")[iy])) for r in rows[1:]]
    for point in WAYPOINTS:
        closest = min(math.dist(p, point) for p in truth)
        assert closest < 0.05, (point, closest)
