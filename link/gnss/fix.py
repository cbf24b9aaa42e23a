"""gpsd's JSON reports parsed, and a fix turned into a position measurement in the local frame.

Pure (no socket, no clock: the arrival times are arguments), so every rule
here is tested without gpsd. The reader (:mod:`link.gnss.gpsd_reader`) hands
each line it received to :meth:`FixConverter.take` with its arrival time.

From a TPV to a :class:`~firmware_model.fusion.PoseMeasurement`
------------------------------------------------------------------
1. **Refusals**, each counted under its reason (:data:`REASONS`): a report
   that is not a fix (``mode`` < 2: ``no_fix``), has no position or no time,
   a non-finite value, a status the quality table refuses
   (:mod:`link.gnss.gnss_config`), another device than the configured one, a fix
   not newer than the last one taken (gpsd repeats an epoch, a log replays),
   farther than ``max_range_m`` from the origin, an error larger than
   ``max_sigma_m`` or none at all, or older than ``max_age_s`` at the cycle
   that takes it.
2. **Position**: latitude and longitude through the local origin with
   :meth:`link.mavlink.mission.LocalOrigin.to_local`, the conversion the
   mission protocol, the mission files and ``HOME_POSITION`` already use
   (x1 north, x2 east).
3. **Variance**: the receiver's own 1-sigma latitude and longitude errors
   when gpsd passed its GST sentence (paired by epoch); else gpsd's ``epy``
   and ``epx`` halved, else its ``eph`` divided by 2.45 on both axes (gpsd's
   error model scales the DOPs to about 95 %: two sigma on one axis, 2.45
   sigma for a horizontal radius); floored at ``min_sigma_m``, then
   multiplied by the quality table's factor.
4. **Time**: the fix's UTC epoch put on the robot's clock as
   :attr:`~link.gnss.gnss_config.GnssConfig.clock` says (jitter correction by
   default, :class:`~firmware_model.fusion.SourceClock`), never later than
   its arrival.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from firmware_model.fusion import PoseMeasurement, SourceClock
from link.gnss.gnss_config import REFUSED_STATUS, GnssConfig
from link.mavlink.gps_raw import GpsRaw
from link.mavlink.mission import LocalOrigin

#: Every reason a TPV report is refused, in the order the checks run.
REASONS = ("no_fix", "no_position", "no_time", "not_finite", "dead_reckoning", "time_only", "simulated",
           "unknown_status", "other_device", "not_newer", "out_of_range", "no_error", "inaccurate", "stale")

#: gpsd's ``eph`` is a horizontal radius at about 95 %: 2.4477 sigma of a circular normal.
EPH_PER_SIGMA = 2.4477
#: ``epx``/``epy`` at about 95 % of one axis: 2 sigma (gpsd rounds 1.96 so in its own error model).
EPXY_PER_SIGMA = 2.0
#: gpsd TPV ``status`` -> MAVLink ``GPS_FIX_TYPE`` of a 3-D fix (4 DGPS, 5 RTK float, 6 RTK fixed).
_FIX_TYPE_3D = {2: 4, 3: 6, 4: 5}


@dataclass(frozen=True, slots=True)
class GpsFix:
    """One TPV report as gpsd gave it (``None`` where the report had no such field).

    What the ground station's ``GPS_RAW_INT`` will report: fix type from
    ``mode`` and ``status``, position, errors.
    """

    device: str
    mode: int
    status: int
    time_utc_s: float | None
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None
    epx_m: float | None
    epy_m: float | None
    eph_m: float | None
    speed_mps: float | None
    track_deg: float | None


def gps_fix_type(fix: GpsFix | None) -> int:
    """MAVLink ``GPS_FIX_TYPE`` of a report, for ``GPS_RAW_INT``.

    0 no receiver (no report yet), 1 no fix, 2 a 2-D fix, 3 a 3-D fix, 4 DGPS,
    5 RTK float, 6 RTK fixed: the status refines a 3-D fix only.
    """
    if fix is None:
        return 0
    if fix.mode < 2:
        return 1
    if fix.mode == 2:
        return 2
    return _FIX_TYPE_3D.get(fix.status, 3)


@dataclass(frozen=True, slots=True)
class GstErrors:
    """A GST report: the receiver's own 1-sigma errors (m) at its epoch."""

    device: str
    time_utc_s: float | None
    lat_sigma_m: float | None
    lon_sigma_m: float | None


