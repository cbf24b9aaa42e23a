"""Telemetry stream rates, as SET_MESSAGE_INTERVAL sees them.

Each streamed message has an interval (``None``: off) and a default from
the configuration. Every stream runs on a grid of its interval from the
first service() call, so streams whose intervals divide each other fall due
in the same cycle (the 10 Hz, 5 Hz and 1 Hz messages go out together, in
one datagram, and the cycles between them do no telemetry work at all). A
stream due now is sent once per service() call at most; after a stall it
skips the slots it missed instead of bursting to catch up. HEARTBEAT stays
at 1 Hz whatever a ground station asks (link-loss detection on both sides
counts on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.mavlink.mavlink_config import MavlinkConfig

HEARTBEAT, SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT = 0, 1, 2, 24
ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, MISSION_CURRENT = 30, 32, 33, 42
NAV_CONTROLLER_OUTPUT, POSITION_TARGET_LOCAL_NED = 62, 85
HOME_POSITION, CURRENT_MODE, WHEEL_DISTANCE = 242, 436, 9000
EKF_STATUS_REPORT = 193  # ArduPilot's (ardupilotmega.xml); sent with [localisation] on
AUTOPILOT_VERSION, AVAILABLE_MODES = 148, 435  # on request only
HEARTBEAT_PERIOD_S = 1.0
#: The status messages, shifted off the grid of the others.
_STATUS_GROUP = (HEARTBEAT, SYS_STATUS, SYSTEM_TIME, MISSION_CURRENT, EKF_STATUS_REPORT)
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
#: A slot this close ahead counts as due now: cycle times and the grid are sums of
#: different float steps, and a slot one rounding error late must not split a group.
DUE_EPSILON_S = 1e-6


@dataclass(slots=True)
class Stream:
    """One message's schedule: ``next_s`` is on the grid ``start + phase_s + k * interval_s``."""

    interval_s: float | None
    default_s: float | None
    next_s: float = -math.inf  # the grid starts at the first call (plus phase_s)
    phase_s: float = 0.0


def _every(rate_hz: float | None) -> Stream:
    period = None if rate_hz is None else 1.0 / rate_hz
    return Stream(period, period)


class StreamTable:
    """Intervals of the streamed messages, by message id."""

    def __init__(self, cfg: MavlinkConfig) -> None:
        self.streams: dict[int, Stream] = {
            HEARTBEAT: _every(1.0 / HEARTBEAT_PERIOD_S),
            SYS_STATUS: _every(cfg.status_rate_hz),
            SYSTEM_TIME: _every(cfg.status_rate_hz),
            MISSION_CURRENT: _every(cfg.status_rate_hz),
            EKF_STATUS_REPORT: _every(cfg.status_rate_hz),
            LOCAL_POSITION_NED: _every(cfg.position_rate_hz),
            GLOBAL_POSITION_INT: _every(cfg.position_rate_hz),
            ATTITUDE: _every(cfg.position_rate_hz),
            GPS_RAW_INT: _every(cfg.position_rate_hz),   # sent only where the robot has a GPS
            NAV_CONTROLLER_OUTPUT: _every(cfg.nav_rate_hz),
            POSITION_TARGET_LOCAL_NED: _every(cfg.nav_rate_hz),
            WHEEL_DISTANCE: _every(cfg.wheel_rate_hz),
            HOME_POSITION: _every(None),
            CURRENT_MODE: _every(None),
        }
        fast = [st.default_s for msg_id, st in self.streams.items()
                if st.default_s is not None and msg_id not in _STATUS_GROUP]
        phase = 0.5 * min(fast) if fast else 0.0
        for msg_id in _STATUS_GROUP:
            self.streams[msg_id].phase_s = phase
        self.next_due_s = -math.inf
        self._last_heartbeat_s = -math.inf
        self._early_heartbeat_s: float | None = None

    def _update_next_due(self) -> None:
        next_s = math.inf if self._early_heartbeat_s is None else self._early_heartbeat_s
        for stream in self.streams.values():
            if stream.interval_s is not None and stream.next_s < next_s:
                next_s = stream.next_s
        self.next_due_s = next_s

    def set_interval(self, msg_id: int | None, interval_us: float, now_s: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default, > 0 microseconds.

        Returns the MAV_RESULT: UNSUPPORTED for a message we do not stream,
        DENIED for HEARTBEAT or a bad interval.
        """
        stream = self.streams.get(msg_id) if msg_id is not None else None
        if stream is None:
            return MAV_RESULT_UNSUPPORTED
        if msg_id == HEARTBEAT or not math.isfinite(interval_us) or interval_us < -1:
            return MAV_RESULT_DENIED
        if interval_us == -1:
            stream.interval_s = None
        elif interval_us == 0:
            stream.interval_s = stream.default_s
        else:
            stream.interval_s = interval_us / 1e6
            stream.next_s = now_s
        self._update_next_due()
        return MAV_RESULT_ACCEPTED

    def interval_us(self, msg_id: int | None) -> int:
        """MESSAGE_INTERVAL's value: microseconds, -1 off, 0 not available."""
        stream = self.streams.get(msg_id) if msg_id is not None else None
        if stream is None:
            return 0
        return -1 if stream.interval_s is None else int(round(stream.interval_s * 1e6))

    def send_heartbeat_now(self, now_s: float, early_s: float) -> None:
        """An extra heartbeat now, or ``early_s`` after the last one if that was sooner (its grid stays)."""
        at = max(now_s, self._last_heartbeat_s + early_s)
        self._early_heartbeat_s = at if self._early_heartbeat_s is None else min(at, self._early_heartbeat_s)
        self.next_due_s = min(self.next_due_s, at)

    def due(self, now_s: float) -> list[int]:
        """Ids of the messages to send now; their next times move on along their grids."""
        if now_s + DUE_EPSILON_S < self.next_due_s:
            return []
        out: list[int] = []
        for msg_id, stream in self.streams.items():
            interval = stream.interval_s
            if interval is None or now_s + DUE_EPSILON_S < stream.next_s:
                continue
            if not math.isfinite(stream.next_s):
                stream.next_s = now_s + stream.phase_s  # the first call: the grid starts here
                if stream.phase_s > DUE_EPSILON_S:
                    if msg_id == HEARTBEAT:
                        out.append(msg_id)  # the vehicle announces itself at once, then keeps to its grid
                    continue
            stream.next_s += interval
            if stream.next_s <= now_s + DUE_EPSILON_S:  # late (a stall): skip the missed slots, no burst
                stream.next_s += interval * (math.floor((now_s + DUE_EPSILON_S - stream.next_s) / interval) + 1)
            out.append(msg_id)
        early = self._early_heartbeat_s
        if early is not None and now_s + DUE_EPSILON_S >= early:
            self._early_heartbeat_s = None
            if HEARTBEAT not in out:
                out.append(HEARTBEAT)
        if HEARTBEAT in out:
            self._last_heartbeat_s = now_s
        self._update_next_due()
        return out
