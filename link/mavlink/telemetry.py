"""Telemetry messages built from a :class:`~link.mavlink.records.VehicleStatus`.

Pure functions of the status and a small context (boot time, origin, mode
list): no socket, no clock. Field choices, in the local frame of
:mod:`link.mavlink.records` (x north = x1, y east = x2, yaw = theta):

* HEARTBEAT: MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_GENERIC, CUSTOM_MODE_ENABLED
  (+ SAFETY_ARMED), ArduRover custom mode, MAV_STATE from the failsafe flags.
* SYS_STATUS: motor outputs present (enabled when armed, unhealthy in a
  failsafe), battery when the drives report it, and the GEOFENCE health bit
  set (no fence; MAVProxy prints "fence breach" otherwise).
* NAV_CONTROLLER_OUTPUT: ``xtrack_error`` is the cross-track error;
  ``alt_error`` carries the active law's error e1 (a rover has no altitude;
  MAVLink has no field of its own for it); ``nav_bearing`` is the reference
  heading, ``target_bearing``/``wp_dist`` point at the current waypoint.
* WHEEL_DISTANCE: two wheels, (left, right), cumulative metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.mission import LocalOrigin
from link.mavlink.records import MODE_AUTO, MODE_GUIDED, MODE_HOLD, MODE_NAMES, VehicleStatus

CAPABILITIES = (mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
STANDARD_MODES = {MODE_HOLD: mavlink2.MAV_STANDARD_MODE_POSITION_HOLD,
                  MODE_AUTO: mavlink2.MAV_STANDARD_MODE_MISSION}
_MOTORS = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_BATTERY = mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
_FENCE = mavlink2.MAV_SYS_STATUS_GEOFENCE


@dataclass(frozen=True, slots=True)
class Context:
    """What the builders need besides the status."""

    boot_s: float
    now_s: float
    origin: LocalOrigin
    modes: tuple[int, ...]
    version: tuple[int, int, int]


def boot_ms(ctx: Context) -> int:
    """``time_boot_ms``: milliseconds since the first service() call (wraps at 2^32)."""
    return int(max(ctx.now_s - ctx.boot_s, 0.0) * 1000.0) & 0xFFFFFFFF


def _wrap_deg(rad: float) -> int:
    deg = math.degrees(rad)
    return int(round((deg + 180.0) % 360.0 - 180.0)) if math.isfinite(deg) else 0


def _f(value: float | None) -> float:
    return float(value) if value is not None and math.isfinite(value) else 0.0


def system_state(status: VehicleStatus) -> int:
    """MAV_STATE for the heartbeat."""
    if status.booting:
        return int(mavlink2.MAV_STATE_BOOT)
    if status.estop:
        return int(mavlink2.MAV_STATE_EMERGENCY)
    if status.failsafe:
        return int(mavlink2.MAV_STATE_CRITICAL)
    return int(mavlink2.MAV_STATE_ACTIVE if status.armed else mavlink2.MAV_STATE_STANDBY)


def heartbeat(mav: Any, status: VehicleStatus) -> Any:
    """HEARTBEAT of a generic-autopilot ground rover in ArduRover mode numbering."""
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if status.armed:
        base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    if status.mode == MODE_GUIDED:
        base |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
    if status.mode == MODE_AUTO:
        base |= mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_GROUND_ROVER, mavlink2.MAV_AUTOPILOT_GENERIC,
                                base, status.mode & 0xFFFFFFFF, system_state(status))


def sys_status(mav: Any, status: VehicleStatus, errors_comm: int) -> Any:
    """SYS_STATUS: motor outputs, battery, fence-health quirk, link errors."""
    present, enabled, health = _MOTORS, 0, _FENCE
    if status.armed:
        enabled |= _MOTORS
    if not (status.failsafe or status.estop):
        health |= _MOTORS
    volts, amps = status.battery_voltage_v, status.battery_current_a
    if volts is not None and math.isfinite(volts):
        present |= _BATTERY
        enabled |= _BATTERY
        health |= _BATTERY
        voltage_mv = min(max(int(round(volts * 1000.0)), 0), 65534)
    else:
        voltage_mv = 65535
    current_ca = (min(max(int(round(amps * 100.0)), -32767), 32767)
                  if amps is not None and math.isfinite(amps) else -1)
    return mav.sys_status_encode(present, enabled, health, 0, voltage_mv, current_ca, -1,
                                 0, min(errors_comm, 65535), 0, 0, 0, 0)


def system_time(mav: Any, ctx: Context, unix_s: float) -> Any:
    """SYSTEM_TIME: wall clock and time since boot."""
    return mav.system_time_encode(int(unix_s * 1e6), boot_ms(ctx))


def local_position(mav: Any, ctx: Context, status: VehicleStatus) -> Any:
    """LOCAL_POSITION_NED of the pose; velocity along the heading."""
    speed, theta = _f(status.speed_mps), _f(status.theta_rad)
    return mav.local_position_ned_encode(boot_ms(ctx), _f(status.x1_m), _f(status.x2_m), 0.0,
                                         speed * math.cos(theta), speed * math.sin(theta), 0.0)


def attitude(mav: Any, ctx: Context, status: VehicleStatus) -> Any:
    """ATTITUDE: level, yaw = theta wrapped to (-pi, pi]."""
    theta = _f(status.theta_rad)
    yaw = math.atan2(math.sin(theta), math.cos(theta))
    return mav.attitude_encode(boot_ms(ctx), 0.0, 0.0, yaw, 0.0, 0.0, _f(status.yaw_rate_radps))


def nav_controller(mav: Any, status: VehicleStatus) -> Any:
    """NAV_CONTROLLER_OUTPUT (see the module notes for the field use)."""
    bearing, dist = 0, 0
    if status.target_x1_m is not None and status.target_x2_m is not None:
        dx, dy = status.target_x1_m - _f(status.x1_m), status.target_x2_m - _f(status.x2_m)
        if math.isfinite(dx) and math.isfinite(dy):
            bearing = _wrap_deg(math.atan2(dy, dx))
            dist = min(int(round(math.hypot(dx, dy))), 65535)
    nav_bearing = _wrap_deg(status.reference_heading_rad) if status.reference_heading_rad is not None else 0
    return mav.nav_controller_output_encode(0.0, 0.0, nav_bearing, bearing, dist,
                                            _f(status.law_error), 0.0, _f(status.cross_track_error_m))


def wheel_distance(mav: Any, ctx: Context, status: VehicleStatus) -> Any:
    """WHEEL_DISTANCE of (left, right)."""
    left, right = status.wheel_distance_m
    distances = [_f(left), _f(right)] + [0.0] * 14
    return mav.wheel_distance_encode(int(max(ctx.now_s - ctx.boot_s, 0.0) * 1e6), 2, distances)


def home_position(mav: Any, ctx: Context) -> Any:
    """HOME_POSITION: the local origin."""
    o = ctx.origin
    return mav.home_position_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                    int(round(o.alt_m * 1000.0)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, int(max(ctx.now_s - ctx.boot_s, 0.0) * 1e6))


def autopilot_version(mav: Any, ctx: Context) -> Any:
    """AUTOPILOT_VERSION with the capabilities actually implemented."""
    major, minor, patch = ctx.version
    sw = ((major & 0xFF) << 24) | ((minor & 0xFF) << 16) | ((patch & 0xFF) << 8) | mavlink2.FIRMWARE_VERSION_TYPE_DEV
    zeros8 = [0] * 8
    return mav.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, 0)


def mission_current(mav: Any, status: VehicleStatus, waypoint_count: int) -> Any:
    """MISSION_CURRENT; seq counts home as item 0, ``total`` excludes it."""
    index, reached = status.mission_index, status.mission_reached_index
    if waypoint_count == 0:
        seq, state = 0, mavlink2.MISSION_STATE_NO_MISSION
    else:
        seq = (index + 1) if index is not None else 1
        if reached is not None and reached >= waypoint_count - 1:
            seq, state = waypoint_count, mavlink2.MISSION_STATE_COMPLETE
        elif index is None:
            state = mavlink2.MISSION_STATE_NOT_STARTED
        elif status.mode == MODE_AUTO:
            state = mavlink2.MISSION_STATE_ACTIVE
        else:
            state = mavlink2.MISSION_STATE_PAUSED
    mode = 1 if status.mode == MODE_AUTO else 2
    return mav.mission_current_encode(min(seq, 65535), min(waypoint_count, 65535), state, mode)


def current_mode(mav: Any, status: VehicleStatus) -> Any:
    """CURRENT_MODE (standard-modes protocol)."""
    std = STANDARD_MODES.get(status.mode, mavlink2.MAV_STANDARD_MODE_NON_STANDARD)
    return mav.current_mode_encode(std, status.mode, status.mode)


def available_modes(mav: Any, modes: Sequence[int], index: int) -> Any:
    """AVAILABLE_MODES for ``modes[index - 1]`` (``index`` counts from 1)."""
    mode = modes[index - 1]
    std = STANDARD_MODES.get(mode, mavlink2.MAV_STANDARD_MODE_NON_STANDARD)
    return mav.available_modes_encode(len(modes), index, std, mode, 0,
                                      MODE_NAMES.get(mode, f"MODE{mode}").encode("ascii"))