@dataclass(slots=True)
class FixCounts:
    """What the converter saw: reports by kind, fixes taken, refusals by reason."""

    tpv: int = 0
    gst: int = 0
    other: int = 0
    garbage: int = 0
    taken: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))

    def copy(self) -> FixCounts:
        """An independent copy (a snapshot for the caller)."""
        return FixCounts(self.tpv, self.gst, self.other, self.garbage, self.taken, dict(self.refused))


def _number(d: dict[str, Any], key: str) -> float | None:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def _integer(d: dict[str, Any], key: str, default: int) -> int:
    v = d.get(key, default)
    return v if isinstance(v, int) and not isinstance(v, bool) else -1


def _utc(d: dict[str, Any]) -> float | None:
    v = d.get("time")
    if not isinstance(v, str):
        return None
    try:
        return datetime.fromisoformat(v).timestamp()
    except ValueError:
        return None


def parse_report(line: str) -> GpsFix | GstErrors | str:
    """A gpsd JSON line as a :class:`GpsFix` (TPV), :class:`GstErrors` (GST), ``"other"`` or ``"garbage"``.

    Never raises: text that is not a JSON object with a string ``class`` is ``"garbage"``.
    """
    try:
        d = json.loads(line)
    except (ValueError, RecursionError):
        return "garbage"
    if not isinstance(d, dict) or not isinstance(d.get("class"), str):
        return "garbage"
    cls = d["class"]
    dev = d.get("device")
    device = dev if isinstance(dev, str) else ""
    if cls == "TPV":
        return GpsFix(device, _integer(d, "mode", 0), _integer(d, "status", 1), _utc(d), _number(d, "lat"),
                      _number(d, "lon"), _number(d, "altHAE") if "altHAE" in d else _number(d, "alt"),
                      _number(d, "epx"), _number(d, "epy"), _number(d, "eph"), _number(d, "speed"),
                      _number(d, "track"))
    if cls == "GST":
        return GstErrors(device, _utc(d), _number(d, "lat"), _number(d, "lon"))
    return "other"


def _finite(*values: float | None) -> bool:
    return all(v is None or math.isfinite(v) for v in values)


