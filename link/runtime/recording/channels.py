"""The channels of a recording: one table, read by the recorder, both sinks, the layout and the docs.

Frames (Foxglove's 3D panel): the robot's poses are in ``local_ned`` (x1
north, x2 east, z down, the paper's plane: docs/paths.md); ``map`` is the
same origin east-north-up, Foxglove's and ROS's convention (REP 103), so
that a view from above shows north up and east to the right; ``/tf``
carries ``map -> local_ned`` (a half turn about the north-east diagonal)
with every cycle's transforms. The robot's frames are ``base_link`` (the
pose the controller used), ``base_link_true`` (the bench's truth) and
``base_link_odom`` (the wheel odometry's own, with ``[localisation]`` on);
x forward, z down.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The display frame (east, north, up), the poses' frame (north, east, down), the robot's frames.
MAP_FRAME = "map"
PLANE_FRAME = "local_ned"
ROBOT_FRAME = "base_link"
TRUE_FRAME = "base_link_true"
ODOM_FRAME = "base_link_odom"


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One channel: its topic, its schema's name, whether it is sent every cycle, what it holds.

    ``per_cycle`` channels are the ones the live view thins to its rate
    (advertised in the channel's ``rate_hz`` metadata); the others (paths,
    events, frames, messages) are sent as they come.
    """

    topic: str
    schema: str
    per_cycle: bool
    description: str


CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec("/tf", "foxglove.FrameTransforms", True,
                "map -> local_ned, local_ned -> base_link (and base_link_true, base_link_odom where known)"),
    ChannelSpec("/pose/estimate", "foxglove.PoseInFrame", True,
                "The pose the controller used (trace x1_est_m, x2_est_m, theta_est_rad): fused with "
                "[localisation] on, else the odometry"),
    ChannelSpec("/pose/true", "foxglove.PoseInFrame", True, "Where the robot really was (the bench's truth)"),
    ChannelSpec("/pose/odometry", "foxglove.PoseInFrame", True,
                "The wheel odometry's own pose (with [localisation] on: x1_odom_m, x2_odom_m, theta_odom_rad)"),
    ChannelSpec("/pose/reference", "foxglove.PoseInFrame", True,
                "The reference step tracked (x1d_m, x2d_m, thetad_rad)"),
    ChannelSpec("/wheels", "difftrack.Wheels", True, "Wheel speeds commanded, reported by the drives, true"),
    ChannelSpec("/errors", "difftrack.Errors", True, "The paper's output errors, position and cross-track errors"),
    ChannelSpec("/status", "difftrack.Status", True, "The firmware's whole status record"),
    ChannelSpec("/path/reference", "foxglove.SceneUpdate", False,
                "The reference path, at the start and when a mission replaces it (live: every few seconds too)"),
    ChannelSpec("/path/driven", "foxglove.SceneUpdate", False,
                "The driven path (true where known, and estimated), one segment a second"),
    ChannelSpec("/supervisor", "foxglove.Log", False, "Supervisor transitions, refusals and failsafes"),
    ChannelSpec("/can", "difftrack.CanFrame", False, "Every CAN frame of can.log, both ways"),
    ChannelSpec("/mavlink", "difftrack.MavlinkMessage", False, "Every MAVLink message of telemetry.tlog, both ways"),
)

#: Topic -> its channel.
BY_TOPIC: dict[str, ChannelSpec] = {c.topic: c for c in CHANNELS}
