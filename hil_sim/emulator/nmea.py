"""NMEA 0183 sentences a GNSS receiver writes: GGA, RMC and GST, as text (pure functions).

Formats (NMEA 0183 4.x, as u-blox, Septentrio and Trimble receivers write them):

- a sentence is ``$`` + body + ``*`` + checksum + CR LF; the checksum is the
  XOR of every character of the body (between ``$`` and ``*``), in two
  upper-case hexadecimal digits;
- time ``hhmmss.ss`` (UTC), date ``ddmmyy``;
- latitude ``ddmm.mmmmmmm,N|S``, longitude ``dddmm.mmmmmmm,E|W`` (degrees
  and decimal minutes; 7 decimals of a minute are 0.19 mm, below any RTK
  receiver's noise);
- ``GGA``: time, position, quality (0 no fix, 1 GPS, 2 DGPS, 4 RTK fixed,
  5 RTK float), satellites, HDOP, altitude above mean sea level ``M``, geoid
  separation ``M``, age of corrections and station id (empty);
- ``RMC``: time, status ``A`` (valid) or ``V``, position, speed (knots),
  course over ground (degrees from true north), date, magnetic variation
  (empty), mode (``A`` autonomous, ``D`` differential, ``R`` RTK fixed,
  ``F`` RTK float, ``N`` no fix);
- ``GST``: time, RMS of the pseudorange residuals, the error ellipse's semi-
  major and semi-minor axes (m, 1 sigma) and the major axis' orientation
  (degrees from true north), then the latitude, longitude and altitude
  errors (m, 1 sigma). gpsd passes these on in its GST report, the errors a
  receiver states about itself.

A field with no value (``None``) is left empty, as receivers do when they
have no fix.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

KNOTS_PER_MPS = 3600.0 / 1852.0


def checksum(body: str) -> str:
    """The two-hex-digit XOR checksum of a sentence's body (between ``$`` and ``*``)."""
    x = 0
    for byte in body.encode("ascii"):
        x ^= byte
    return f"{x:02X}"


def sentence(body: str) -> str:
    """``$body*HH`` with CR LF."""
    return f"${body}*{checksum(body)}\r\n"


def utc_time(utc_s: float, decimals: int = 2) -> str:
    """``hhmmss.ss`` of a UTC time (s since the Unix epoch), rounded to ``decimals``."""
    scale = 10 ** decimals
    ticks = round(utc_s * scale)                 # round once, so 59.999 s never prints as "60.00"
    sec_of_day, frac = divmod(ticks % (86400 * scale), scale)
    h, rem = divmod(sec_of_day, 3600)
    m, s = divmod(rem, 60)
    return f"{h:02d}{m:02d}{s:02d}" + (f".{frac:0{decimals}d}" if decimals else "")


def utc_date(utc_s: float) -> str:
    """``ddmmyy`` of a UTC time."""
    d = datetime.fromtimestamp(math.floor(utc_s), tz=UTC)
    return f"{d.day:02d}{d.month:02d}{d.year % 100:02d}"


def _angle(value_deg: float, degree_digits: int, decimals: int, hemispheres: str) -> str:
    minutes = round(abs(value_deg) * 60.0, decimals)   # total minutes first: no "60.0000000" minute
    deg = int(minutes // 60.0)
    rest = minutes - 60.0 * deg
    width = 3 + decimals if decimals else 2
    hemi = hemispheres[0] if value_deg >= 0.0 else hemispheres[1]
    return f"{deg:0{degree_digits}d}{rest:0{width}.{decimals}f},{hemi}"


def latitude(lat_deg: float | None, decimals: int = 7) -> str:
    """``ddmm.mmmmmmm,N`` (or ``,`` when there is no fix)."""
    return "," if lat_deg is None else _angle(lat_deg, 2, decimals, "NS")


def longitude(lon_deg: float | None, decimals: int = 7) -> str:
    """``dddmm.mmmmmmm,E`` (or ``,`` when there is no fix)."""
    return "," if lon_deg is None else _angle(lon_deg, 3, decimals, "EW")


def _num(value: float | None, fmt: str) -> str:
    return "" if value is None else format(value, fmt)


def gga(talker: str, utc_s: float, lat_deg: float | None, lon_deg: float | None, quality: int,
        satellites: int, hdop: float | None, alt_m: float | None, geoid_sep_m: float | None, *,
        time_decimals: int = 2, minute_decimals: int = 7) -> str:
    """A GGA sentence (fix data); with ``quality`` 0 the position fields are empty."""
    fix = quality > 0
    body = ",".join((f"{talker}GGA", utc_time(utc_s, time_decimals),
                     latitude(lat_deg if fix else None, minute_decimals),
                     longitude(lon_deg if fix else None, minute_decimals),
                     str(quality), f"{satellites:02d}", _num(hdop, ".1f"),
                     _num(alt_m if fix else None, ".1f"), "M", _num(geoid_sep_m, ".1f"), "M", "", ""))
    return sentence(body)


def rmc(talker: str, utc_s: float, lat_deg: float | None, lon_deg: float | None, mode: str,
        speed_mps: float | None, course_deg: float | None, *, time_decimals: int = 2,
        minute_decimals: int = 7) -> str:
    """An RMC sentence (recommended minimum); ``mode`` ``N`` is no fix (status ``V``, no position)."""
    fix = mode != "N"
    speed_kn = None if speed_mps is None else speed_mps * KNOTS_PER_MPS
    body = ",".join((f"{talker}RMC", utc_time(utc_s, time_decimals), "A" if fix else "V",
                     latitude(lat_deg if fix else None, minute_decimals),
                     longitude(lon_deg if fix else None, minute_decimals),
                     _num(speed_kn if fix else None, ".3f"), _num(course_deg if fix else None, ".2f"),
                     utc_date(round(utc_s, time_decimals)), "", "", mode))   # the day of the time printed
    return sentence(body)


def gst(talker: str, utc_s: float, rms_m: float, major_m: float, minor_m: float, orient_deg: float,
        lat_sigma_m: float, lon_sigma_m: float, alt_sigma_m: float, *, time_decimals: int = 2) -> str:
    """A GST sentence (the receiver's own error statistics, 1 sigma, m)."""
    body = ",".join((f"{talker}GST", utc_time(utc_s, time_decimals), f"{rms_m:.3f}", f"{major_m:.3f}",
                     f"{minor_m:.3f}", f"{orient_deg:.1f}", f"{lat_sigma_m:.3f}", f"{lon_sigma_m:.3f}",
                     f"{alt_sigma_m:.3f}"))
    return sentence(body)
