"""The endpoint's telemetry (``link.mavlink.stream_handlers``): identity, streams, requests for messages, STATUSTEXT.

A loopback pymavlink ground station steps the endpoint in simulated time
(``mavproxy_util.Bench``): the HEARTBEAT identity and its rate, what each
streamed message carries, REQUEST_MESSAGE and the legacy requests,
SET/GET_MESSAGE_INTERVAL, and STATUSTEXT rate limiting.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from mavproxy_util import Bench, acks, command, default_sections, endpoint_bench, finish_bench, texts
from pymavlink.dialects.v20 import all as M

from link.mavlink import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    MavlinkConfig,
    SectionStore,
    Severity,
    StatusEvent,
    VehicleStatus,
)
from link.mavlink.gps_raw import GpsRaw


@pytest.fixture
def store() -> SectionStore:
    return SectionStore(default_sections())


@pytest.fixture
def bench(store: SectionStore) -> Iterator[Bench]:
    b = endpoint_bench(store)
    yield b
    finish_bench(b)


def test_heartbeat_identity_is_ardupilot_ground_rover_component_1(bench: Bench) -> None:
    hb = bench.gcs.of_type("HEARTBEAT")[0]
    # ArduPilot-compatible: ground stations then use C-cast parameters and ArduRover modes (docs/mavlink.md)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert (hb.custom_mode, hb.system_status) == (MODE_HOLD, M.MAV_STATE_STANDBY)


def test_heartbeat_steady_state_is_1hz(bench: Bench) -> None:
    bench.step(20)  # past the announcement at the first call and the start of the grid
    start = len(bench.gcs.of_type("HEARTBEAT"))
    bench.step(100)  # 5 s more: five heartbeats, one a second
    assert len(bench.gcs.of_type("HEARTBEAT")) - start == 5


def test_heartbeat_armed_auto_sets_flags_and_mode_early(bench: Bench) -> None:
    bench.step(2)
    bench.status = VehicleStatus(armed=True, mode=MODE_AUTO)
    hb = bench.wait_for("HEARTBEAT", max_steps=3)  # sent on change, not a second later
    assert hb is not None and hb.custom_mode == MODE_AUTO
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_ACTIVE


@pytest.mark.parametrize(("status", "state"), [
    (VehicleStatus(booting=True), M.MAV_STATE_BOOT),
    (VehicleStatus(armed=True, failsafe=True), M.MAV_STATE_CRITICAL),
    (VehicleStatus(estop=True, failsafe=True), M.MAV_STATE_EMERGENCY),
])
def test_heartbeat_system_status_reflects_failsafes(bench: Bench, status: VehicleStatus, state: int) -> None:
    bench.step(3)
    bench.status = status
    hb = bench.wait_for("HEARTBEAT", max_steps=25, where=lambda m: m.system_status == state)
    assert hb is not None


def test_sys_status_battery_and_fence_health(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, battery_voltage_v=24.123, battery_current_a=1.5)
    msg = bench.wait_for("SYS_STATUS", max_steps=25)
    # 24.123 V -> 24123 mV; 1.5 A -> 150 cA
    assert (msg.voltage_battery, msg.current_battery, msg.battery_remaining) == (24123, 150, -1)
    assert msg.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    assert msg.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS


def test_sys_status_unknown_battery_uses_spec_sentinels(bench: Bench) -> None:
    msg = bench.wait_for("SYS_STATUS", max_steps=25)
    assert (msg.voltage_battery, msg.current_battery) == (65535, -1)
    assert not msg.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_pose_telemetry_maps_x1_north_x2_east_theta_yaw(bench: Bench) -> None:
    bench.status = VehicleStatus(x1_m=1.5, x2_m=-2.0, theta_rad=math.pi / 2, speed_mps=0.4, yaw_rate_radps=0.1)
    pos = bench.wait_for("LOCAL_POSITION_NED", max_steps=5)
    att = bench.wait_for("ATTITUDE", max_steps=5)
    assert (pos.x, pos.y, pos.z) == pytest.approx((1.5, -2.0, 0.0))
    # heading pi/2 points east: velocity (0, 0.4)
    assert (pos.vx, pos.vy) == pytest.approx((0.0, 0.4), abs=1e-6)
    assert (att.yaw, att.yawspeed) == pytest.approx((math.pi / 2, 0.1))


def test_nav_controller_output_carries_cross_track_and_law_error(bench: Bench) -> None:
    bench.status = VehicleStatus(cross_track_error_m=0.25, law_error=-0.125, reference_heading_rad=math.pi,
                                 target_x1_m=3.0, target_x2_m=4.0)
    msg = bench.wait_for("NAV_CONTROLLER_OUTPUT", max_steps=6)
    assert msg.xtrack_error == pytest.approx(0.25) and msg.alt_error == pytest.approx(-0.125)
    # target (3, 4) from (0, 0): 5 m at atan2(4, 3) = 53.13 deg
    assert (msg.wp_dist, msg.target_bearing) == (5, 53)
    assert abs(msg.nav_bearing) == 180


def test_wheel_distance_is_left_right(bench: Bench) -> None:
    bench.status = VehicleStatus(wheel_distance_m=(1.25, 1.5))
    msg = bench.wait_for("WHEEL_DISTANCE", max_steps=5)
    assert msg.count == 2 and list(msg.distance[:2]) == [1.25, 1.5]


def test_system_time_uses_wall_clock(bench: Bench) -> None:
    msg = bench.wait_for("SYSTEM_TIME", max_steps=25)
    # the bench's wall clock is 1.7e9 s + loop time
    assert abs(msg.time_unix_usec / 1e6 - 1.7e9) < 10.0


def test_request_autopilot_version_has_honest_capabilities(bench: Bench) -> None:
    command(bench, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    msg = bench.wait_for("AUTOPILOT_VERSION", max_steps=3)
    assert acks(bench, M.MAV_CMD_REQUEST_MESSAGE) == [M.MAV_RESULT_ACCEPTED]
    # MAVLINK2 8192 + MISSION_INT 4 + COMMAND_INT 8 + SET_POSITION_TARGET_LOCAL_NED 128
    # + PARAM_ENCODE_C_CAST 131072 = 139404; no FTP (32), FENCE (16384), RALLY (32768)
    assert msg.capabilities == 139404


def test_request_capabilities_legacy_command_answers_too(bench: Bench) -> None:
    command(bench, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert bench.wait_for("AUTOPILOT_VERSION", max_steps=3) is not None


def test_get_home_position_publishes_origin(bench: Bench) -> None:
    command(bench, M.MAV_CMD_GET_HOME_POSITION)
    msg = bench.wait_for("HOME_POSITION", max_steps=3)
    cfg = MavlinkConfig()
    assert (msg.latitude, msg.longitude) == (round(cfg.origin_lat_deg * 1e7), round(cfg.origin_lon_deg * 1e7))
    assert acks(bench, M.MAV_CMD_GET_HOME_POSITION) == [M.MAV_RESULT_ACCEPTED]


def test_request_available_modes_lists_offered_modes(bench: Bench) -> None:
    command(bench, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    bench.step(2)
    modes = bench.gcs.of_type("AVAILABLE_MODES")
    assert [(m.mode_index, m.custom_mode, m.mode_name) for m in modes] == [
        (1, MODE_HOLD, "HOLD"), (2, MODE_AUTO, "AUTO"), (3, MODE_GUIDED, "GUIDED")]


def test_request_message_unknown_is_unsupported_at_once(bench: Bench) -> None:
    command(bench, M.MAV_CMD_REQUEST_MESSAGE, 397)  # COMPONENT_METADATA, which QGC asks for
    bench.step(1)
    assert acks(bench, M.MAV_CMD_REQUEST_MESSAGE) == [M.MAV_RESULT_UNSUPPORTED]


def test_set_message_interval_changes_and_disables_a_stream(bench: Bench) -> None:
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6)
    bench.step(1)  # applied at t0, one sent at once
    start = len(bench.gcs.of_type("LOCAL_POSITION_NED"))
    bench.step(70)  # t0 + 0.05 .. t0 + 3.5 s at 1 Hz: due at t0 + 1, 2, 3 s
    assert len(bench.gcs.of_type("LOCAL_POSITION_NED")) - start == 3
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)
    bench.step(1)
    start = len(bench.gcs.of_type("LOCAL_POSITION_NED"))
    bench.step(40)
    assert len(bench.gcs.of_type("LOCAL_POSITION_NED")) == start
    assert acks(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL) == [M.MAV_RESULT_ACCEPTED] * 2


def test_set_message_interval_heartbeat_denied_unknown_unsupported(bench: Bench) -> None:
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 5e6)
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 1e5)
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, math.nan)
    bench.step(1)
    assert acks(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL) == [
        M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_DENIED]


def test_get_message_interval_reports_microseconds(bench: Bench) -> None:
    command(bench, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    msg = bench.wait_for("MESSAGE_INTERVAL", max_steps=3)
    # default position_rate_hz 5 -> 200000 us
    assert (msg.message_id, msg.interval_us) == (M.MAVLINK_MSG_ID_ATTITUDE, 200000)


def test_statustext_flood_is_rate_limited_and_summarised(bench: Bench) -> None:
    bench.status = VehicleStatus(events=tuple(StatusEvent(f"law switch {i}") for i in range(100)))
    bench.step(1)
    bench.status = VehicleStatus()
    # burst 5 goes out at once; the queue keeps 16, the other 84 are dropped
    assert len(texts(bench)) == 5
    bench.step(200)  # 10 s at 2/s drains the remaining 11 plus the summary
    sent = texts(bench)
    assert len(sent) == 16 + 1 and sent[-1] == "84 messages suppressed"
    assert bench.endpoint.counters["statustext_dropped"] == 84


def test_statustext_warning_survives_info_flood(bench: Bench) -> None:
    events = (*(StatusEvent(f"info {i}") for i in range(40)), StatusEvent("Failsafe: drive lost", Severity.CRITICAL))
    bench.status = VehicleStatus(events=events)
    bench.step(1)
    bench.status = VehicleStatus()
    bench.step(200)
    critical = [t for t in bench.gcs.of_type("STATUSTEXT") if t.severity == Severity.CRITICAL]
    assert [t.text for t in critical] == ["Failsafe: drive lost"]


def test_statustext_long_event_is_cut_to_50_chars(bench: Bench) -> None:
    bench.status = VehicleStatus(events=(StatusEvent("x" * 80),))
    bench.step(1)
    assert texts(bench) == ["x" * 50]


def test_gps_raw_int_is_sent_only_where_the_robot_has_a_gps_and_streams_at_the_position_rate(bench: Bench) -> None:
    # No GPS handed to the endpoint: nothing, and a request for it is unsupported (nothing to send).
    bench.step(40)
    assert bench.gcs.of_type("GPS_RAW_INT") == []
    command(bench, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_RAW_INT)
    bench.step(1)
    assert acks(bench, M.MAV_CMD_REQUEST_MESSAGE) == [M.MAV_RESULT_UNSUPPORTED]
    # An RTK fixed report 2 cm accurate: streamed at position_rate_hz (5 Hz: 10 in 2 s of 0.05 s steps).
    raw = GpsRaw(1.8e9, 6, -35.363262, 149.165237, 584.0, 0.02, None, 0.3, 90.0, 14)
    bench.endpoint.set_gps(lambda: raw)
    bench.step(1)
    start = len(bench.gcs.of_type("GPS_RAW_INT"))
    bench.step(40)
    sent = bench.gcs.of_type("GPS_RAW_INT")
    assert len(sent) - start == 10
    msg = sent[-1]
    assert (msg.fix_type, msg.lat, msg.lon, msg.alt, msg.h_acc, msg.vel, msg.cog, msg.satellites_visible) == (
        6, round(-35.363262e7), round(149.165237e7), 584000, 20, 30, 9000, 14)
    assert msg.time_usec == 1_800_000_000_000_000 and msg.v_acc == 0 and msg.eph == 65535
