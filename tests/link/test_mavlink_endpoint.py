"""MavlinkEndpoint against a loopback pymavlink ground station, in simulated time.

Covers identity and telemetry, the parameter and command protocols, guided
setpoints, FTP/TIMESYNC answers, STATUSTEXT rate limiting, malformed input,
the tlog and the TCP transport. Missions and signing have their own files.
"""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavproxy_util import Bench, default_sections
from pymavlink.dialects.v20 import all as M

from link.mavlink import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    ArmDisarm,
    CommandResult,
    Estop,
    EstopReset,
    GuidedSetpoint,
    MavlinkConfig,
    MavlinkEndpoint,
    ParameterTable,
    SectionStore,
    SetMode,
    Severity,
    StatusEvent,
    VehicleStatus,
)

PARAM_COUNT = len(ParameterTable.from_sections(default_sections()))


@pytest.fixture
def store() -> SectionStore:
    return SectionStore(default_sections())


def _bench(store: SectionStore, **cfg: object) -> Bench:
    bench = Bench(ParameterTable.from_sections(store.sections), apply=store.apply, cfg_changes=dict(cfg))
    bench.connect()
    return bench


def _finish(bench: Bench) -> None:
    counters = bench.endpoint.counters
    bench.close()
    assert counters.get("handler_errors", 0) == 0, counters
    assert counters.get("internal_errors", 0) == 0, counters


@pytest.fixture
def bench(store: SectionStore) -> Iterator[Bench]:
    b = _bench(store)
    yield b
    _finish(b)


def command(bench: Bench, cmd: int, *params: float, confirmation: int = 0, target: int = 1) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    bench.gcs.send(M.MAVLink_command_long_message(target, 1, cmd, confirmation, *p))


def acks(bench: Bench, cmd: int) -> list[int]:
    return [a.result for a in bench.gcs.of_type("COMMAND_ACK") if a.command == cmd]


def texts(bench: Bench) -> list[str]:
    return [t.text for t in bench.gcs.of_type("STATUSTEXT")]


# --- identity and telemetry --------------------------------------------------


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


def test_system_id_is_configurable_and_others_ignored(store: SectionStore) -> None:
    b = _bench(store, system_id=42)
    try:
        assert b.gcs.of_type("HEARTBEAT")[0].get_srcSystem() == 42
        b.gcs.send(M.MAVLink_param_request_list_message(1, 1))  # for system 1: not us
        b.step(5)
        assert not b.gcs.of_type("PARAM_VALUE")
        assert b.endpoint.counters["rx_not_for_us"] == 1
    finally:
        _finish(b)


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


def test_unknown_command_is_unsupported_and_counted(bench: Bench) -> None:
    command(bench, M.MAV_CMD_NAV_TAKEOFF)
    bench.step(1)
    assert acks(bench, M.MAV_CMD_NAV_TAKEOFF) == [M.MAV_RESULT_UNSUPPORTED]
    assert bench.endpoint.counters["commands_unsupported"] == 1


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


def test_timesync_request_is_answered_with_ts1_mirrored(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_timesync_message(0, 123456789))
    bench.gcs.send(M.MAVLink_timesync_message(5, 42))  # a reply from someone: not answered
    bench.step(2)
    replies = bench.gcs.of_type("TIMESYNC")
    assert [r.ts1 for r in replies] == [123456789] and replies[0].tc1 > 0


def test_ftp_request_gets_nak_unknown_command(bench: Bench) -> None:
    payload = [7, 0, 3, 4] + [0] * 247  # seq 7, session 3, OpenFileRO (4)
    bench.gcs.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))
    msg = bench.wait_for("FILE_TRANSFER_PROTOCOL", max_steps=2)
    p = msg.payload
    # seq 7 + 1, same session, opcode NAK 129, size 1, req_opcode 4, data[0] = ERR_UnknownCommand 7
    assert (p[0] | p[1] << 8, p[2], p[3], p[4], p[5], p[12]) == (8, 3, 129, 1, 4, 7)
    assert msg.target_system == 255


