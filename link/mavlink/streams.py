"""Telemetry stream rates, as SET_MESSAGE_INTERVAL sees them.

Each streamed message has an interval (``None``: off) and a default from
the configuration. A stream due now is sent once per service() call at
most; after a stall it resumes one interval later instead of bursting to
catch up. HEARTBEAT stays at 1 Hz whatever a ground station asks (link-loss
detection on both sides counts on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.mavlink.config import MavlinkConfig

HEARTBEAT, SYS_STATUS, SYSTEM_TIME = 0, 1, 2
ATTITUDE, LOCAL_POSITION_NED, MISSION_CURRENT = 30, 32, 42
NAV_CONTROLLER_OUTPUT, POSITION_TARGET_LOCAL_NED = 62, 85
HOME_POSITION, CURRENT_MODE, WHEEL_DISTANCE = 242, 436, 9000
AUTOPILOT_VERSION, AVAILABLE_MODES = 148, 435  # on request only
HEARTBEAT_PERIOD_S = 1.0
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3


@dataclass(slots=True)
class Stream:
    """One message's schedule."""

    interval_s: float | None
    default_s: float | None
    next_s: float = 0.0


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
            LOCAL_POSITION_NED: _every(cfg.position_rate_hz),
            ATTITUDE: _every(cfg.position_rate_hz),
            NAV_CONTROLLER_OUTPUT: _every(cfg.nav_rate_hz),
            POSITION_TARGET_LOCAL_NED: _every(cfg.nav_rate_hz),
            WHEEL_DISTANCE: _every(cfg.wheel_rate_hz),
            HOME_POSITION: _every(None),
            CURRENT_MODE: _every(None),
        }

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
        return MAV_RESULT_ACCEPTED

    def interval_us(self, msg_id: int | None) -> int:
        """MESSAGE_INTERVAL's value: microseconds, -1 off, 0 not available."""
        stream = self.streams.get(msg_id) if msg_id is not None else None
        if stream is None:
            return 0
        return -1 if stream.interval_s is None else int(round(stream.interval_s * 1e6))

    def send_heartbeat_now(self, now_s: float, early_s: float) -> None:
        """Bring the next heartbeat forward to now, if the last one is ``early_s`` old."""
        beat = self.streams[HEARTBEAT]
        if now_s >= beat.next_s - HEARTBEAT_PERIOD_S + early_s:
            beat.next_s = now_s

    def due(self, now_s: float) -> list[int]:
        """Ids of the messages to send now; their next times move on."""
        out: list[int] = []
        for msg_id, stream in self.streams.items():
            if stream.interval_s is None or now_s < stream.next_s:
                continue
            stream.next_s += stream.interval_s
            if stream.next_s <= now_s:  # late (a stall) or the first time: no catch-up burst
                stream.next_s = now_s + stream.interval_s
            out.append(msg_id)
        return out
