"""gpsd's reports parsed and converted: the quality table, every refusal, the errors and the clock."""

from __future__ import annotations

import json
import math

import pytest

from firmware_model.errors import ParameterError
from link.gnss.fix import REASONS, FixConverter, GpsFix, GstErrors, gps_fix_type, gps_raw, parse_report
from link.gnss.gnss_config import GnssConfig
from link.mavlink.gps_raw import gps_raw_int
from link.mavlink.mission import LocalOrigin

ORIGIN = LocalOrigin(-35.363262, 149.165237, 584.0)
T0 = 1798761600.0          # 2027-01-01T00:00:00Z
T0_ISO = "2027-01-01T00:00:00.000Z"


def _iso(utc_s: float) -> str:
    return f"2027-01-01T00:00:{utc_s - T0:06.3f}Z"


def _tpv(dt_s: float = 0.0, *, north_m: float = 3.0, east_m: float = -2.0, **fields: object) -> str:
    lat, lon = ORIGIN.to_global(north_m, east_m)
    d: dict[str, object] = {"class": "TPV", "device": "/dev/ttyACM0", "status": 3, "mode": 3,
                            "time": _iso(T0 + dt_s), "lat": lat, "lon": lon, "eph": 15.2}
    d.update(fields)
    return json.dumps({k: v for k, v in d.items() if v is not None})


def _gst(dt_s: float = 0.0, sigma_lat: float = 0.02, sigma_lon: float = 0.03) -> str:
    return json.dumps({"class": "GST", "device": "/dev/ttyACM0", "time": _iso(T0 + dt_s), "lat": sigma_lat,
                       "lon": sigma_lon, "alt": 0.05})


def _sync(**overrides: object) -> FixConverter:
    """A converter on a synchronised clock whose wall time is robot time + T0 (arrival 100 ms late)."""
    return FixConverter(GnssConfig(clock="synchronised", **overrides), ORIGIN)  # type: ignore[arg-type]


def _take(conv: FixConverter, line: str, dt_s: float = 0.0, *, late_s: float = 0.1):  # type: ignore[no-untyped-def]
    arrival = 100.0 + dt_s + late_s
    return conv.take(line, arrival, T0 + dt_s + late_s, arrival)


def test_parse_report_reads_a_tpv_and_a_gst() -> None:
    fix = parse_report(_tpv(0.2, speed=0.3))
    assert isinstance(fix, GpsFix)
    assert (fix.mode, fix.status, fix.device) == (3, 3, "/dev/ttyACM0")
    assert fix.time_utc_s == pytest.approx(T0 + 0.2, abs=1e-6)
    assert fix.speed_mps == 0.3 and fix.epx_m is None
    gst = parse_report(_gst())
    assert isinstance(gst, GstErrors) and (gst.lat_sigma_m, gst.lon_sigma_m) == (0.02, 0.03)


@pytest.mark.parametrize("line", ["", "not json", "[1, 2]", '{"class": 3}', '{"mode": 3}', "{" * 100_000])
def test_parse_report_calls_anything_but_a_classed_object_garbage(line: str) -> None:
    assert parse_report(line) == "garbage"


def test_parse_report_of_other_classes_is_other() -> None:
    assert parse_report('{"class":"VERSION","release":"3.22"}') == "other"


def test_status_absent_is_gpsd_normal_fix() -> None:
    # gpsd 3.22 writes "status" only when it is not 1 (an ordinary fix).
    fix = parse_report(_tpv(status=None))
    assert isinstance(fix, GpsFix) and fix.status == 1


def test_an_rtk_fixed_fix_with_its_gst_is_taken_as_reported() -> None:
    conv = _sync()
    assert _take(conv, _gst()) is None
    m = _take(conv, _tpv())
    assert m is not None
    # Position through the origin's own inverse (to a float's resolution of a longitude near 149 deg,
    # 3e-14 deg = 3e-9 m); variance the GST's 1-sigma squared, not inflated.
    assert (m.x1_m, m.x2_m) == pytest.approx((3.0, -2.0), abs=1e-8)
    assert (m.var_x1_m2, m.var_x2_m2, m.cov_x1x2_m2) == pytest.approx((0.02 ** 2, 0.03 ** 2, 0.0))
    assert m.theta_rad is None
    # Synchronised clock: wall = robot + T0, so the fix at UTC T0 was true at robot time 100.0.
    assert m.t_s == pytest.approx(100.0, abs=1e-6)
    assert conv.counts.taken == 1 and conv.counts.gst == 1