# --- parameters ------------------------------------------------------------


def test_param_request_list_sends_every_index_once_paced(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_param_request_list_message(1, 1))
    bench.step(1)
    first = len(bench.gcs.of_type("PARAM_VALUE"))
    bench.step(10)
    values = bench.gcs.of_type("PARAM_VALUE")
    assert first < PARAM_COUNT  # paced: not all in one call
    assert sorted(v.param_index for v in values) == list(range(PARAM_COUNT))
    assert {v.param_count for v in values} == {PARAM_COUNT}


def test_param_request_read_by_name_and_index(bench: Bench) -> None:
    table = bench.endpoint.params
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"CTL_EPS", -1))
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"", 2))
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"", 999))  # out of range: silence
    bench.step(2)
    got = [(v.param_id, v.param_index) for v in bench.gcs.of_type("PARAM_VALUE")]
    assert got == [("CTL_EPS", table.index_of("CTL_EPS")), (table.specs[2].name, 2)]


def test_param_read_component_all_is_answered(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 0, b"CTL_EPS", -1))  # MAV_COMP_ID_ALL
    assert bench.wait_for("PARAM_VALUE", max_steps=2) is not None


def test_param_set_applies_between_cycles_and_echoes_stored(bench: Bench, store: SectionStore) -> None:
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_POLE_C1", 0.5, M.MAV_PARAM_TYPE_REAL32))
    assert store.generation == 0  # nothing happens until the loop services the link
    msg = bench.wait_for("PARAM_VALUE", max_steps=2)
    assert (msg.param_id, msg.param_value) == ("CTL_POLE_C1", 0.5)
    assert store.sections["controller"].pole_comp_1 == 0.5 and store.generation == 1


@pytest.mark.parametrize(("value", "ptype", "why"), [
    (7.5, M.MAV_PARAM_TYPE_REAL32, "out of range"),
    (math.nan, M.MAV_PARAM_TYPE_REAL32, "not a finite"),
    (0.5, 0, "bad param_type"),
])
def test_param_set_refused_echoes_old_value_with_reason(bench: Bench, value: float, ptype: int, why: str) -> None:
    index = bench.endpoint.params.index_of("CTL_EPS")
    old = bench.endpoint.params.wire_value(index)
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_EPS", value, ptype))
    msg = bench.wait_for("PARAM_VALUE", max_steps=2)
    assert msg.param_value == pytest.approx(old, rel=1e-6) and msg.param_index == index
    bench.step(1)
    assert any(t.startswith("CTL_EPS:") and why in t for t in texts(bench))
    assert bench.endpoint.counters["param_sets_refused"] == 1


def test_param_set_read_only_refused(bench: Bench, store: SectionStore) -> None:
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_PERIOD", 0.1, M.MAV_PARAM_TYPE_REAL32))
    msg = bench.wait_for("PARAM_VALUE", max_steps=2)
    assert msg.param_value == pytest.approx(store.sections["controller"].period_s)
    bench.step(1)
    assert "CTL_PERIOD: read-only" in texts(bench)


