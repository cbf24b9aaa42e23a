"""The endpoint under pressure: who may command, floods of input, STATUSTEXT order, and what it streams.

A loopback pymavlink ground station and the real endpoint, in simulated time
(``mavproxy_util.Bench``). A second ground station sends from another port
to the endpoint's address; the endpoint's replies go to the first (udpout
has one destination), so the second is judged by what the endpoint did.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest
from mavproxy_util import Bench, LoopbackGcs, default_sections
from pymavlink.dialects.v20 import all as M

from link.mavlink import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    ArmDisarm,
    CommandResult,
    Estop,
    ParameterTable,
    SectionStore,
    SetMode,
    Severity,
    StatusEvent,
    VehicleStatus,
)


@pytest.fixture
def store() -> SectionStore:
    return SectionStore(default_sections())


def _bench(store: SectionStore, **cfg: Any) -> Bench:
    b = Bench(ParameterTable.from_sections(store.sections), apply=store.apply, cfg_changes=cfg)
    b.connect()
    return b


@pytest.fixture
def bench(store: SectionStore) -> Iterator[Bench]:
    b = _bench(store)
    yield b
    counters = b.endpoint.counters
    b.close()
    assert counters.get("handler_errors", 0) == 0 and counters.get("internal_errors", 0) == 0


def _command(gcs: LoopbackGcs, cmd: int, *params: float) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    gcs.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))


def _texts(bench: Bench) -> list[str]:
    return [t.text for t in bench.gcs.of_type("STATUSTEXT")]


def _heartbeat(gcs: LoopbackGcs) -> None:
    gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))


def _second_gcs(bench: Bench) -> LoopbackGcs:
    other = LoopbackGcs(sysid=254, compid=190)
    other.peer = bench.gcs.peer  # it found the vehicle's address (a second MAVProxy, a script)
    return other


def _arm_from_first(bench: Bench) -> None:
    _heartbeat(bench.gcs)
    _command(bench.gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    request = bench.step(1)[0]
    assert isinstance(request, ArmDisarm) and request.arm
    bench.endpoint.complete_command(request, CommandResult.ACCEPTED)
    bench.status = VehicleStatus(armed=True, mode=MODE_HOLD)
    bench.step(2)
    assert bench.endpoint.in_control == (255, 190)


# --- only the ground station that armed may command (signing off) -------------


def test_second_unsigned_gcs_cannot_disarm_change_modes_or_switch_the_wheel_limits_off(
        bench: Bench, store: SectionStore) -> None:
    _arm_from_first(bench)
    other = _second_gcs(bench)
    try:
        limit = store.sections["robot"].max_wheel_speed_radps
        other.send(M.MAVLink_param_set_message(1, 1, b"RBT_SPD_MAX", 0.0, M.MAV_PARAM_TYPE_REAL32))  # 0 = no limit
        _command(other, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_AUTO)
        _command(other, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        other.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
        assert bench.step(2) == []  # nothing reached the loop
        assert store.sections["robot"].max_wheel_speed_radps == limit and store.generation == 0
        assert not bench.gcs.of_type("MISSION_REQUEST_INT")  # the upload never started
        assert bench.endpoint.counters["commands_not_in_control"] == 4
        assert any("254/190 refused: 255/190 in control" in t for t in _texts(bench))
        # anyone may stop the robot
        _command(other, M.MAV_CMD_DO_FLIGHTTERMINATION, 1)
        assert [type(r) for r in bench.step(1)] == [Estop]
        # the station in control still commands
        _command(bench.gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_GUIDED)
        assert [type(r) for r in bench.step(1)] == [SetMode]
    finally:
        other.close()


def test_control_released_when_disarmed_then_the_other_gcs_may_command(bench: Bench, store: SectionStore) -> None:
    _arm_from_first(bench)
    bench.status = VehicleStatus(armed=False)  # disarmed (by its station, a failsafe, an e-stop)
    bench.step(6)  # the status is looked at every 0.25 s at least
    assert bench.endpoint.in_control is None
    other = _second_gcs(bench)
    try:
        other.send(M.MAVLink_param_set_message(1, 1, b"FS_OVERRUNS", 5.0, M.MAV_PARAM_TYPE_REAL32))
        bench.step(2)
        assert store.sections["failsafe"].max_consecutive_overruns == 5
    finally:
        other.close()


def test_control_released_when_its_gcs_is_lost(bench: Bench) -> None:
    _arm_from_first(bench)
    bench.endpoint.gcs_timeout_s = 1.0
    bench.step(25)  # 1.25 s without a heartbeat from 255/190
    other = _second_gcs(bench)
    try:
        _command(other, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_AUTO)
        assert [type(r) for r in bench.step(1)] == [SetMode]
        bench.step(2)
        assert "GCS 255/190 lost: control released" in _texts(bench)
    finally:
        other.close()


# --- bounded input ---------------------------------------------------------------


def test_flood_of_packet_fragments_is_handled_max_rx_messages_datagrams_per_call(bench: Bench) -> None:
    # 200 datagrams of the first 10 bytes of a heartbeat: none completes a packet. Before the
    # budget counted them, one service() call handled them all. The socket is drained at once
    # (into the backlog); 64 units are handled per call: 200 - 64 = 136 wait.
    fragment = bench.gcs.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))[:10]
    for _ in range(200):
        bench.gcs.send_raw(fragment)
    before = bench.endpoint.counters.get("rx_bytes", 0)
    bench.step(1)
    assert bench.endpoint.counters["rx_bytes"] - before == 200 * len(fragment)
    assert bench.endpoint.counters["rx_backlog"] == 200 - bench.cfg.max_rx_messages
    assert bench.endpoint.counters["rx_deferred"] >= 1
    bench.step(4)  # the rest on the next calls
    assert bench.endpoint.counters["rx_backlog"] == 0


def test_flood_of_whole_packets_is_handled_max_rx_bytes_per_call(store: SectionStore) -> None:
    b = _bench(store, max_rx_messages=10_000, max_rx_bytes=1024)
    try:
        packet = b.gcs.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        for _ in range(300):
            b.gcs.send_raw(packet)
        before = b.endpoint.counters.get("rx_packets", 0)
        b.step(1)
        handled = b.endpoint.counters["rx_packets"] - before
        # the budget is checked before each datagram: at most one datagram beyond 1024 bytes
        assert 1024 <= handled * len(packet) < 1024 + len(packet)
    finally:
        b.close()


# --- STATUSTEXT --------------------------------------------------------------------


def test_statustext_repeats_merge_so_the_next_event_is_not_queued_behind_them(bench: Bench) -> None:
    bench.step(200)  # an empty bucket refills: burst 5
    refusal = StatusEvent("Mode MANUAL not available", Severity.WARNING)
    bench.status = VehicleStatus(events=(refusal,) * 12 + (StatusEvent("armed"),))
    bench.step(1)
    bench.status = VehicleStatus()
    # before: twelve refusals at 2/s ahead of "armed", 3 s later; now one line with its count
    assert _texts(bench)[-2:] == ["Mode MANUAL not available (x12)", "armed"]
    assert bench.endpoint.counters["statustext_repeats"] == 11


def test_statustext_most_severe_goes_first(bench: Bench) -> None:
    bench.status = VehicleStatus(events=tuple(StatusEvent(f"law {i}", Severity.DEBUG) for i in range(8))
                                 + (StatusEvent("failsafe: drive lost", Severity.CRITICAL),))
    bench.step(1)
    bench.status = VehicleStatus()
    assert _texts(bench)[0] == "failsafe: drive lost"


# --- commands ---------------------------------------------------------------------


def test_do_set_mode_with_a_sub_mode_is_denied_not_taken_as_the_main_mode(bench: Bench) -> None:
    # MAVSDK's hold() for a non-ArduPilot vehicle: DO_SET_MODE(129, 4, 3), PX4's AUTO/LOITER.
    # Mode 4 is HOLD here: accepting it and ignoring the 3 acknowledged a mode never asked for.
    _command(bench.gcs, M.MAV_CMD_DO_SET_MODE, 129, 4, 3)
    assert bench.step(2) == []
    assert [a.result for a in bench.gcs.of_type("COMMAND_ACK")] == [M.MAV_RESULT_DENIED]
    assert "Mode HOLD has no sub-mode 3" in _texts(bench)


def test_mission_set_current_reaches_the_loop(bench: Bench) -> None:
    # a mission of 3 waypoints (items 1..3), then current item 2 -> waypoint index 1
    items = [M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                                0, 0, 0, 0, int(seq * 1e4), 0, 0.0, 0) for seq in range(4)]
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 4, 0))
    for item in items:
        bench.wait_for("MISSION_REQUEST_INT", max_steps=5)
        bench.gcs.send(item)
    bench.step(2)
    assert len(bench.endpoint.waypoints) == 3
    _command(bench.gcs, M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    requests = bench.step(1)
    assert [(type(r).__name__, getattr(r, "index", None)) for r in requests] == [("MissionSetCurrent", 1)]


# --- what it streams ----------------------------------------------------------------


def test_sys_status_prearm_check_bit_follows_the_status(bench: Bench) -> None:
    bench.status = VehicleStatus(prearm_ok=True)
    msg = bench.wait_for("SYS_STATUS", max_steps=25)
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    assert msg.onboard_control_sensors_present & bit and msg.onboard_control_sensors_health & bit
    bench.status = VehicleStatus(prearm_ok=False)
    msg = bench.wait_for("SYS_STATUS", max_steps=25)
    assert msg.onboard_control_sensors_present & bit and not msg.onboard_control_sensors_health & bit


def test_global_position_int_is_the_local_pose_through_home(bench: Bench) -> None:
    bench.status = VehicleStatus(x1_m=10.0, x2_m=-5.0, theta_rad=-math.pi / 2, speed_mps=0.5)
    msg = bench.wait_for("GLOBAL_POSITION_INT", max_steps=10)
    lat, lon = bench.endpoint.origin.to_global(10.0, -5.0)
    # degE7 rounding: 1e-7 deg of latitude is 1.1 cm
    assert msg.lat == round(lat * 1e7) and msg.lon == round(lon * 1e7)
    assert msg.alt == round(bench.cfg.origin_alt_m * 1000) and msg.relative_alt == 0
    # heading -90 deg is 270 deg; the velocity along it: 0.5 m/s west = vy -50 cm/s
    assert msg.hdg == 27000 and (msg.vx, msg.vy) == (0, -50)


def test_streams_of_one_round_leave_in_one_datagram_and_the_status_group_in_another_cycle(bench: Bench) -> None:
    datagrams: list[tuple[float, bytes]] = []
    sock = bench.gcs.sock
    for _ in range(40):  # 2 s
        bench.endpoint.service(bench.now_s, bench.status)
        while True:
            try:
                datagrams.append((bench.now_s, sock.recv(65535)))
            except BlockingIOError:
                break
        bench.now_s += bench.period_s
    parser = M.MAVLink(None)
    by_time: dict[float, list[str]] = {}
    for t, data in datagrams:
        kinds = [m.get_type() for m in parser.parse_buffer(data) or []]
        assert t not in by_time, "two datagrams in one round"
        by_time[t] = kinds
    position_rounds = [t for t, kinds in by_time.items() if "LOCAL_POSITION_NED" in kinds]
    status_rounds = [t for t, kinds in by_time.items() if "SYS_STATUS" in kinds]
    # 5 Hz over 2 s; the 5 Hz group together (position, global, attitude, wheels, navigation)
    assert len(position_rounds) == 10
    for t in position_rounds:
        assert {"LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "WHEEL_DISTANCE",
                "NAV_CONTROLLER_OUTPUT"} <= set(by_time[t])
    # the 1 Hz status group half a 5 Hz period off: never in a cycle of the 5 Hz group
    assert len(status_rounds) == 2 and not set(status_rounds) & set(position_rounds)
