"""What the campaign's ground station does in each case: arm and AUTO, then upload a mission, or flood.

:class:`GcsScript` arms the robot and selects AUTO (until the vehicle shows
it); :class:`MissionScript` then uploads :func:`mission_waypoints` and jumps
from item :data:`JUMP_AFTER_ITEM` to :data:`JUMP_TO_ITEM`;
:class:`FloodScript` floods the endpoint with packet fragments;
:class:`ParamFloodScript` with PARAM_SETs of a changed gain; :class:`SurveyScript`
uploads a long survey (:func:`survey_waypoints`). The cases and
their checks: :mod:`hil_sim.campaign.gcs_cases`.
"""

from __future__ import annotations

import math
import socket
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from hil_sim.campaign.gcs_station import UdpGcs

#: Waypoints of the uploaded mission (items 1..n; item 0 is home).
MISSION_WAYPOINTS = 40
#: Radius of the mission's loop (m): 35 of its waypoints 0.7 m apart (see :func:`mission_waypoints`).
MISSION_RADIUS_M = 4.0
#: Once this item is reached the ground station makes :data:`JUMP_TO_ITEM` current (a second plan, off
#: the cycle too), and the robot flies the last items to the mission's end.
JUMP_AFTER_ITEM = 3
JUMP_TO_ITEM = 39
#: Fragments a second, and how long the flood lasts (s).
FLOOD_DATAGRAMS_PER_S = 20_000.0
FLOOD_DURATION_S = 3.0
#: PARAM_SETs a second, and how long that flood lasts (s): a station writing a gain as fast as it can.
PARAM_FLOOD_PER_S = 500.0
PARAM_FLOOD_DURATION_S = 10.0
#: The gain the PARAM_SET flood writes, and the values it alternates (its default, and 1 % off).
PARAM_FLOOD_NAME = "CTL_POLE_C1"
PARAM_FLOOD_VALUES = (0.7, 0.707)


def mission_items(waypoints: list[tuple[float, float]]) -> list[Any]:
    """MISSION_ITEM_INT home (item 0, the origin) and one NAV_WAYPOINT per waypoint, MAV_FRAME_LOCAL_NED.

    Local frames carry metres x 1e4 in the ``_INT`` message (the spec; see :mod:`link.mavlink.mission`).
    """
    points = [(0.0, 0.0), *waypoints]
    return [mavlink2.MAVLink_mission_item_int_message(1, 1, seq, mavlink2.MAV_FRAME_LOCAL_NED,
                                                      mavlink2.MAV_CMD_NAV_WAYPOINT, int(seq == 0), 1,
                                                      0, 0, 0, math.nan, round(n * 1e4), round(e * 1e4), 0.0, 0)
            for seq, (n, e) in enumerate(points)]


def mission_waypoints() -> list[tuple[float, float]]:
    """The mission's :data:`MISSION_WAYPOINTS` waypoints (x1 north, x2 east; m).

    Items 1-3 along the x1 axis, 0.6 m apart; items 4-38 once round a circle
    of radius :data:`MISSION_RADIUS_M` standing on that axis (a 25 m loop,
    about 1700 steps at T = 0.05 s), which closes just before item 39; items
    39-40 go on along the axis. Jumping from item 3 to item 39 is a straight
    line, so the robot flies the start and the end of the mission without the
    loop.
    """
    line = [(0.6 * (i + 1), 0.0) for i in range(3)]
    cx, cy, n = 2.4, MISSION_RADIUS_M, MISSION_WAYPOINTS - 5
    loop = [(cx + MISSION_RADIUS_M * math.cos(math.radians(-90.0 + 360.0 * (j + 1) / (n + 1))),
             cy + MISSION_RADIUS_M * math.sin(math.radians(-90.0 + 360.0 * (j + 1) / (n + 1)))) for j in range(n)]
    return [*line, *loop, (2.4, 0.0), (3.0, 0.0)]