def test_param_set_unknown_name_statustext_no_value(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    bench.step(3)
    assert not bench.gcs.of_type("PARAM_VALUE")
    assert "Unknown parameter NO_SUCH" in texts(bench)


def test_param_set_rejected_by_loop_validator_keeps_value(bench: Bench, store: SectionStore) -> None:
    before = store.sections["controller"].poles_full_1
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_POLE_F1A", 0.0, M.MAV_PARAM_TYPE_REAL32))
    msg = bench.wait_for("PARAM_VALUE", max_steps=2)
    assert msg.param_value == pytest.approx(before[0])
    assert store.sections["controller"].poles_full_1 == before


# --- commands the loop decides ---------------------------------------------


def test_arm_acked_only_when_loop_completes(bench: Bench) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    new = bench.step(1)
    assert [type(r) for r in new] == [ArmDisarm] and new[0].arm and not new[0].force
    bench.step(2)
    assert acks(bench, M.MAV_CMD_COMPONENT_ARM_DISARM) == [M.MAV_RESULT_IN_PROGRESS]
    assert bench.endpoint.complete_command(new[0], CommandResult.ACCEPTED)
    bench.step(1)
    final = bench.gcs.of_type("COMMAND_ACK")[-1]
    assert (final.result, final.target_system, final.target_component) == (M.MAV_RESULT_ACCEPTED, 255, 190)
    assert not bench.endpoint.complete_command(new[0], CommandResult.ACCEPTED)  # only once


def test_arm_not_completed_fails_after_timeout(bench: Bench) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.step(1)
    timeout_steps = int(bench.cfg.command_timeout_s / bench.period_s) + 2
    bench.step(timeout_steps)
    assert acks(bench, M.MAV_CMD_COMPONENT_ARM_DISARM)[-1] == M.MAV_RESULT_FAILED
    assert "ArmDisarm: timed out" in texts(bench)


def test_arm_denied_by_loop_sends_reason(bench: Bench) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    request = bench.step(1)[0]
    bench.endpoint.complete_command(request, CommandResult.DENIED, "drive 1 not ready")
    bench.step(2)
    assert acks(bench, M.MAV_CMD_COMPONENT_ARM_DISARM)[-1] == M.MAV_RESULT_DENIED
    assert "ArmDisarm: drive 1 not ready" in texts(bench)


def test_arm_retry_from_gcs_is_not_a_second_request(bench: Bench) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.step(2)
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=1)
    bench.step(1)
    assert len([r for r in bench.requests if isinstance(r, ArmDisarm)]) == 1


def test_disarm_while_arming_is_its_own_request(bench: Bench) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    bench.step(1)
    assert [r.arm for r in bench.requests] == [True, False]


def test_command_flood_holds_at_most_16_and_rejects_the_rest(bench: Bench) -> None:
    for sysid in range(100, 140):  # 40 senders, so none is a retry of another
        sender = M.MAVLink(None, sysid, 190)
        bench.gcs.send_raw(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_FLIGHTTERMINATION, 0,
                                                          1, 0, 0, 0, 0, 0, 0).pack(sender))
    bench.step(1)
    assert bench.endpoint.pending_commands == 16 and len(bench.requests) == 16
    rejected = [a for a in bench.gcs.of_type("COMMAND_ACK") if a.result == M.MAV_RESULT_TEMPORARILY_REJECTED]
    assert len(rejected) == 40 - 16 and {a.target_system for a in rejected} == set(range(116, 140))


@pytest.mark.parametrize(("p2", "force"), [(21196.0, True), (2989.0, False)])
def test_arm_force_only_with_spec_magic(bench: Bench, p2: float, force: bool) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, p2)
    assert bench.step(1)[0].force is force


@pytest.mark.parametrize("p1", [0.5, math.nan, math.inf])
def test_arm_bad_param1_denied_at_once(bench: Bench, p1: float) -> None:
    command(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, p1)
    assert bench.step(1) == []
    assert acks(bench, M.MAV_CMD_COMPONENT_ARM_DISARM) == [M.MAV_RESULT_DENIED]


def test_do_set_mode_offered_mode_goes_to_loop(bench: Bench) -> None:
    command(bench, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_GUIDED)
    request = bench.step(1)[0]
    assert isinstance(request, SetMode) and request.mode == MODE_GUIDED
    bench.endpoint.complete_command(request, CommandResult.ACCEPTED)
    bench.step(1)
    assert acks(bench, M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED]


def test_do_set_mode_not_offered_denied_with_text(bench: Bench) -> None:
    command(bench, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)  # MANUAL
    assert bench.step(2) == []
    assert acks(bench, M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_DENIED]
    assert "Mode MANUAL not available" in texts(bench)


def test_command_int_is_handled_like_command_long(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0,
                                                 1, MODE_AUTO, 0, 0, 0, 0, 0.0))
    request = bench.step(1)[0]
    assert isinstance(request, SetMode) and request.mode == MODE_AUTO


