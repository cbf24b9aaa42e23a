"""MAVProxy, a real ground station none of us wrote, against the endpoint.

MAVProxy runs as a subprocess on a loopback port of the test's own, driven
through its stdin and gated on its output (reference B2, option 1); a small
stand-in for the firmware loop services the endpoint meanwhile and confirms
arming only after simulated drives do. Every wait has a deadline and returns
as soon as the text appears. MAVProxy's exit status is always 1: not
asserted. MAVProxy announces a mode change at most every 2 s, which is
most of this file's run time.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavproxy_util import MavproxyProcess, default_sections, free_udp_port, mavproxy_script

from link.mavlink import (
    MODE_GUIDED, MODE_HOLD, ArmDisarm, CommandResult, GuidedSetpoint, MavlinkConfig, MavlinkEndpoint,
    MissionUploaded, ParameterTable, SectionStore, SetMode, VehicleStatus, key_from_passphrase,
)
from link.mavlink.mission import EARTH_RADIUS_M

pytestmark = pytest.mark.skipif(mavproxy_script() is None, reason="MAVProxy (mavproxy.py) is not installed")

DRIVE_CONFIRM_S = 0.3  # the stand-in drives report CLOSED_LOOP_CONTROL this long after the request
ARMED = re.compile(r"(?<!DIS)ARMED")
# MAVProxy truncates lat/lon to 1e-7 deg when it builds MISSION_ITEM_INT: up to 1e-7 * pi/180 * R = 1.1 cm
DEG_E7_M = 1e-7 * math.pi / 180.0 * EARTH_RADIUS_M


class StandInLoop:
    """What the firmware loop does with the endpoint, minus the control law."""

    def __init__(self, endpoint: MavlinkEndpoint) -> None:
        self.endpoint = endpoint
        self.armed = False
        self.mode = MODE_HOLD
        self.t0 = time.monotonic()
        self.requests: list[object] = []
        self.arm_confirmed_s: float | None = None
        self._arming: list[tuple[float, ArmDisarm]] = []

    def pump(self) -> None:
        now = time.monotonic() - self.t0
        for request in self.endpoint.service(now, VehicleStatus(armed=self.armed, mode=self.mode)):
            self.requests.append(request)
            if isinstance(request, ArmDisarm):
                self._arming.append((now + DRIVE_CONFIRM_S, request))
            elif isinstance(request, SetMode):
                self.mode = request.mode
                self.endpoint.complete_command(request, CommandResult.ACCEPTED)
        for due, request in list(self._arming):
            if now >= due:  # the drives confirmed closed loop
                self._arming.remove((due, request))
                self.armed = request.arm
                self.arm_confirmed_s = now
                self.endpoint.complete_command(request, CommandResult.ACCEPTED)


@pytest.fixture
def vehicle(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[tuple[StandInLoop, SectionStore, int]]:
    passphrase: str | None = getattr(request, "param", None)
    key_path = None
    if passphrase is not None:
        key_path = tmp_path / "signing.key"
        key_path.write_text(key_from_passphrase(passphrase).hex() + "\n")
    port = free_udp_port()
    store = SectionStore(default_sections())
    cfg = MavlinkConfig(url=f"udpout:127.0.0.1:{port}", signing_key_path=str(key_path) if key_path else None)
    endpoint = MavlinkEndpoint(cfg, ParameterTable.from_sections(store.sections), apply_params=store.apply)
    try:
        yield StandInLoop(endpoint), store, port
    finally:
        endpoint.close()


@pytest.fixture
def home(tmp_path: Path) -> Path:
    path = tmp_path / "home"
    path.mkdir()
    return path


def _run(port: int, home: Path, cmds: list[str]) -> MavproxyProcess:
    return MavproxyProcess(f"udpin:127.0.0.1:{port}", home, cmds=cmds)


def write_mission(path: Path, endpoint: MavlinkEndpoint, points: list[tuple[float, float]]) -> None:
    """A QGC WPL 110 file: home, then waypoints in GLOBAL_RELATIVE_ALT (frame 3)."""
    lines = ["QGC WPL 110"]
    for seq, (north, east) in enumerate([(0.0, 0.0)] + points):
        lat, lon = endpoint.origin.to_global(north, east)
        frame = 0 if seq == 0 else 3
        lines.append(f"{seq}\t{int(seq == 0)}\t{frame}\t16\t0\t0\t0\t0\t{lat:.9f}\t{lon:.9f}\t0\t1")
    path.write_text("\n".join(lines) + "\n")


def test_mavproxy_full_session(vehicle: tuple[StandInLoop, SectionStore, int], home: Path) -> None:
    loop, store, port = vehicle
    count = len(loop.endpoint.params)
    mp = _run(port, home, [])  # param FTP left on: the endpoint's NAK must make it fall back fast
    try:
        assert mp.wait_for(["online system 1", "Mode HOLD"], 20, loop.pump), mp.output
        assert mp.wait_for([f"Received {count} parameters"], 20, loop.pump), mp.output
        assert loop.endpoint.counters["ftp_naks"] >= 1

        new_eps = 0.0125  # printed by MAVProxy's watch as %f
        mp.send("param watch CTL_EPS")
        mp.send(f"param set CTL_EPS {new_eps}")
        assert mp.wait_for([f"> CTL_EPS={new_eps:f}"], 10, loop.pump), mp.output
        assert store.sections["controller"].switch_epsilon == new_eps

        mark = mp.mark()
        mp.send("param set CTL_EPS 5")
        assert mp.wait_for(["AP: CTL_EPS: out of range"], 10, loop.pump, since=mark), mp.output
        assert store.sections["controller"].switch_epsilon == new_eps

        mark = mp.mark()
        mp.send("arm throttle")
        assert mp.wait_for(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"], 15, loop.pump, since=mark), mp.output
        after = mp.output[mark:]
        # the ACK waited for the drives: IN_PROGRESS first, ACCEPTED only after confirmation
        assert after.index("COMPONENT_ARM_DISARM: IN_PROGRESS") < after.index("COMPONENT_ARM_DISARM: ACCEPTED")
        assert loop.arm_confirmed_s is not None and loop.armed

        points = [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
        mission = home / "mission.txt"
        write_mission(mission, loop.endpoint, points)
        mark = mp.mark()
        mp.send(f"wp load {mission}")
        assert mp.wait_for([f"Sent all {len(points) + 1} waypoints", "Got MISSION_ACK: TYPE_MISSION: ACCEPTED"],
                           10, loop.pump, since=mark), mp.output
        uploads = [r for r in loop.requests if isinstance(r, MissionUploaded)]
        assert len(uploads) == 1 and len(uploads[0].waypoints) == len(points)
        for got, want in zip(uploads[0].waypoints, points):
            assert got == pytest.approx(want, abs=DEG_E7_M)

        mark = mp.mark()
        mp.send("auto")
        assert mp.wait_for(["Mode AUTO"], 10, loop.pump, since=mark), mp.output
        mark = mp.mark()
        mp.send("mode GUIDED")
        assert mp.wait_for(["Mode GUIDED"], 10, loop.pump, since=mark), mp.output
        mp.send("velocity 0.5 0 0")
        mp.pump_for(0.5, loop.pump)
        guided = [r for r in loop.requests if isinstance(r, GuidedSetpoint)]
        assert guided and guided[-1].speed_mps == pytest.approx(0.5)
        mark = mp.mark()
        mp.send("mode HOLD")
        assert mp.wait_for(["Mode HOLD"], 10, loop.pump, since=mark), mp.output
        assert loop.mode == MODE_HOLD and MODE_GUIDED in [r.mode for r in loop.requests if isinstance(r, SetMode)]
    finally:
        mp.close()
    assert loop.endpoint.counters.get("internal_errors", 0) == 0


@pytest.mark.parametrize("vehicle", ["right-passphrase"], indirect=True)
def test_mavproxy_wrong_signing_key_gets_no_params_and_cannot_arm(
        vehicle: tuple[StandInLoop, SectionStore, int], home: Path) -> None:
    loop, _, port = vehicle
    mp = _run(port, home, ["set param_ftp false", "signing key wrong-passphrase"])
    try:
        # MAVProxy accepts our signed downlink (allow_unsigned), so it sees the vehicle...
        assert mp.wait_for(["online system 1"], 20, loop.pump), mp.output
        mp.send("arm throttle")
        mp.pump_for(6.0, loop.pump)  # params are normally in ~1 s, the arm ACK in DRIVE_CONFIRM_S
        # ...but every request it signs with the wrong key is dropped
        assert "Received" not in mp.output and not ARMED.search(mp.output), mp.output
    finally:
        mp.close()
    assert not any(isinstance(r, ArmDisarm) for r in loop.requests) and not loop.armed
    assert loop.endpoint.counters["signing_rejected"] > 0


@pytest.mark.parametrize("vehicle", ["right-passphrase"], indirect=True)
def test_mavproxy_right_signing_key_gets_params_and_arms(
        vehicle: tuple[StandInLoop, SectionStore, int], home: Path) -> None:
    loop, _, port = vehicle
    mp = _run(port, home, ["set param_ftp false", "signing key right-passphrase"])
    try:
        assert mp.wait_for([f"Received {len(loop.endpoint.params)} parameters"], 20, loop.pump), mp.output
        mp.send("arm throttle")
        assert mp.wait_for(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"], 15, loop.pump), mp.output
    finally:
        mp.close()
    assert loop.endpoint.counters["signed_good"] > 0


def test_mavproxy_over_tcp_sees_vehicle_and_parameters(home: Path) -> None:
    store = SectionStore(default_sections())
    endpoint = MavlinkEndpoint(MavlinkConfig(url="tcpin:127.0.0.1:0"),
                               ParameterTable.from_sections(store.sections), apply_params=store.apply)
    loop = StandInLoop(endpoint)
    port = endpoint.transport.port  # type: ignore[attr-defined]
    mp = MavproxyProcess(f"tcp:127.0.0.1:{port}", home, cmds=["set param_ftp false"])
    try:
        assert mp.wait_for(["online system 1", "Mode HOLD", f"Received {len(endpoint.params)} parameters"],
                           20, loop.pump), mp.output
    finally:
        mp.close()
        endpoint.close()
