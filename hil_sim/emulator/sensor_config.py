"""Configuration of the emulator's sensors beside the drives: a GNSS receiver and a gyro (``[emulator_gnss]``,
``[emulator_imu]``).

Both off by default. On, the emulator samples the true robot at the
sensor's own rate, on its own time grid, with the sensor's noise drawn from
the run's seed (:mod:`hil_sim.emulator.gnss`, :mod:`hil_sim.emulator.imu`):

- in a run in this process (lockstep or an emulator thread) the samples go
  to the robot's own conversion in process (:mod:`hil_sim.sensors`), bit for
  bit repeatable in lockstep;
- an emulator in its own process (``difftrack emulator``) sends them out the
  way the hardware does: the receiver's NMEA as UDP datagrams to a gpsd
  reading ``udp://127.0.0.1:udp_port``, the gyro's HIGHRES_IMU over MAVLink
  to ``url``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting

#: Quality name -> (GGA quality indicator, RMC mode, gpsd TPV status).
QUALITIES: dict[str, tuple[int, str, int]] = {
    "gps": (1, "A", 1), "dgps": (2, "D", 2), "rtk_fixed": (4, "R", 3), "rtk_float": (5, "F", 4)}
#: 2027-01-01T00:00:00Z: the UTC time of the emulator's t = 0 unless configured.
UTC_AT_ZERO_S = 1798761600.0


@dataclass(frozen=True, slots=True)
class EmulatorGnssConfig(Section):
    """The emulated GNSS receiver: rate, noise, latency, quality, fix losses, where its NMEA goes."""

    enabled: bool = setting(False, doc="The emulator is a GNSS receiver too (its fixes about the `[mavlink]` origin).")
    rate_hz: float = setting(5.0, unit="Hz", lo=0.01, hi=100.0, doc="Epochs per second (navigation rate).")
    noise_sigma_m: float = setting(
        0.02, unit="m", lo=0.0, hi=100.0, doc="Standard deviation of the position noise on each axis (white).")
    reported_sigma_m: float | None = setting(
        None, unit="m", lo=1e-3, hi=100.0, none_means="noise_sigma_m (an honest receiver)",
        doc="The 1-sigma error the receiver states in its GST sentence.")
    latency_s: float = setting(
        0.1, unit="s", lo=0.0, hi=5.0, doc="From an epoch to its sentences leaving the receiver.")
    quality: str = setting(
        "rtk_fixed", choices=tuple(QUALITIES),
        doc="The solution it reports: `rtk_fixed`, `rtk_float`, `dgps` or `gps` (autonomous).")
    fix_loss_probability: float = setting(0.0, lo=0.0, hi=1.0, doc="Chance that an epoch has no fix.")
    outages: tuple[tuple[float, float], ...] = setting(
        (), unit="s", lo=0.0, hi=1e6, doc="`[start_s, duration_s]` intervals without a fix.")
    utc_at_zero_s: float = setting(
        UTC_AT_ZERO_S, unit="s", lo=0.0, hi=4e9,
        doc="UTC time (s since the Unix epoch) of the emulator's t = 0: the sentences do not depend on the wall "
            "clock.")
    talker: str = setting("GN", doc="NMEA talker id (`GN`: several constellations; `GP`: GPS only).")
    satellites: int = setting(14, lo=0, hi=99, doc="Satellites reported in GGA.")
    hdop: float = setting(0.7, lo=0.0, hi=99.0, doc="HDOP reported in GGA.")
    udp_port: int | None = setting(
        None, lo=1, hi=65535, none_means="not sent",
        doc="An emulator in its own process sends each epoch's NMEA as one datagram to 127.0.0.1:PORT (a gpsd "
            "started with the source `udp://127.0.0.1:PORT`).")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("talker", "must be two upper-case letters",
             lambda c: len(c.talker) == 2 and c.talker.isalpha() and c.talker.isupper()),
        rule("outages", "must be [start_s, duration_s] pairs", lambda c: all(len(o) == 2 for o in c.outages)),
    )


@dataclass(frozen=True, slots=True)
class EmulatorImuConfig(Section):
    """The emulated gyro: a flight-controller board's yaw rate, its noise and bias, where its messages go."""

    enabled: bool = setting(False, doc="The emulator has a yaw-rate gyro too (a flight-controller board's).")
    rate_hz: float = setting(100.0, unit="Hz", lo=1.0, hi=2000.0, doc="Samples per second.")
    noise_density: float = setting(
        2e-4, unit="rad/s/√Hz", lo=0.0, hi=0.1,
        doc="White noise of the rate (each sample's sigma is this times the square root of `rate_hz`).")
    bias_radps: float = setting(
        0.0, unit="rad/s", lo=-1.0, hi=1.0, doc="The bias at t = 0 (what the board's calibration at rest left).")
    bias_walk: float = setting(
        2e-5, unit="rad/s/√s", lo=0.0, hi=0.1, doc="Random walk of the bias (how fast it wanders).")
    latency_s: float = setting(
        0.003, unit="s", lo=0.0, hi=1.0, doc="From a sample to its message reaching the robot.")
    url: str | None = setting(
        None, none_means="not sent",
        doc="An emulator in its own process sends HIGHRES_IMU over MAVLink here (pymavlink, e.g. "
            "`udpout:127.0.0.1:14570`, the robot's `[imu] url` listening).")
    system_id: int = setting(1, lo=1, hi=255, doc="The MAVLink system id the board sends as.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("url", "must be a pymavlink url, or none", lambda c: c.url is None or bool(c.url.strip())),
    )