def test_set_mode_message_acked_with_its_message_id(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_HOLD))
    request = bench.step(1)[0]
    bench.endpoint.complete_command(request, CommandResult.ACCEPTED)
    bench.step(1)
    assert acks(bench, M.MAVLINK_MSG_ID_SET_MODE) == [M.MAV_RESULT_ACCEPTED]


def test_mission_start_without_mission_denied(bench: Bench) -> None:
    command(bench, M.MAV_CMD_MISSION_START)
    assert bench.step(1) == []
    assert acks(bench, M.MAV_CMD_MISSION_START) == [M.MAV_RESULT_DENIED]


def test_flight_termination_is_estop_and_off_is_reset(bench: Bench) -> None:
    command(bench, M.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    command(bench, M.MAV_CMD_DO_FLIGHTTERMINATION, 0)
    assert [type(r) for r in bench.step(1)] == [Estop, EstopReset]


# --- guided ----------------------------------------------------------------


def _setpoint(frame: int, mask: int, x: float = 0.0, y: float = 0.0, vx: float = 0.0, vy: float = 0.0,
              yaw: float = 0.0, yaw_rate: float = 0.0) -> M.MAVLink_set_position_target_local_ned_message:
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, 0.0, vx, vy, 0.0,
                                                           0.0, 0.0, 0.0, yaw, yaw_rate)


POSITION_ONLY, VELOCITY_ONLY, YAW_RATE_ONLY = 3580, 4039, 1535  # type_mask "ignore" bits


def test_guided_ignored_unless_armed_in_guided(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_HOLD)
    bench.gcs.send(_setpoint(M.MAV_FRAME_LOCAL_NED, POSITION_ONLY, 1.0, 2.0))
    assert bench.step(2) == []
    assert bench.endpoint.counters["guided_refused"] == 1


def test_guided_local_position_is_world_point(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED)
    bench.gcs.send(_setpoint(M.MAV_FRAME_LOCAL_NED, POSITION_ONLY, 1.0, 2.0))
    request = bench.step(1)[0]
    assert isinstance(request, GuidedSetpoint) and request.position_m == (1.0, 2.0)
    assert request.speed_mps is None


def test_guided_body_velocity_is_forward_speed_and_echoed(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED)
    bench.gcs.send(_setpoint(M.MAV_FRAME_BODY_NED, VELOCITY_ONLY, vx=1.0))  # MAVProxy "velocity 1 0 0"
    request = bench.step(1)[0]
    assert (request.speed_mps, request.yaw_rate_radps, request.position_m) == (1.0, None, None)
    echo = bench.wait_for("POSITION_TARGET_LOCAL_NED", max_steps=5)
    assert (echo.coordinate_frame, echo.type_mask, echo.vx) == (M.MAV_FRAME_BODY_NED, VELOCITY_ONLY, 1.0)


def test_guided_body_offset_position_rotates_by_heading(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED, x1_m=1.0, x2_m=1.0, theta_rad=math.pi / 2)
    bench.gcs.send(_setpoint(M.MAV_FRAME_BODY_OFFSET_NED, POSITION_ONLY, 2.0, 0.0))
    request = bench.step(1)[0]
    # facing east (theta = pi/2), 2 m forward from (1, 1) is (1, 3)
    assert request.position_m == pytest.approx((1.0, 3.0))


def test_guided_ned_velocity_gives_speed_and_heading(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED)
    bench.gcs.send(_setpoint(M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, vx=0.0, vy=0.5))
    request = bench.step(1)[0]
    assert (request.speed_mps, request.heading_rad) == pytest.approx((0.5, math.pi / 2))


def test_guided_yaw_rate_only_turns_in_place(bench: Bench) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED)
    bench.gcs.send(_setpoint(M.MAV_FRAME_LOCAL_NED, YAW_RATE_ONLY, yaw_rate=0.3))
    request = bench.step(1)[0]
    assert (request.speed_mps, request.yaw_rate_radps) == pytest.approx((0.0, 0.3))