class FixConverter:
    """gpsd reports in, position measurements on the robot's clock out (the module docstring's rules).

    Parameters
    ----------
    config
        Timing, weighting and refusal settings.
    origin
        The local frame's geodetic origin (``[mavlink] origin_*``, the one
        ``HOME_POSITION`` publishes).
    """

    def __init__(self, config: GnssConfig, origin: LocalOrigin) -> None:
        self.config = config
        self.origin = origin
        self.counts = FixCounts()
        self.last_fix: GpsFix | None = None
        #: Robot time of the newest fix taken (``None`` before the first): what a staleness failsafe watches.
        self.last_taken_s: float | None = None
        self._clock = SourceClock(offset_s=None, delay_s=config.latency_s)
        self._gst: GstErrors | None = None
        self._last_utc: float | None = None

    def take(self, line: str, arrival_s: float, wall_s: float, now_s: float) -> PoseMeasurement | None:
        """One line from gpsd received at robot time ``arrival_s`` (wall clock ``wall_s``), taken at ``now_s``.

        Returns the measurement of a TPV that passed every check, else
        ``None`` (the line was another report, or refused and counted).
        """
        return self.take_report(parse_report(line), arrival_s, wall_s, now_s)

    def take_report(self, report: GpsFix | GstErrors | str, arrival_s: float, wall_s: float,
                    now_s: float) -> PoseMeasurement | None:
        """:meth:`take` for a report already parsed (an in-process receiver model hands these)."""
        c = self.counts
        if isinstance(report, GpsFix):
            c.tpv += 1
            self.last_fix = report
            result = self.convert(report, arrival_s, wall_s, now_s)
            if isinstance(result, str):
                c.refused[result] += 1
                return None
            c.taken += 1
            return result
        if isinstance(report, GstErrors):
            c.gst += 1
            if self._device_ok(report.device) and _finite(report.lat_sigma_m, report.lon_sigma_m):
                self._gst = report
        elif report == "other":
            c.other += 1
        else:
            c.garbage += 1
        return None

    def _device_ok(self, device: str) -> bool:
        return self.config.device is None or device == self.config.device

    def _refusal(self, fix: GpsFix) -> str | None:
        """The first reason to refuse ``fix`` before its time and errors are looked at, else ``None``."""
        checks: tuple[tuple[str, bool], ...] = (
            ("no_fix", fix.mode < 2),
            ("no_position", fix.lat_deg is None or fix.lon_deg is None),
            ("no_time", fix.time_utc_s is None),
            ("not_finite", not _finite(fix.lat_deg, fix.lon_deg, fix.epx_m, fix.epy_m, fix.eph_m)),
            (REFUSED_STATUS.get(fix.status, "unknown_status"), self.config.status_factor(fix.status) is None),
            ("other_device", not self._device_ok(fix.device)),
            ("not_newer", self._last_utc is not None and fix.time_utc_s is not None
             and fix.time_utc_s <= self._last_utc),
        )
        for reason, refused in checks:
            if refused:
                return reason
        return None

    def sigmas(self, fix: GpsFix) -> tuple[float, float] | None:
        """The fix's 1-sigma ``(north, east)`` errors as reported (step 3), ``None`` when it gave none."""
        g = self._gst
        if (g is not None and g.lat_sigma_m is not None and g.lon_sigma_m is not None
                and g.time_utc_s is not None and fix.time_utc_s is not None
                and -1e-3 <= fix.time_utc_s - g.time_utc_s <= self.config.gst_max_age_s):
            return g.lat_sigma_m, g.lon_sigma_m
        if fix.epx_m is not None and fix.epy_m is not None:
            return fix.epy_m / EPXY_PER_SIGMA, fix.epx_m / EPXY_PER_SIGMA
        if fix.eph_m is not None:
            s = fix.eph_m / EPH_PER_SIGMA
            return s, s
        return None

    def robot_time(self, time_utc_s: float, arrival_s: float, wall_s: float) -> float:
        """When a fix of UTC ``time_utc_s`` received at ``arrival_s`` (wall ``wall_s``) was true (step 4)."""
        if self.config.clock == "synchronised":
            return min(time_utc_s - wall_s + arrival_s, arrival_s)
        return self._clock.to_robot(time_utc_s, arrival_s)

    def convert(self, fix: GpsFix, arrival_s: float, wall_s: float, now_s: float) -> PoseMeasurement | str:
        """The measurement of ``fix``, or the reason it is refused (not counted here: see :meth:`take`)."""
        reason = self._refusal(fix)
        if reason is not None:
            return reason
        assert fix.lat_deg is not None and fix.lon_deg is not None and fix.time_utc_s is not None
        cfg = self.config
        north, east = self.origin.to_local(fix.lat_deg, fix.lon_deg)
        if not math.hypot(north, east) <= cfg.max_range_m:
            return "out_of_range"
        sig = self.sigmas(fix)
        if sig is None or not all(math.isfinite(s) and s >= 0.0 for s in sig):
            return "no_error"
        if max(sig) > cfg.max_sigma_m:
            return "inaccurate"
        t_robot = self.robot_time(fix.time_utc_s, arrival_s, wall_s)
        if not now_s - t_robot <= cfg.max_age_s:
            return "stale"
        self._last_utc = fix.time_utc_s
        self.last_taken_s = t_robot
        factor = cfg.status_factor(fix.status) or 1.0
        if fix.mode == 2:
            factor *= cfg.inflation_2d
        var_n = factor * max(sig[0], cfg.min_sigma_m) ** 2
        var_e = factor * max(sig[1], cfg.min_sigma_m) ** 2
        return PoseMeasurement(t_robot, north, east, None, var_n, 0.0, var_e)


def gps_raw(converter: FixConverter) -> GpsRaw | None:
    """The newest report the converter took, for GPS_RAW_INT (``None`` before the first).

    The horizontal accuracy is the larger 1-sigma error the fix was weighted
    from (GST, else gpsd's estimate), before the quality table's inflation.
    """
    fix = converter.last_fix
    if fix is None:
        return None
    sig = converter.sigmas(fix) if fix.mode >= 2 else None
    return GpsRaw(fix.time_utc_s, gps_fix_type(fix), fix.lat_deg, fix.lon_deg, fix.alt_m,
                  max(sig) if sig is not None else None, None, fix.speed_mps, fix.track_deg)


def fix_report(counts: FixCounts) -> dict[str, object]:
    """The fixes' counts as a GPS source reports them: reports by kind, taken, refused by reason."""
    return {"tpv": counts.tpv, "gst": counts.gst, "other": counts.other, "garbage": counts.garbage,
            "taken": counts.taken, "refused": dict(counts.refused)}
