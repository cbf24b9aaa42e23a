"""Configuration of the GPS source read through gpsd (TOML ``[gnss]``), and the table that weights a fix.

Off by default. On (``enabled``, with ``[localisation] enabled``), ``difftrack
controller`` reads gpsd's reports (:mod:`link.gnss.gpsd_reader`), converts
each fix about the ``[mavlink]`` origin (the one ``HOME_POSITION``
publishes, so the reference, the missions and the GPS share one frame) and
hands it to the fusion through the runner's pose-source door
(:class:`link.gnss.source.GpsdPoseSource`).

The quality table
-----------------
gpsd reports a fix's *mode* (0/1 no fix, 2 two-dimensional, 3 three-
dimensional) and, in the TPV ``status`` field, what kind of solution it is
(NMEA's GGA quality indicator, as gpsd maps it). A fix is weighted by
multiplying its reported position variance by the factor of its status,
and once more by :attr:`GnssConfig.inflation_2d` when it is two-dimensional;
a status whose factor is ``None`` is refused:

====== ================================ =================================
status meaning (gpsd)                   variance factor (default)
====== ================================ =================================
1      autonomous GNSS (field absent)   ``inflation_autonomous`` (4)
2      DGPS / SBAS corrected            ``inflation_dgps`` (4)
3      RTK, integer ambiguities fixed   1: taken as reported
4      RTK float                        ``inflation_rtk_float`` (9)
5      dead reckoning only              refused (no satellite in it)
6      GNSS with dead reckoning         ``inflation_autonomous`` (4)
7      surveyed / time-only fix         refused (not the robot's motion)
8      simulator mode                   refused (a receiver misconfigured)
9      P(Y) code                        ``inflation_autonomous`` (4)
====== ================================ =================================

Why inflate: the error a receiver reports for an autonomous, DGPS or RTK
float solution is a statistical one (DOP times a range error, or the
residuals of its own filter) and leaves out multipath and atmospheric errors
that stay correlated for minutes; a Kalman filter that takes such a fix as
white noise of the reported size grows overconfident and ends up tracking the
bias. Doubling the standard deviation (4x the variance) for those, tripling
it for RTK float (whose ambiguities may still jump by decimetres when they
fix), and taking an RTK fixed solution as reported is the usual practice of
robot integrators (robot_localization users and ArduPilot's ``GPS_*`` noise
parameters alike); every factor is a setting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting

#: How a fix's time is put on the robot's clock (see :class:`GnssConfig`).
CLOCK_MODES = ("estimated", "synchronised")


@dataclass(frozen=True, slots=True)
class GnssConfig(Section):
    """Where gpsd is, how its fixes are timed and weighted, how the reader copes with trouble."""

    enabled: bool = setting(
        False, doc="Read GPS fixes from gpsd and fuse them (needs `[localisation] enabled`); the local frame is "
                   "the `[mavlink]` origin's, the one HOME_POSITION publishes.")
    host: str = setting("127.0.0.1", doc="gpsd's address (its JSON socket; gpsd listens on loopback unless -G).")
    port: int = setting(2947, lo=1, hi=65535, doc="gpsd's TCP port.")
    device: str | None = setting(
        None, none_means="every device gpsd reads",
        doc="Take the reports of this device only (gpsd's `device` field, e.g. `/dev/ttyACM0`).")
    clock: str = setting(
        "estimated", choices=CLOCK_MODES,
        doc="`estimated`: a fix's UTC time is put on the robot's clock by jitter correction (the smallest recent "
            "arrival - fix time, less `latency_s`); `synchronised`: the host's clock is UTC (chrony or ntpd fed by "
            "the receiver's PPS or the network).")
    latency_s: float = setting(
        0.1, unit="s", lo=0.0, hi=5.0,
        doc="The fastest time from a fix's epoch to its report reaching the reader (the receiver's computation, "
            "the serial line, gpsd); `estimated` clock only.")
    max_age_s: float = setting(
        0.5, unit="s", lo=0.0, hi=10.0, lo_open=True,
        doc="A fix older than this at the cycle that takes it is refused (stale).")
    min_sigma_m: float = setting(
        0.005, unit="m", lo=0.0, hi=10.0, lo_open=True,
        doc="Floor of a fix's standard deviation (a receiver claiming a millimetre makes the filter stubborn).")
    max_sigma_m: float = setting(
        20.0, unit="m", lo=0.0, hi=1e4, lo_open=True, doc="A fix with a larger standard deviation is refused.")
    max_range_m: float = setting(
        10_000.0, unit="m", lo=1.0, hi=1e6,
        doc="A fix farther than this from the origin is refused (a wrong origin, or a receiver elsewhere).")
    inflation_autonomous: float = setting(
        4.0, lo=1.0, hi=1e4, doc="Variance factor of an autonomous fix (status 1, 6, 9).")
    inflation_dgps: float = setting(4.0, lo=1.0, hi=1e4, doc="Variance factor of a DGPS / SBAS fix (status 2).")
    inflation_rtk_float: float = setting(9.0, lo=1.0, hi=1e4, doc="Variance factor of an RTK float fix (status 4).")
    inflation_2d: float = setting(4.0, lo=1.0, hi=1e4, doc="Further variance factor of a two-dimensional fix (mode 2).")
    gst_max_age_s: float = setting(
        1.0, unit="s", lo=0.0, hi=60.0,
        doc="A GST report (the receiver's own 1-sigma errors) is paired with the TPV of its epoch or a later one up "
            "to this age; otherwise gpsd's epx/epy (or eph) are used.")
    queue_max: int = setting(
        64, lo=1, hi=100_000, doc="Reports held between two cycles; past it the oldest are dropped and counted.")
    silence_s: float = setting(
        5.0, unit="s", lo=0.1, hi=3600.0,
        doc="Nothing from gpsd for this long: the connection is dropped and made again.")
    backoff_initial_s: float = setting(
        0.5, unit="s", lo=0.01, hi=60.0, doc="Wait before reconnecting after a failure (doubled at each in a row).")
    backoff_max_s: float = setting(8.0, unit="s", lo=0.01, hi=600.0, doc="Longest wait before reconnecting.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("max_sigma_m", "must be at least min_sigma_m", lambda c: c.max_sigma_m >= c.min_sigma_m,
             "min_sigma_m"),
        rule("backoff_max_s", "must be at least backoff_initial_s",
             lambda c: c.backoff_max_s >= c.backoff_initial_s, "backoff_initial_s"),
        rule("device", "must be a device path, or none for every device", lambda c: c.device != ""),
        rule("host", "must be a host name or address", lambda c: bool(c.host)),
    )

    def status_factor(self, status: int) -> float | None:
        """The variance factor of a TPV ``status`` (the table above); ``None``: refused."""
        return {1: self.inflation_autonomous, 2: self.inflation_dgps, 3: 1.0, 4: self.inflation_rtk_float,
                6: self.inflation_autonomous, 9: self.inflation_autonomous}.get(status)


#: Why a status is refused (the reason counted), for those the table refuses.
REFUSED_STATUS = {0: "no_fix", 5: "dead_reckoning", 7: "time_only", 8: "simulated"}