@pytest.mark.parametrize(("status", "mode", "factor"), [
    (1, 3, 4.0), (2, 3, 4.0), (3, 3, 1.0), (4, 3, 9.0), (6, 3, 4.0), (9, 3, 4.0),
    (3, 2, 4.0), (4, 2, 36.0), (1, 2, 16.0)])
def test_the_quality_table_inflates_the_variance(status: int, mode: int, factor: float) -> None:
    # The table of link.gnss.gnss_config: status factor, times 4 more for a 2-D fix.
    conv = _sync()
    _take(conv, _gst(sigma_lat=0.02, sigma_lon=0.02))
    m = _take(conv, _tpv(status=status, mode=mode))
    assert m is not None
    assert m.var_x1_m2 == pytest.approx(factor * 0.02 ** 2)


def test_without_gst_epx_epy_are_halved_and_eph_divided_by_2_45() -> None:
    conv = _sync()
    m = _take(conv, _tpv(epx=0.4, epy=0.2))
    assert m is not None   # status 3 (factor 1): epy/2 north, epx/2 east
    assert (m.var_x1_m2, m.var_x2_m2) == pytest.approx((0.1 ** 2, 0.2 ** 2))
    m = _take(conv, _tpv(0.2, eph=2.4477))
    assert m is not None and m.var_x1_m2 == pytest.approx(1.0) and m.var_x2_m2 == pytest.approx(1.0)


def test_a_gst_of_an_old_epoch_is_not_paired() -> None:
    conv = _sync(gst_max_age_s=0.5)
    _take(conv, _gst(0.0))
    m = _take(conv, _tpv(1.0, eph=2.4477))   # 1 s after the GST: eph (sigma 1 m) is used
    assert m is not None and m.var_x1_m2 == pytest.approx(1.0)


def test_sigma_is_floored() -> None:
    conv = _sync(min_sigma_m=0.005)
    _take(conv, _gst(sigma_lat=0.001, sigma_lon=0.001))
    m = _take(conv, _tpv())
    assert m is not None and m.var_x1_m2 == pytest.approx(0.005 ** 2)


REFUSALS: list[tuple[str, str, dict[str, object]]] = [
    ("no_fix", "mode 1", {"mode": 1}),
    ("no_fix", "mode 0", {"mode": 0}),
    ("no_position", "no lat", {"lat": None}),
    ("no_time", "no time", {"time": None}),
    ("no_time", "a time that is not one", {"time": "yesterday"}),
    ("not_finite", "NaN latitude", {"lat": math.nan}),
    ("not_finite", "infinite error", {"eph": math.inf}),
    ("dead_reckoning", "status 5", {"status": 5}),
    ("time_only", "status 7", {"status": 7}),
    ("simulated", "status 8", {"status": 8}),
    ("unknown_status", "status 42", {"status": 42}),
    ("other_device", "another receiver", {"device": "/dev/ttyUSB1"}),
    ("out_of_range", "20 km away", {"north_m": 20_000.0}),
    ("no_error", "no error of any kind", {"eph": None}),
    ("inaccurate", "sigma 40 m", {"eph": 40.0 * 2.4477}),
]


@pytest.mark.parametrize(("reason", "what", "fields"), REFUSALS, ids=[r[1] for r in REFUSALS])
def test_a_refused_fix_is_counted_under_its_reason(reason: str, what: str, fields: dict[str, object]) -> None:
    conv = _sync(device="/dev/ttyACM0")
    north = fields.pop("north_m", 3.0)
    assert _take(conv, _tpv(north_m=north, **fields)) is None   # type: ignore[arg-type]
    assert conv.counts.refused[reason] == 1
    assert sum(conv.counts.refused.values()) == 1 and conv.counts.taken == 0


def test_the_same_epoch_twice_is_taken_once() -> None:
    conv = _sync()
    assert _take(conv, _tpv(0.4)) is not None
    assert _take(conv, _tpv(0.4)) is None
    assert _take(conv, _tpv(0.2)) is None   # a log replayed from its start
    assert conv.counts.refused["not_newer"] == 2


def test_a_fix_older_than_max_age_is_stale() -> None:
    conv = _sync(max_age_s=0.5)
    assert _take(conv, _tpv(0.0), late_s=0.6) is None   # true 0.6 s before the cycle that takes it
    assert conv.counts.refused["stale"] == 1


