"""External poses: ODOMETRY and VISION_POSITION_ESTIMATE, as ArduPilot takes them from a companion computer.

Each handler (listed in :data:`~link.mavlink.dispatch.HANDLERS`, and in
:data:`POSE_HANDLERS` for the companion's own link,
:class:`~link.mavlink.companion.CompanionLink`) decodes one message into an
:class:`~link.mavlink.records.ExternalPose` in the paper's frame and puts it
in the link's :class:`PoseInbox`, which the runtime's pose source
(:mod:`link.runtime.mavlink_pose`) drains once a cycle. Refused, each
counted by reason (never raised, never passed on):

- ``pose_refused_source``: not from the configured ``pose_system_id`` /
  ``pose_component_id`` (signing, when on, already dropped what was not
  signed with the key, as for commands);
- ``pose_refused_frame``: an ODOMETRY ``frame_id`` not in :data:`FRAMES`;
- ``pose_refused_invalid``: a position that is not finite, or a quaternion
  that is no rotation;
- ``pose_refused_quality``: ODOMETRY ``quality`` -1 (failed) or below
  ``pose_min_quality``;
- ``pose_unused``: no pose source drains this link (``[localisation]`` off);
- ``pose_dropped``: more than :data:`POSE_INBOX_MAX` waiting (the oldest go).

Frames (:data:`FRAMES`): the paper's plane is local NED seen from above
(``x1`` north, ``x2`` east, ``theta`` from north towards east). ODOMETRY in
``MAV_FRAME_LOCAL_NED`` and ``MAV_FRAME_LOCAL_FRD`` (ArduPilot's only one: an
earth-fixed frame whose x is the vehicle's forward at the start, axes as
NED's) map with no change; ``MAV_FRAME_LOCAL_ENU`` and ``MAV_FRAME_LOCAL_FLU``
(ROS's) with y and the heading's sense flipped. VISION_POSITION_ESTIMATE has
no frame field: it is taken as NED (ArduPilot: the vision frame, FRD). The
heading is the quaternion's yaw (ODOMETRY; a NaN ``q[0]`` means none) or
``yaw`` (VISION_POSITION_ESTIMATE; NaN: none). The covariance is the
position's (``[0] xx, [1] xy, [6] yy``) and the yaw's (``[20]``) of the
upper-right triangle; a NaN ``[0]`` means unknown. Velocities and z are not
used: the wheels measure the motion, the pose is what they cannot.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.records import ExternalPose

M = mavlink2
#: Poses a link keeps for the pose source (at 50 Hz, more than 0.6 s of them): the oldest go first.
POSE_INBOX_MAX = 32
_HALF_PI = 0.5 * math.pi
#: ``(x, y, yaw, var_x, cov_xy, var_y) -> (x1, x2, theta, var_x1, cov_x1x2, var_x2)`` of a pose frame.
FrameMap = Callable[[float, float, float | None, float, float, float],
                    tuple[float, float, float | None, float, float, float]]


def _ned(x: float, y: float, yaw: float | None, vx: float, cxy: float, vy: float
         ) -> tuple[float, float, float | None, float, float, float]:
    return x, y, yaw, vx, cxy, vy


def _enu(x: float, y: float, yaw: float | None, vx: float, cxy: float, vy: float
         ) -> tuple[float, float, float | None, float, float, float]:
    # x east, y north, yaw from east towards north: north = y, east = x, heading = 90 deg - yaw.
    return y, x, None if yaw is None else _HALF_PI - yaw, vy, cxy, vx


def _flu(x: float, y: float, yaw: float | None, vx: float, cxy: float, vy: float
         ) -> tuple[float, float, float | None, float, float, float]:
    # x forward, y left, yaw towards the left: FRD with y and the heading's sense flipped.
    return x, -y, None if yaw is None else -yaw, vx, -cxy, vy


#: ODOMETRY ``frame_id`` -> how its pose maps to the paper's frame (see the module docstring).
FRAMES: dict[int, FrameMap] = {
    M.MAV_FRAME_LOCAL_NED: _ned,
    M.MAV_FRAME_LOCAL_FRD: _ned,
    M.MAV_FRAME_LOCAL_ENU: _enu,
    M.MAV_FRAME_LOCAL_FLU: _flu,
}


class PoseInbox:
    """The external poses a link received, waiting for the runtime's pose source (bounded).

    Parameters
    ----------
    cfg
        The ``[mavlink]`` section: who may send poses (``pose_system_id``,
        ``pose_component_id``) and the quality floor.
    counters
        The link's counters (``pose_*``).
    """

    def __init__(self, cfg: MavlinkConfig, counters: dict[str, int]) -> None:
        self.system_id = cfg.pose_system_id if cfg.pose_system_id is not None else cfg.system_id
        self.component_id = cfg.pose_component_id
        self.min_quality = cfg.pose_min_quality
        self.counters = counters
        self._poses: deque[ExternalPose] = deque()

    def accepts(self, msg: Any) -> bool:
        """Whether ``msg`` comes from the configured system and component (counted when not)."""
        ok = msg.get_srcSystem() == self.system_id and (
            self.component_id is None or msg.get_srcComponent() == self.component_id)
        if not ok:
            self.counters["pose_refused_source"] += 1
        return ok

    def put(self, pose: ExternalPose) -> None:
        """Keep ``pose`` for the next :meth:`take`; past :data:`POSE_INBOX_MAX` the oldest is dropped."""
        if len(self._poses) >= POSE_INBOX_MAX:
            self._poses.popleft()
            self.counters["pose_dropped"] += 1
        self._poses.append(pose)
        self.counters["pose_accepted"] += 1

    def take(self) -> list[ExternalPose]:
        """The poses received since the last call, oldest first."""
        out = list(self._poses)
        self._poses.clear()
        return out


class PoseLink(Protocol):
    """What a pose handler needs of its link: its counters and its inbox (``None``: nobody drains it)."""

    counters: dict[str, int]
    pose_inbox: PoseInbox | None


def _yaw_of(q: Any) -> float | None | bool:
    """The yaw of quaternion ``q = (w, x, y, z)``; ``None``: none given (NaN w); ``False``: not a rotation."""
    w, x, y, z = (float(c) for c in q)
    if math.isnan(w):
        return None
    n2 = w * w + x * x + y * y + z * z
    if not (math.isfinite(n2) and 0.25 < n2 < 2.25):
        return False
    return math.atan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))


def _covariance(cov: Any) -> tuple[float, float, float, float]:
    """``(var_x, cov_xy, var_y, var_yaw)`` of a 21-element upper-right triangle; NaNs when unknown."""
    c = [float(v) for v in cov]
    if len(c) < 21 or math.isnan(c[0]):
        return math.nan, math.nan, math.nan, math.nan
    return c[0], c[1], c[6], c[20]


def _put(v: PoseLink, inbox: PoseInbox, msg: Any, now_s: float, stamp_usec: int, frame: FrameMap,
         x: float, y: float, yaw: float | None, cov: Any, reset_counter: int, quality: int) -> None:
    if not (math.isfinite(x) and math.isfinite(y)):
        v.counters["pose_refused_invalid"] += 1
        return
    var_x, cov_xy, var_y, var_yaw = _covariance(cov)
    x1, x2, theta, vx1, cx12, vx2 = frame(x, y, yaw, var_x, cov_xy, var_y)
    inbox.put(ExternalPose(now_s, int(stamp_usec), x1, x2, theta, vx1, cx12, vx2, var_yaw, int(reset_counter),
                           int(quality), (msg.get_srcSystem(), msg.get_srcComponent())))


def _inbox(v: PoseLink, msg: Any) -> PoseInbox | None:
    inbox = v.pose_inbox
    if inbox is None:
        v.counters["pose_unused"] += 1
        return None
    return inbox if inbox.accepts(msg) else None


def on_odometry(v: PoseLink, msg: Any, now_s: float) -> None:
    """ODOMETRY: the pose, in any frame of :data:`FRAMES`, with its covariance, ``reset_counter``, ``quality``."""
    inbox = _inbox(v, msg)
    if inbox is None:
        return
    frame = FRAMES.get(msg.frame_id)
    if frame is None:
        v.counters["pose_refused_frame"] += 1
        return
    quality = int(getattr(msg, "quality", 0))
    if quality < 0 or quality < inbox.min_quality:
        v.counters["pose_refused_quality"] += 1
        return
    yaw = _yaw_of(msg.q)
    if yaw is False:
        v.counters["pose_refused_invalid"] += 1
        return
    _put(v, inbox, msg, now_s, msg.time_usec, frame, float(msg.x), float(msg.y),
         None if yaw is None else float(yaw), msg.pose_covariance, getattr(msg, "reset_counter", 0), quality)


def on_vision_position_estimate(v: PoseLink, msg: Any, now_s: float) -> None:
    """VISION_POSITION_ESTIMATE: the pose in NED (ArduPilot's vision frame), covariance and ``reset_counter``."""
    inbox = _inbox(v, msg)
    if inbox is None:
        return
    yaw = float(msg.yaw)
    _put(v, inbox, msg, now_s, msg.usec, _ned, float(msg.x), float(msg.y), yaw if math.isfinite(yaw) else None,
         getattr(msg, "covariance", ()), getattr(msg, "reset_counter", 0), 0)


#: The companion link's handlers (the ground-station link has them in its own table, with the rest).
POSE_HANDLERS: dict[str, Callable[[Any, Any, float], None]] = {
    "ODOMETRY": on_odometry,
    "VISION_POSITION_ESTIMATE": on_vision_position_estimate,
}