@pytest.mark.parametrize(("frame", "x"), [(M.MAV_FRAME_BODY_FRD, 1.0), (M.MAV_FRAME_LOCAL_NED, math.nan)])
def test_guided_bad_frame_or_nan_refused(bench: Bench, frame: int, x: float) -> None:
    bench.status = VehicleStatus(armed=True, mode=MODE_GUIDED)
    bench.gcs.send(_setpoint(frame, POSITION_ONLY, x, 1.0))
    assert bench.step(1) == []
    assert bench.endpoint.counters["guided_refused"] == 1


# --- statustext --------------------------------------------------------------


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


# --- malformed input ---------------------------------------------------------


def test_garbage_never_raises_and_link_still_works(bench: Bench) -> None:
    rng = random.Random(6)
    good = bench.gcs.pack(M.MAVLink_param_request_read_message(1, 1, b"CTL_EPS", -1))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    blobs = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))) for _ in range(30)]
    blobs += [b"\xfd", b"\xfd\xff\x00\x00", good[:7], bytes(bad_crc), b"\xfe" * 100, b"\xfd" * 280]
    for blob in blobs:
        bench.gcs.send_raw(blob)
        bench.step(1)
    assert bench.endpoint.counters["rx_bad"] > 0
    bench.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"CTL_EPS", -1))
    assert bench.wait_for("PARAM_VALUE", max_steps=5, where=lambda m: m.param_id == "CTL_EPS") is not None


def test_unknown_message_id_counted(bench: Bench) -> None:
    raw = bytearray(bench.gcs.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))
    raw[7:10] = (0xFE, 0xFF, 0x00)  # message id 65534: in no dialect
    bench.gcs.send_raw(bytes(raw))
    bench.step(2)
    assert bench.endpoint.counters["rx_unknown"] == 1  # pymavlink cannot check the CRC of an unknown id


def test_gcs_heartbeat_tracked_for_link_loss(bench: Bench) -> None:
    assert bench.endpoint.gcs_last_seen_s is None
    bench.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    bench.step(1)
    assert bench.endpoint.gcs_last_seen_s is not None


# --- tlog ------------------------------------------------------------------


def test_tlog_has_both_directions_and_mavlogdump_reads_it(tmp_path: Path, store: SectionStore) -> None:
    path = tmp_path / "mav.tlog"
    b = Bench(ParameterTable.from_sections(store.sections), apply=store.apply, tlog_path=path)
    b.connect()
    b.gcs.send(M.MAVLink_param_request_read_message(1, 1, b"CTL_EPS", -1))
    b.step(3)
    b.close()
    script = Path(sys.executable).parent / "mavlogdump.py"
    if not script.exists():
        pytest.skip("mavlogdump.py not installed")
    out = subprocess.run([sys.executable, str(script), "--types", "HEARTBEAT,PARAM_REQUEST_READ,PARAM_VALUE",
                          str(path)], capture_output=True, text=True, timeout=60, check=False).stdout
    assert "PARAM_REQUEST_READ" in out  # received
    assert "PARAM_VALUE" in out and "HEARTBEAT" in out  # sent
    assert "2023" in out  # stamped with the wall clock (1.7e9 s is November 2023)


# --- TCP -------------------------------------------------------------------


def _tcp_client(port: int) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock.settimeout(0.0)
    return sock