def test_estimated_clock_puts_a_steady_stream_latency_s_before_its_arrival() -> None:
    # Jitter correction: arrival - fix time is the clock offset plus the delivery; its minimum (0.12 s
    # here) is taken as offset + latency_s, so each fix is stamped latency_s before its fastest arrival.
    conv = FixConverter(GnssConfig(latency_s=0.1), ORIGIN)
    stamps = []
    for k, late in enumerate((0.12, 0.15, 0.12, 0.2)):
        arrival = 50.0 + 0.2 * k + late
        m = conv.take(_tpv(0.2 * k), arrival, 0.0, arrival)
        assert m is not None
        stamps.append(m.t_s - (50.0 + 0.2 * k))
    assert stamps == pytest.approx([0.02, 0.02, 0.02, 0.02], abs=1e-6)   # UTC near 1.8e9 s: 2.4e-7 s steps


def test_garbage_and_other_reports_are_counted_never_raised() -> None:
    conv = _sync()
    for line in ("}{", '{"class":"SKY"}', "\x00\xff", '{"class":"TPV","mode":"three"}'):
        assert conv.take(line, 1.0, 1.0, 1.0) is None
    c = conv.counts
    assert (c.garbage, c.other, c.tpv, c.refused["no_fix"]) == (2, 1, 1, 1)   # a mode that is no integer: no fix


def test_every_reason_has_a_counter() -> None:
    assert set(FixConverter(GnssConfig(), ORIGIN).counts.refused) == set(REASONS)


def test_config_names_every_bad_key() -> None:
    with pytest.raises(ParameterError) as info:
        GnssConfig(port=0, clock="gps", inflation_dgps=0.5, backoff_max_s=0.1, backoff_initial_s=1.0)
    keys = {k for k, _ in info.value.violations}
    assert keys == {"port", "clock", "inflation_dgps", "backoff_max_s"}   # the loader adds "gnss."


@pytest.mark.parametrize(("mode", "status", "fix_type"), [
    (0, 1, 1), (1, 1, 1), (2, 3, 2), (3, 1, 3), (3, 2, 4), (3, 4, 5), (3, 3, 6), (3, 6, 3)])
def test_gps_fix_type_follows_mavlinks_table(mode: int, status: int, fix_type: int) -> None:
    # GPS_FIX_TYPE: 1 NO_FIX, 2 2D_FIX, 3 3D_FIX, 4 DGPS, 5 RTK_FLOAT, 6 RTK_FIXED.
    fix = parse_report(_tpv(mode=mode, status=status))
    assert isinstance(fix, GpsFix) and gps_fix_type(fix) == fix_type


def test_no_report_is_no_gps() -> None:
    assert gps_fix_type(None) == 0


def test_last_taken_is_the_robot_time_of_the_newest_fix_taken() -> None:
    conv = _sync()
    assert conv.last_taken_s is None
    _take(conv, _tpv(0.0))
    _take(conv, _tpv(0.2, mode=1))          # refused: not taken
    assert conv.last_taken_s == pytest.approx(100.0, abs=1e-6)


def test_gps_raw_reports_the_newest_fix_with_its_accuracy_and_the_frame_scales_it() -> None:
    # An RTK fixed TPV (status 3 -> fix type 6) with its GST of 2 cm / 3 cm: h_acc is the larger, 30 mm;
    # GPS_RAW_INT carries lat/lon in 1e-7 deg, speed in cm/s (0.3 m/s -> 30), course in cdeg.
    conv = _sync()
    _take(conv, _gst(1.0))
    _take(conv, _tpv(1.0, speed=0.3, track=90.5))
    raw = gps_raw(conv)
    assert raw is not None and raw.fix_type == 6 and raw.h_acc_m == 0.03
    _cls, fields = gps_raw_int(5, raw)
    lat, lon = ORIGIN.to_global(3.0, -2.0)
    assert fields[0] == round((T0 + 1.0) * 1e6) and fields[1] == 6
    assert (fields[2], fields[3]) == (round(lat * 1e7), round(lon * 1e7))
    assert (fields[7], fields[8], fields[9], fields[11]) == (30, 9050, 255, 30)


def test_gps_raw_is_none_before_any_report_and_no_fix_after_a_lost_one() -> None:
    conv = _sync()
    assert gps_raw(conv) is None
    _take(conv, _tpv(1.0, mode=1))
    raw = gps_raw(conv)
    assert raw is not None and raw.fix_type == 1 and raw.h_acc_m is None
