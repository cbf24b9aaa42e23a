"""GPS_RAW_INT: the robot's GPS receiver as the ground station sees it (ArduPilot sends the same message).

The endpoint knows nothing of gpsd: the runtime hands it a callable that
returns the newest :class:`GpsRaw` (``None``: no GPS configured, or no
report yet, and nothing is sent); :mod:`link.gnss.source` builds it from
gpsd's newest TPV report. Streamed at ``position_rate_hz`` (and on
MAV_CMD_REQUEST_MESSAGE / SET_MESSAGE_INTERVAL, message id 24).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.telemetry import Frame

M = mavlink2
_U16_UNKNOWN = 65535
_SATS_UNKNOWN = 255


class GpsRaw(NamedTuple):
    """The newest GPS report, in the units a receiver gives (``None`` where it gave nothing).

    Attributes
    ----------
    time_utc_s
        The fix's time (UTC, s since the Unix epoch).
    fix_type
        MAVLink ``GPS_FIX_TYPE`` (0 no GPS, 1 no fix, 2 2-D, 3 3-D, 4 DGPS, 5 RTK float, 6 RTK fixed).
    lat_deg, lon_deg, alt_m
        Position (altitude above mean sea level).
    h_acc_m, v_acc_m
        1-sigma horizontal and vertical position uncertainty.
    speed_mps, course_deg
        Ground speed and course over ground.
    satellites
        Satellites used (``None``: unknown).
    """

    time_utc_s: float | None
    fix_type: int
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    h_acc_m: float | None = None
    v_acc_m: float | None = None
    speed_mps: float | None = None
    course_deg: float | None = None
    satellites: int | None = None


#: What the endpoint calls for the newest report.
GpsSource = Callable[[], GpsRaw | None]


def _scaled(value: float | None, factor: float, unknown: int, hi: int) -> int:
    if value is None or not math.isfinite(value):
        return unknown
    return max(0, min(hi, int(round(value * factor))))


def _deg7(value: float | None) -> int:
    return int(round(value * 1e7)) if value is not None and math.isfinite(value) else 0


def gps_raw_int(t_ms: int, raw: GpsRaw) -> Frame:
    """GPS_RAW_INT of ``raw`` (``time_usec`` the fix's UTC time; the boot time when it has none)."""
    t_us = int(raw.time_utc_s * 1e6) if raw.time_utc_s is not None and math.isfinite(raw.time_utc_s) else t_ms * 1000
    alt_mm = int(round(raw.alt_m * 1000.0)) if raw.alt_m is not None and math.isfinite(raw.alt_m) else 0
    sats = raw.satellites if raw.satellites is not None and 0 <= raw.satellites < 255 else _SATS_UNKNOWN
    u32 = 2 ** 32 - 1
    return M.MAVLink_gps_raw_int_message, (
        t_us, raw.fix_type, _deg7(raw.lat_deg), _deg7(raw.lon_deg), alt_mm, _U16_UNKNOWN, _U16_UNKNOWN,
        _scaled(raw.speed_mps, 100.0, _U16_UNKNOWN, _U16_UNKNOWN - 1),
        _scaled(None if raw.course_deg is None else raw.course_deg % 360.0, 100.0, _U16_UNKNOWN, 35999),
        sats, 0, _scaled(raw.h_acc_m, 1000.0, 0, u32), _scaled(raw.v_acc_m, 1000.0, 0, u32), 0, 0, 0)
