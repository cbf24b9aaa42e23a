"""GUIDED setpoints: SET_POSITION_TARGET_LOCAL_NED to the paper's world frame.

Frames (the world frame is x1 north, x2 east, see :mod:`link.mavlink.records`):

* MAV_FRAME_LOCAL_NED (1): absolute position; velocity in NED axes.
* MAV_FRAME_LOCAL_OFFSET_NED (7): position offset from the robot in NED
  axes; velocity in NED axes.
* MAV_FRAME_BODY_NED (8) and MAV_FRAME_BODY_OFFSET_NED (9): as ArduPilot
  Rover takes them, body axes (forward, right) for both position offsets
  and velocity; MAVProxy's ``velocity`` and ``position`` commands send 8.

``type_mask`` bits mean "ignore" (POSITION_TARGET_TYPEMASK). Position (x
and y together) wins over velocity, yaw and yaw rate, as in ArduPilot
Rover. A body-frame velocity is a forward speed (a differential drive
cannot move sideways: vy is ignored); an NED velocity gives a speed and a
heading. Yaw alone or yaw rate alone turns on the spot. Acceleration and
force are not supported.
"""

from __future__ import annotations

import math
from typing import Any

from link.mavlink.records import GuidedSetpoint, VehicleStatus

LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED = 1, 7, 8, 9
FRAMES = frozenset({LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED})
IGNORE_XY, IGNORE_VXY, IGNORE_YAW, IGNORE_YAW_RATE = 0b11, 0b11000, 1024, 2048


def guided_setpoint(msg: Any, now_s: float, s: VehicleStatus) -> GuidedSetpoint | None:
    """The setpoint of SET_POSITION_TARGET_LOCAL_NED ``msg``, or ``None`` if unusable.

    ``s`` gives the pose for offset and body frames.
    """
    frame, mask = msg.coordinate_frame, msg.type_mask
    if frame not in FRAMES:
        return None
    body = frame in (BODY_NED, BODY_OFFSET_NED)
    cos_t, sin_t = math.cos(s.theta_rad), math.sin(s.theta_rad)
    yaw = msg.yaw if not mask & IGNORE_YAW and math.isfinite(msg.yaw) else None
    yaw_rate = msg.yaw_rate if not mask & IGNORE_YAW_RATE and math.isfinite(msg.yaw_rate) else None
    if not mask & IGNORE_XY:
        if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            return None
        if frame == LOCAL_NED:
            point = (float(msg.x), float(msg.y))
        elif body:
            point = (s.x1_m + msg.x * cos_t - msg.y * sin_t, s.x2_m + msg.x * sin_t + msg.y * cos_t)
        else:
            point = (s.x1_m + msg.x, s.x2_m + msg.y)
        return GuidedSetpoint(now_s, position_m=point)
    if not mask & IGNORE_VXY:
        if not (math.isfinite(msg.vx) and math.isfinite(msg.vy)):
            return None
        if body:
            return GuidedSetpoint(now_s, speed_mps=float(msg.vx), yaw_rate_radps=yaw_rate, heading_rad=yaw)
        speed = math.hypot(msg.vx, msg.vy)
        heading = yaw if yaw is not None else (math.atan2(msg.vy, msg.vx) if speed > 1e-6 else None)
        return GuidedSetpoint(now_s, speed_mps=speed, yaw_rate_radps=yaw_rate, heading_rad=heading)
    if yaw is not None or yaw_rate is not None:
        return GuidedSetpoint(now_s, speed_mps=0.0, yaw_rate_radps=yaw_rate, heading_rad=yaw)
    return None
