"""Telemetry messages built from a :class:`~link.mavlink.records.VehicleStatus`.

:class:`Telemetry` builds each message from the status, the time since boot
and its own constants (origin, modes, version): no socket, no clock. Each
builder returns a :data:`Frame`, the message class and its fields, which
:class:`~link.mavlink.framing.Framer` packs. Field choices, in the local
frame of :mod:`link.mavlink.records` (x north = x1, y east = x2, yaw =
theta):

* HEARTBEAT: MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_ARDUPILOTMEGA (the identity
  is an ArduPilot-compatible rover: ``docs/mavlink.md`` says why),
  CUSTOM_MODE_ENABLED (+ SAFETY_ARMED, + GUIDED_ENABLED in the modes the
  autopilot drives, as ArduPilot Rover sets it), ArduRover custom mode,
  MAV_STATE from the failsafe flags.
* SYS_STATUS: motor outputs present (enabled when armed, unhealthy in a
  failsafe), PREARM_CHECK present and enabled, healthy while the pre-arm
  checks pass (as ArduPilot sets it; MAVSDK's ``is_armable``), battery
  when the drives report it, and the GEOFENCE health bit set (no fence;
  MAVProxy prints "fence breach" otherwise).
* GLOBAL_POSITION_INT: the local pose through the published origin (home),
  altitude the origin's, relative altitude 0 (a ground robot).
* NAV_CONTROLLER_OUTPUT: ``xtrack_error`` is the status's cross-track error;
  ``alt_error`` carries the active law's error e1 (a rover has no altitude;
  MAVLink has no field of its own for it); ``nav_bearing`` is the reference
  heading, ``target_bearing``/``wp_dist`` point at the current waypoint.
* WHEEL_DISTANCE: two wheels, (left, right), cumulative metres.
* EKF_STATUS_REPORT (ArduPilot's, with ``[localisation]`` on): the flags of
  a solution from the wheels (attitude, horizontal velocity, relative
  position), absolute position while external poses are fused, GPS_GLITCHING
  while they are refused; ``pos_horiz_variance`` the newest pose's
  innovation test ratio (ArduPilot's meaning of its "variances"), the rest
  0 (not measured). SYS_STATUS then also carries VISION_POSITION: present
  and enabled, healthy while absolute and not refusing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.mission import EARTH_RADIUS_M, LocalOrigin
from link.mavlink.records import MODE_AUTO, MODE_GUIDED, MODE_HOLD, MODE_NAMES, VehicleStatus

M = mavlink2
#: A message to send: its pymavlink class and its fields in constructor order.
Frame = tuple[type, tuple[Any, ...]]

AUTOPILOT = M.MAV_AUTOPILOT_ARDUPILOTMEGA
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
STANDARD_MODES = {MODE_HOLD: M.MAV_STANDARD_MODE_POSITION_HOLD,
                  MODE_AUTO: M.MAV_STANDARD_MODE_MISSION}
_MOTORS = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_BATTERY = M.MAV_SYS_STATUS_SENSOR_BATTERY
_FENCE = M.MAV_SYS_STATUS_GEOFENCE
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
_MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version, as pymavlink's heartbeat_encode fills it in
_VISION = M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
#: EKF_STATUS_REPORT's flags of a solution from the wheels alone; with fused poses, and refusing them.
_EKF_RELATIVE = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_REL | M.EKF_PRED_POS_HORIZ_REL)
_EKF_ABSOLUTE = M.EKF_POS_HORIZ_ABS | M.EKF_PRED_POS_HORIZ_ABS
_EKF_GLITCH = M.EKF_GPS_GLITCHING


def system_state(status: VehicleStatus) -> int:
    """MAV_STATE for the heartbeat."""
    if status.booting:
        return _STATE_BOOT
    if status.estop:
        return _STATE_EMERGENCY
    if status.failsafe:
        return _STATE_CRITICAL
    return _STATE_ACTIVE if status.armed else _STATE_STANDBY


def _f(value: float | None) -> float:
    return float(value) if value is not None and math.isfinite(value) else 0.0


def _clamp(value: float, low: int, high: int) -> int:
    return min(max(int(round(value)), low), high)


def _wrap_deg(rad: float) -> int:
    deg = math.degrees(rad)
    return int(round((deg + 180.0) % 360.0 - 180.0)) if math.isfinite(deg) else 0


_STATE_BOOT, _STATE_EMERGENCY, _STATE_CRITICAL = int(M.MAV_STATE_BOOT), int(M.MAV_STATE_EMERGENCY), int(
    M.MAV_STATE_CRITICAL)
_STATE_ACTIVE, _STATE_STANDBY = int(M.MAV_STATE_ACTIVE), int(M.MAV_STATE_STANDBY)
_UNARMED_BASE = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class Telemetry:
    """The builders, with what they need besides the status: origin, modes, version.

    Every builder takes ``t_boot_ms`` (:meth:`boot_ms`, computed once per
    round) and the status and returns a :data:`Frame`. They are methods
    with the origin's constants computed once because the streamed ones run
    in the control cycle: each costs about a microsecond.

    Parameters
    ----------
    origin
        The local frame's geodetic origin (home).
    modes
        The ArduRover modes offered (AVAILABLE_MODES).
    version
        ``(major, minor, patch)`` for AUTOPILOT_VERSION.
    """

    def __init__(self, origin: LocalOrigin, modes: Sequence[int], version: tuple[int, int, int]) -> None:
        self.origin = origin
        self.modes = tuple(modes)
        self.version = version
        self._lat0, self._lon0 = origin.lat_deg, origin.lon_deg
        # LocalOrigin.to_global's scale factors, degrees per metre north and east
        self._deg_per_m_north = math.degrees(1.0 / EARTH_RADIUS_M)
        self._deg_per_m_east = math.degrees(1.0 / (EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))))
        self._alt_mm = _clamp(origin.alt_m * 1000.0, -2**31, 2**31 - 1)

    @staticmethod
    def boot_ms(boot_s: float, now_s: float) -> int:
        """``time_boot_ms``: milliseconds since the first service() call (wraps at 2^32)."""
        return int(max(now_s - boot_s, 0.0) * 1000.0) & 0xFFFFFFFF

    def heartbeat(self, t_ms: int, status: VehicleStatus) -> Frame:
        """HEARTBEAT of an ArduPilot-compatible ground rover in ArduRover mode numbering."""
        base = _UNARMED_BASE
        mode = status.mode
        if status.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if mode == MODE_GUIDED or mode == MODE_AUTO:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED  # ArduPilot Rover: set in the modes the autopilot drives
        return M.MAVLink_heartbeat_message, (M.MAV_TYPE_GROUND_ROVER, AUTOPILOT, base, mode & 0xFFFFFFFF,
                                             system_state(status), _MAVLINK_VERSION)

    def sys_status(self, t_ms: int, status: VehicleStatus, errors_comm: int = 0) -> Frame:
        """SYS_STATUS: motor outputs, pre-arm checks, battery, fence-health quirk, link errors."""
        present, enabled, health = _MOTORS | _PREARM, _PREARM, _FENCE
        if status.armed:
            enabled |= _MOTORS
        if not (status.failsafe or status.estop):
            health |= _MOTORS
        if status.prearm_ok:
            health |= _PREARM
        est = status.estimator
        if est is not None:
            present |= _VISION
            enabled |= _VISION
            if est.absolute and not est.rejecting:
                health |= _VISION
        volts, amps = status.battery_voltage_v, status.battery_current_a
        if volts is not None and math.isfinite(volts):
            present |= _BATTERY
            enabled |= _BATTERY
            health |= _BATTERY
            voltage_mv = _clamp(volts * 1000.0, 0, 65534)
        else:
            voltage_mv = 65535
        current_ca = _clamp(amps * 100.0, -32767, 32767) if amps is not None and math.isfinite(amps) else -1
        return M.MAVLink_sys_status_message, (present, enabled, health, 0, voltage_mv, current_ca, -1,
                                              0, min(errors_comm, 65535), 0, 0, 0, 0, 0, 0, 0)

    def system_time(self, t_ms: int, unix_s: float) -> Frame:
        """SYSTEM_TIME: wall clock and time since boot."""
        return M.MAVLink_system_time_message, (int(unix_s * 1e6), t_ms)

    def local_position(self, t_ms: int, status: VehicleStatus) -> Frame:
        """LOCAL_POSITION_NED of the pose; velocity along the heading."""
        speed, theta = _f(status.speed_mps), _f(status.theta_rad)
        return M.MAVLink_local_position_ned_message, (t_ms, _f(status.x1_m), _f(status.x2_m), 0.0,
                                                      speed * math.cos(theta), speed * math.sin(theta), 0.0)

    def global_position(self, t_ms: int, status: VehicleStatus) -> Frame:
        """GLOBAL_POSITION_INT: the local pose through the origin (home); what a map shows.

        The same local tangent plane as :meth:`LocalOrigin.to_global`; altitude
        the origin's, relative altitude 0 (a ground robot), velocity along the
        heading in cm/s, heading in centidegrees.
        """
        speed, theta = _f(status.speed_mps), _f(status.theta_rad)
        lat = self._lat0 + _f(status.x1_m) * self._deg_per_m_north
        lon = (self._lon0 + _f(status.x2_m) * self._deg_per_m_east + 180.0) % 360.0 - 180.0
        heading_cdeg = int(math.degrees(theta) % 360.0 * 100.0) % 36000
        return M.MAVLink_global_position_int_message, (
            t_ms, _clamp(lat * 1e7, -900_000_000, 900_000_000), _clamp(lon * 1e7, -1_800_000_000, 1_800_000_000),
            self._alt_mm, 0, _clamp(speed * math.cos(theta) * 100.0, -32767, 32767),
            _clamp(speed * math.sin(theta) * 100.0, -32767, 32767), 0, heading_cdeg)

    def attitude(self, t_ms: int, status: VehicleStatus) -> Frame:
        """ATTITUDE: level, yaw = theta wrapped to (-pi, pi]."""
        theta = _f(status.theta_rad)
        return M.MAVLink_attitude_message, (t_ms, 0.0, 0.0, math.atan2(math.sin(theta), math.cos(theta)),
                                            0.0, 0.0, _f(status.yaw_rate_radps))

    def nav_controller(self, t_ms: int, status: VehicleStatus) -> Frame:
        """NAV_CONTROLLER_OUTPUT (see the module notes for the field use)."""
        bearing, dist = 0, 0
        if status.target_x1_m is not None and status.target_x2_m is not None:
            dx, dy = status.target_x1_m - _f(status.x1_m), status.target_x2_m - _f(status.x2_m)
            if math.isfinite(dx) and math.isfinite(dy):
                bearing = _wrap_deg(math.atan2(dy, dx))
                dist = min(int(round(math.hypot(dx, dy))), 65535)
        nav_bearing = _wrap_deg(status.reference_heading_rad) if status.reference_heading_rad is not None else 0
        return M.MAVLink_nav_controller_output_message, (0.0, 0.0, nav_bearing, bearing, dist,
                                                         _f(status.law_error), 0.0, _f(status.cross_track_error_m))

    def wheel_distance(self, t_ms: int, status: VehicleStatus) -> Frame:
        """WHEEL_DISTANCE of (left, right); ``time_usec`` from the boot time in milliseconds."""
        left, right = status.wheel_distance_m
        return M.MAVLink_wheel_distance_message, (t_ms * 1000, 2, [_f(left), _f(right), *_ZEROS14])

    def ekf_status(self, t_ms: int, status: VehicleStatus) -> Frame | None:
        """EKF_STATUS_REPORT of the fusion (see the module notes); ``None`` without fusion."""
        est = status.estimator
        if est is None:
            return None
        flags = _EKF_RELATIVE
        if est.absolute:
            flags |= _EKF_ABSOLUTE
        if est.rejecting:
            flags |= _EKF_GLITCH
        return M.MAVLink_ekf_status_report_message, (flags, 0.0, _f(est.test_ratio), 0.0, 0.0, 0.0, 0.0)

    def home_position(self, t_ms: int, status: VehicleStatus | None = None) -> Frame:
        """HOME_POSITION: the local origin."""
        o = self.origin
        return M.MAVLink_home_position_message, (
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1000.0)), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_ms * 1000)

    def autopilot_version(self, t_ms: int, status: VehicleStatus | None = None) -> Frame:
        """AUTOPILOT_VERSION with the capabilities actually implemented."""
        major, minor, patch = self.version
        sw = ((major & 0xFF) << 24) | ((minor & 0xFF) << 16) | ((patch & 0xFF) << 8) | M.FIRMWARE_VERSION_TYPE_DEV
        zeros8 = [0] * 8
        return M.MAVLink_autopilot_version_message, (CAPABILITIES, sw, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, 0,
                                                     [0] * 18)

    def mission_current(self, status: VehicleStatus, waypoint_count: int) -> Frame:
        """MISSION_CURRENT; seq counts home as item 0, ``total`` excludes it (as ArduPilot sends it)."""
        seq, state = mission_seq_state(status, waypoint_count)
        mode = 1 if status.mode == MODE_AUTO else 2
        return M.MAVLink_mission_current_message, (min(seq, 65535), min(waypoint_count, 65535), state, mode)

    def position_target(self, t_ms: int, echo: Any) -> Frame:
        """POSITION_TARGET_LOCAL_NED: the active guided setpoint ``echo``, as received."""
        return M.MAVLink_position_target_local_ned_message, (
            t_ms, echo.coordinate_frame, echo.type_mask, echo.x, echo.y, echo.z, echo.vx, echo.vy, echo.vz,
            echo.afx, echo.afy, echo.afz, echo.yaw, echo.yaw_rate)

    def current_mode(self, t_ms: int, status: VehicleStatus) -> Frame:
        """CURRENT_MODE (standard-modes protocol)."""
        std = STANDARD_MODES.get(status.mode, M.MAV_STANDARD_MODE_NON_STANDARD)
        return M.MAVLink_current_mode_message, (std, status.mode, status.mode)

    def available_modes(self, index: int) -> Frame:
        """AVAILABLE_MODES for ``modes[index - 1]`` (``index`` counts from 1)."""
        mode = self.modes[index - 1]
        std = STANDARD_MODES.get(mode, M.MAV_STANDARD_MODE_NON_STANDARD)
        return M.MAVLink_available_modes_message, (len(self.modes), index, std, mode, 0,
                                                   MODE_NAMES.get(mode, f"MODE{mode}").encode("ascii"))


_ZEROS14 = (0.0,) * 14


def mission_seq_state(status: VehicleStatus, waypoint_count: int) -> tuple[int, int]:
    """MISSION_CURRENT's ``(seq, mission_state)``."""
    index, reached = status.mission_index, status.mission_reached_index
    if waypoint_count == 0:
        return 0, int(M.MISSION_STATE_NO_MISSION)
    if reached is not None and reached >= waypoint_count - 1:
        return waypoint_count, int(M.MISSION_STATE_COMPLETE)
    if index is None:
        return 1, int(M.MISSION_STATE_NOT_STARTED)
    seq = min(index, waypoint_count - 1) + 1
    if status.mode == MODE_AUTO and status.armed:
        return seq, int(M.MISSION_STATE_ACTIVE)
    return seq, int(M.MISSION_STATE_PAUSED)