def test_tcpin_serves_a_client_and_a_reconnecting_one(store: SectionStore) -> None:
    cfg = MavlinkConfig(url="tcpin:127.0.0.1:0")
    ep = MavlinkEndpoint(cfg, ParameterTable.from_sections(store.sections), apply_params=store.apply)
    port = ep.transport.port  # type: ignore[attr-defined]
    gcs = M.MAVLink(None, 255, 190)
    gcs.robust_parsing = True
    try:
        for attempt in range(2):
            client = _tcp_client(port)
            client.sendall(M.MAVLink_param_request_list_message(1, 1).pack(gcs))
            got: list[str] = []
            deadline = time.monotonic() + 10.0
            now = attempt * 10.0
            while time.monotonic() < deadline and got.count("PARAM_VALUE") < PARAM_COUNT:
                ep.service(now, VehicleStatus())
                now += 0.05
                try:
                    data = client.recv(65536)
                except BlockingIOError:
                    time.sleep(0.002)
                    continue
                msg = gcs.parse_char(data)
                while msg is not None:
                    got.append(msg.get_type())
                    msg = gcs.parse_char(b"")
            assert "HEARTBEAT" in got and got.count("PARAM_VALUE") == PARAM_COUNT
            client.close()
    finally:
        ep.close()
    assert ep.counters.get("internal_errors", 0) == 0


# --- hostile but well-formed messages ----------------------------------------

_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
               "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-(2**63), 2**63 - 1)}
_NASTY_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 0.5, 21196.0, 1e38, -1e38, 3e-39)
HANDLED = ("HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "COMMAND_LONG", "COMMAND_INT",
           "SET_MODE", "MISSION_SET_CURRENT", "SET_POSITION_TARGET_LOCAL_NED", "FILE_TRANSFER_PROTOCOL",
           "TIMESYNC", "SETUP_SIGNING", "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT",
           "MISSION_REQUEST_LIST", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_ACK")


KNOWN_COMMANDS = (400, 176, 262, 300, 224, 185, 512, 520, 410, 511, 510)
PARAM_NAMES = [spec.name for spec in ParameterTable.from_sections(default_sections()).specs]


def _random_message(cls: type, rng: random.Random) -> object:
    values: list[object] = []
    lengths = [cls.array_lengths[cls.ordered_fieldnames.index(n)] for n in cls.fieldnames]
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, lengths, strict=True):
        if name == "target_system":
            values.append(rng.choice((0, 1)))
        elif name == "target_component":
            values.append(rng.choice((0, 1)))
        elif name == "command" and rng.random() < 0.9:
            values.append(rng.choice(KNOWN_COMMANDS))
        elif name == "param_id" and rng.random() < 0.7:
            values.append(rng.choice(PARAM_NAMES).encode())
        elif name in ("seq", "count") and rng.random() < 0.8:
            values.append(rng.randrange(0, 6))
        elif ftype == "char":
            values.append(bytes(rng.randrange(32, 127) for _ in range(rng.randrange(0, length + 1))))
        elif ftype in ("float", "double"):
            one = lambda: rng.choice(_NASTY_FLOATS) if rng.random() < 0.6 else rng.uniform(-1e4, 1e4)  # noqa: E731
            values.append([one() for _ in range(length)] if length else one())
        else:
            lo, hi = _INT_RANGES[ftype]
            one = lambda lo=lo, hi=hi: rng.choice((lo, hi, 0, 1)) if rng.random() < 0.5 else rng.randint(lo, hi)  # noqa: E731
            values.append([one() for _ in range(length)] if length else one())
    return cls(*values)


def test_hostile_field_values_never_break_a_handler(store: SectionStore) -> None:
    rng = random.Random(2024)
    classes = {cls.msgname: cls for cls in M.mavlink_map.values()}
    b = _bench(store)
    try:
        for armed, mode in ((False, MODE_HOLD), (True, MODE_GUIDED), (True, MODE_AUTO)):
            b.status = VehicleStatus(armed=armed, mode=mode)
            for _ in range(40):
                for kind in HANDLED:
                    b.gcs.send(_random_message(classes[kind], rng))
                b.step(1)
                for request in b.requests:
                    if hasattr(request, "token"):
                        b.endpoint.complete_command(request, CommandResult.ACCEPTED)
                b.requests.clear()
        counters = b.endpoint.counters
        assert counters["rx_packets"] > 40 * len(HANDLED)  # they did reach the endpoint
        assert counters["commands_to_loop"] > 0 and counters["param_sets_refused"] > 0
    finally:
        _finish(b)  # fails on any handler or internal error