def survey_waypoints(leg_m: float = 600.0) -> list[tuple[float, float]]:
    """A lawnmower survey of 8 waypoints: legs of ``leg_m`` along x1 (north), 4 m apart along x2 (east)."""
    return [(leg_m if i % 4 in (0, 3) else 0.0, 4.0 * ((i + 1) // 2)) for i in range(8)]


class GcsScript:
    """What the ground station does: heartbeats, arm and AUTO (until the vehicle shows it, once), then :meth:`act`.

    Attributes
    ----------
    t_auto_s
        When the vehicle first showed armed, AUTO (monotonic; ``None``: never).
    """

    def __init__(self, gcs: UdpGcs) -> None:
        self.gcs = gcs
        self.t_auto_s: float | None = None
        self._next_beat_s = 0.0
        self._next_arm_s = 0.0

    def step(self, now_s: float, new: list[Any]) -> None:
        """One poll of the ground station."""
        gcs = self.gcs
        if gcs.peer is None:
            return
        if now_s >= self._next_beat_s:
            gcs.heartbeat()
            self._next_beat_s = now_s + 1.0
        if self.t_auto_s is None:
            if gcs.in_auto():
                self.t_auto_s = now_s
            elif now_s >= self._next_arm_s:
                gcs.arm_auto()
                self._next_arm_s = now_s + 1.0
            return
        self.act(now_s, new)

    def act(self, now_s: float, new: list[Any]) -> None:
        """The case's own part, once the robot is in AUTO."""


class MissionScript(GcsScript):
    """Uploads :func:`mission_waypoints` ``delay_s`` after AUTO; once item :data:`JUMP_AFTER_ITEM` is
    reported reached, makes item :data:`JUMP_TO_ITEM` the current one (the loop would take 80 s).

    It answers the vehicle's item requests (MISSION_REQUEST_INT, or the legacy MISSION_REQUEST).
    """

    def __init__(self, gcs: UdpGcs, *, delay_s: float = 2.0) -> None:
        super().__init__(gcs)
        self.items = mission_items(mission_waypoints())
        self.delay_s = delay_s
        self.t_upload_s: float | None = None
        self.t_ack_s: float | None = None
        self.t_jump_s: float | None = None
        self.ack_type: int | None = None
        self.items_sent = 0
        self.reached: list[int] = []
        self.reached_at_s: list[float] = []

    def act(self, now_s: float, new: list[Any]) -> None:
        """Start the upload once; answer item requests; note the MISSION_ACK; jump once."""
        assert self.t_auto_s is not None
        if self.t_upload_s is None and now_s - self.t_auto_s >= self.delay_s:
            self.gcs.send(mavlink2.MAVLink_mission_count_message(1, 1, len(self.items), 0))
            self.t_upload_s = now_s
        for msg in new:
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(self.items):
                self.gcs.send(self.items[msg.seq])
                self.items_sent += 1
            elif kind == "MISSION_ACK" and self.t_upload_s is not None and self.ack_type is None:
                self.t_ack_s, self.ack_type = now_s, int(msg.type)
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.append(int(msg.seq))
                self.reached_at_s.append(now_s)
        if self.t_jump_s is None and JUMP_AFTER_ITEM in self.reached:
            self.gcs.send(mavlink2.MAVLink_mission_set_current_message(1, 1, JUMP_TO_ITEM))
            self.t_jump_s = now_s


class FloodScript(GcsScript):
    """``delay_s`` after AUTO, a second socket floods the endpoint with 10-byte HEARTBEAT prefixes."""

    def __init__(self, gcs: UdpGcs, *, delay_s: float = 1.0, rate_per_s: float = FLOOD_DATAGRAMS_PER_S,
                 duration_s: float = FLOOD_DURATION_S) -> None:
        super().__init__(gcs)
        self.delay_s, self.rate_per_s, self.duration_s = delay_s, rate_per_s, duration_s
        other = mavlink2.MAVLink(None, srcSystem=6, srcComponent=8)
        self.fragment: bytes = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(other)[:10]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.t_start_s: float | None = None
        self.sent = 0
        self.send_errors = 0

    def act(self, now_s: float, new: list[Any]) -> None:
        """Send the fragments due by ``now_s`` (while the flood lasts)."""
        assert self.t_auto_s is not None and self.gcs.peer is not None
        if self.t_start_s is None:
            if now_s - self.t_auto_s < self.delay_s:
                return
            self.t_start_s = now_s
        elapsed = min(now_s - self.t_start_s, self.duration_s)
        due = int(elapsed * self.rate_per_s) - self.sent
        for _ in range(max(0, due)):
            try:
                self.sock.sendto(self.fragment, self.gcs.peer)
            except OSError:  # the vehicle's socket closed at its end; count, go on
                self.send_errors += 1
            self.sent += 1

    def close(self) -> None:
        """Close the flooding socket."""
        self.sock.close()


class ParamFloodScript(GcsScript):
    """``delay_s`` after AUTO, PARAM_SETs of :data:`PARAM_FLOOD_NAME` at ``rate_per_s`` for ``duration_s``,
    alternating :data:`PARAM_FLOOD_VALUES` (each one a change: a new controller each time), while the
    station's heartbeats go on once a second. The PARAM_VALUE answers are counted from what it received."""

    def __init__(self, gcs: UdpGcs, *, delay_s: float = 1.0, rate_per_s: float = PARAM_FLOOD_PER_S,
                 duration_s: float = PARAM_FLOOD_DURATION_S) -> None:
        super().__init__(gcs)
        self.delay_s, self.rate_per_s, self.duration_s = delay_s, rate_per_s, duration_s
        self.t_start_s: float | None = None
        self.sent = 0

    def act(self, now_s: float, new: list[Any]) -> None:
        """Send the PARAM_SETs due by ``now_s`` (while the flood lasts)."""
        assert self.t_auto_s is not None
        if self.t_start_s is None:
            if now_s - self.t_auto_s < self.delay_s:
                return
            self.t_start_s = now_s
        elapsed = min(now_s - self.t_start_s, self.duration_s)
        for _ in range(max(0, int(elapsed * self.rate_per_s) - self.sent)):
            value = PARAM_FLOOD_VALUES[self.sent % 2]
            self.gcs.send(mavlink2.MAVLink_param_set_message(1, 1, PARAM_FLOOD_NAME.encode(), value,
                                                             mavlink2.MAV_PARAM_TYPE_REAL32))
            self.sent += 1

    def answers(self) -> int:
        """PARAM_VALUEs of :data:`PARAM_FLOOD_NAME` received."""
        return sum(1 for _, m in self.gcs.of_type("PARAM_VALUE") if m.param_id == PARAM_FLOOD_NAME)


class SurveyScript(GcsScript):
    """Uploads :func:`survey_waypoints` ``delay_s`` after AUTO; answers the item requests; notes the ACK."""

    def __init__(self, gcs: UdpGcs, *, delay_s: float = 2.0) -> None:
        super().__init__(gcs)
        self.items = mission_items(survey_waypoints())
        self.delay_s = delay_s
        self.t_upload_s: float | None = None
        self.t_ack_s: float | None = None
        self.ack_type: int | None = None
        self.items_sent = 0

    def act(self, now_s: float, new: list[Any]) -> None:
        """Start the upload once; answer item requests; note the MISSION_ACK."""
        assert self.t_auto_s is not None
        if self.t_upload_s is None and now_s - self.t_auto_s >= self.delay_s:
            self.gcs.send(mavlink2.MAVLink_mission_count_message(1, 1, len(self.items), 0))
            self.t_upload_s = now_s
        for msg in new:
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(self.items):
                self.gcs.send(self.items[msg.seq])
                self.items_sent += 1
            elif kind == "MISSION_ACK" and self.t_upload_s is not None and self.ack_type is None:
                self.t_ack_s, self.ack_type = now_s, int(msg.type)
