"""The NMEA writer: checksums, field formats, golden sentences derived by hand."""

from __future__ import annotations

import calendar
import functools
import operator

import pytest

from hil_sim.emulator import nmea

# 1994-03-23 12:35:19 UTC, the time of the textbook GGA/RMC example sentences.
T_EXAMPLE = float(calendar.timegm((1994, 3, 23, 12, 35, 19)))


def _xor(body: str) -> str:
    """The checksum by its definition, written independently: XOR of the body's bytes."""
    return f"{functools.reduce(operator.xor, body.encode(), 0):02X}"


@pytest.mark.parametrize("published", [
    # The example sentences of the NMEA 0183 literature (and gpsd's own documentation).
    "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47",
    "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A",
])
def test_checksum_of_published_sentences(published: str) -> None:
    body, check = published[1:].split("*")
    assert nmea.checksum(body) == check


def test_gga_reproduces_the_textbook_example() -> None:
    # 48 deg 07.038' N = 48.1173 deg; 11 deg 31.000' E = 11 + 31/60 deg; quality 1, 8 satellites,
    # HDOP 0.9, 545.4 m MSL, geoid 46.9 m; the example has whole seconds and 3 decimals of a minute.
    got = nmea.gga("GP", T_EXAMPLE, 48.1173, 11.0 + 31.0 / 60.0, 1, 8, 0.9, 545.4, 46.9,
                   time_decimals=0, minute_decimals=3)
    assert got == "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n"


def test_rmc_fields_and_checksum() -> None:
    # Speed 1 m/s = 3600/1852 kn = 1.944 kn; course 84.4 deg; date 230394; mode R (RTK fixed).
    body = "GNRMC,123519.00,A,4807.0380000,N,01131.0000000,E,1.944,84.40,230394,,,R"
    got = nmea.rmc("GN", T_EXAMPLE, 48.1173, 11.0 + 31.0 / 60.0, "R", 1.0, 84.4)
    assert got == f"${body}*{_xor(body)}\r\n"


def test_gst_fields_and_checksum() -> None:
    body = "GNGST,123519.00,0.020,0.030,0.010,12.5,0.020,0.030,0.050"
    assert nmea.gst("GN", T_EXAMPLE, 0.02, 0.03, 0.01, 12.5, 0.02, 0.03, 0.05) == f"${body}*{_xor(body)}\r\n"


def test_no_fix_sentences_leave_the_position_empty() -> None:
    gga = nmea.gga("GN", T_EXAMPLE, 48.1, 11.5, 0, 0, None, 545.4, 0.0)
    assert gga.startswith("$GNGGA,123519.00,,,,,0,00,,,M,0.0,M,,*")
    rmc = nmea.rmc("GN", T_EXAMPLE, 48.1, 11.5, "N", 0.0, 0.0)
    assert rmc.startswith("$GNRMC,123519.00,V,,,,,,,230394,,,N*")


def test_southern_and_western_hemispheres() -> None:
    # -35.363262 deg: 35 deg and 0.363262 * 60 = 21.79572 min, S; -149.5: 149 deg 30 min, W.
    assert nmea.latitude(-35.363262) == "3521.7957200,S"
    assert nmea.longitude(-149.5) == "14930.0000000,W"


def test_minutes_that_round_up_carry_into_the_degrees() -> None:
    # 10.99999999999 deg is 659.9999999994 min: to 7 decimals 660.0000000 min = 11 deg 00 min, not "1060.0".
    assert nmea.latitude(10.99999999999) == "1100.0000000,N"


@pytest.mark.parametrize(("utc", "text"), [
    (T_EXAMPLE + 0.996, "123520.00"),     # rounds up across the second
    (T_EXAMPLE + 0.994, "123519.99"),
    (calendar.timegm((2027, 1, 1, 23, 59, 59)) + 0.999, "000000.00"),  # past midnight
])
def test_utc_time_is_rounded_once(utc: float, text: str) -> None:
    assert nmea.utc_time(utc) == text


def test_every_sentence_is_ascii_with_crlf() -> None:
    for s in (nmea.gga("GN", T_EXAMPLE, 1.0, 2.0, 4, 12, 0.7, 10.0, 0.0),
              nmea.rmc("GN", T_EXAMPLE, 1.0, 2.0, "F", 0.5, 359.99),
              nmea.gst("GN", T_EXAMPLE, 0.1, 0.1, 0.1, 0.0, 0.1, 0.1, 0.2)):
        assert s.isascii() and s.startswith("$") and s.endswith("\r\n")
        body, check = s[1:-2].split("*")
        assert check == _xor(body) and len(s) <= 82   # NMEA's longest sentence, CR LF included
