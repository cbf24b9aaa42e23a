"""The emulated robot as a GNSS receiver: its true position as a receiver reports it, in NMEA.

:class:`GnssReceiver` samples the true position at its epochs (``rate_hz``,
``k / rate_hz`` on the run's clock), adds white noise of ``noise_sigma_m``
on each axis, converts it through the local origin to latitude and longitude
(:meth:`link.mavlink.mission.LocalOrigin.to_global`, the inverse of the
conversion the robot applies) and writes GGA, GST and RMC sentences
(:mod:`hil_sim.emulator.nmea`) that are due ``latency_s`` after the epoch.
The quality (GGA 4 RTK fixed, 5 RTK float, 2 DGPS, 1 autonomous) is the
configured one; an epoch is a *fix loss* (GGA quality 0, RMC status V) inside
a configured outage or with probability ``fix_loss_probability``.

Repeatable bit for bit: one :class:`random.Random` seeded with the run's seed
draws, for every epoch in order, the north noise, the east noise and the
fix-loss uniform (always all three, so a fix loss does not shift the noise of
the epochs after it). The UTC time of an epoch is ``utc_at_zero_s`` plus its
time on the run's clock: the sentences do not depend on the wall clock.

Three ways out of the receiver:

- a log for gpsfake (:func:`nmea_log`): the sentences of every epoch in order,
  which ``gpsfake`` replays through a pty into a gpsd of its own;
- a live stream (:class:`UdpNmeaSender`): each epoch's sentences in one UDP
  datagram to a gpsd started with the source ``udp://127.0.0.1:PORT``
  (gpsfake cannot follow a live stream: it reads its whole log before it
  starts, see ``docs/gnss.md``);
- in process (:meth:`GnssEpoch.reports`): the reports gpsd would make of the
  epoch, for :meth:`link.gnss.fix.FixConverter.take_report` (lockstep runs).

On the emulator's own time grid it is a :class:`GnssSensor` (epochs measured
at their ticks, handed on when due); on any caller's clock a
:class:`GnssStream`. The settings are ``[emulator_gnss]``
(:class:`~hil_sim.emulator.sensor_config.EmulatorGnssConfig`).
"""

from __future__ import annotations

import math
import random
import socket
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from hil_sim.emulator import nmea
from hil_sim.emulator.sensor_config import QUALITIES, EmulatorGnssConfig
from link.gnss.fix import GpsFix, GstErrors
from link.mavlink.mission import LocalOrigin

SECTION = "emulator_gnss"
#: ArduPilot SITL's CMAC field, the ``[mavlink]`` origin's default.
DEFAULT_ORIGIN = LocalOrigin(-35.363262, 149.165237, 584.0)


@dataclass(frozen=True, slots=True)
class GnssEpoch:
    """One epoch of the receiver: what it measured and the sentences it wrote.

    ``lat_deg``/``lon_deg`` and ``measured`` are ``None`` for a fix loss.
    """

    t_s: float
    due_s: float
    utc_s: float
    quality: str | None
    true: tuple[float, float]
    measured: tuple[float, float] | None
    lat_deg: float | None
    lon_deg: float | None
    reported_sigma_m: float
    sentences: tuple[str, ...]
    device: str = "emulated"

    def text(self) -> str:
        """The epoch's sentences as the serial line carries them."""
        return "".join(self.sentences)

    def reports(self) -> tuple[GstErrors | GpsFix, ...]:
        """The reports gpsd makes of this epoch (GST then TPV, as it emits them)."""
        if self.quality is None:
            return (GpsFix(self.device, 1, 0, self.utc_s, None, None, None, None, None, None, None, None),)
        status = QUALITIES[self.quality][2]
        s = self.reported_sigma_m
        return (GstErrors(self.device, self.utc_s, s, s),
                GpsFix(self.device, 3, status, self.utc_s, self.lat_deg, self.lon_deg, None, None, None, None,
                       None, None))


class GnssReceiver:
    """Samples the true position at its epochs (module docstring).

    Call :meth:`measure` at each :attr:`next_epoch_s` in turn with the true
    pose then.

    Parameters
    ----------
    config
        The receiver (``[emulator_gnss]``).
    origin
        The local frame's geodetic origin (the run's ``[mavlink]`` one).
    seed
        Seeds the noise and the fix losses.
    """

    def __init__(self, config: EmulatorGnssConfig, origin: LocalOrigin = DEFAULT_ORIGIN, seed: int = 0) -> None:
        self.config = config
        self.origin = origin
        self._rng = random.Random(seed)
        self._k = 0

    @property
    def next_epoch_s(self) -> float:
        """The run time of the next epoch to measure."""
        return self._k / self.config.rate_hz

    def _lost(self, t_s: float, u: float) -> bool:
        cfg = self.config
        return u < cfg.fix_loss_probability or any(a <= t_s < a + d for a, d in cfg.outages)

    def measure(self, x1_m: float, x2_m: float, theta_rad: float = 0.0, speed_mps: float = 0.0) -> GnssEpoch:
        """The epoch at :attr:`next_epoch_s` of a robot truly at ``(x1_m, x2_m)`` (north, east) then."""
        cfg = self.config
        t = self.next_epoch_s
        self._k += 1
        dn = self._rng.gauss(0.0, 1.0) * cfg.noise_sigma_m
        de = self._rng.gauss(0.0, 1.0) * cfg.noise_sigma_m
        u = self._rng.random()
        utc = cfg.utc_at_zero_s + t
        sigma = cfg.noise_sigma_m if cfg.reported_sigma_m is None else cfg.reported_sigma_m
        if self._lost(t, u):
            return GnssEpoch(t, t + cfg.latency_s, utc, None, (x1_m, x2_m), None, None, None, sigma,
                             self._sentences(utc, None, None, None, theta_rad, 0.0, sigma))
        n, e = x1_m + dn, x2_m + de
        lat, lon = self.origin.to_global(n, e)
        return GnssEpoch(t, t + cfg.latency_s, utc, cfg.quality, (x1_m, x2_m), (n, e), lat, lon, sigma,
                         self._sentences(utc, lat, lon, cfg.quality, theta_rad, speed_mps, sigma))

    def _sentences(self, utc: float, lat: float | None, lon: float | None, quality: str | None,
                   theta_rad: float, speed_mps: float, sigma: float) -> tuple[str, ...]:
        """GGA, GST, RMC: RMC last, so gpsd's report of the epoch comes after its errors."""
        cfg = self.config
        gga_q, mode, _ = QUALITIES[quality] if quality is not None else (0, "N", 0)
        course = math.degrees(theta_rad) % 360.0
        out = [nmea.gga(cfg.talker, utc, lat, lon, gga_q, cfg.satellites if quality else 0,
                        cfg.hdop if quality else None, self.origin.alt_m, 0.0)]
        if quality is not None:
            out.append(nmea.gst(cfg.talker, utc, sigma, sigma, sigma, 0.0, sigma, sigma, 2.0 * sigma))
        out.append(nmea.rmc(cfg.talker, utc, lat, lon, mode, speed_mps, course))
        return tuple(out)


class GnssStream:
    """The receiver on its caller's clock: one :meth:`update` per emulator step.

    Each epoch is measured at the first update at or after its time, with the
    pose given then (a step late at most: 0.3 mm at 1 ms and 0.3 m/s), and
    released by the first update at or after its due time (epoch + latency).
    Pure: in lockstep the same steps give the same epochs, bit for bit.
    """

    def __init__(self, receiver: GnssReceiver) -> None:
        self.receiver = receiver
        self._pending: deque[GnssEpoch] = deque()

    def update(self, t_s: float, x1_m: float, x2_m: float, theta_rad: float = 0.0,
               speed_mps: float = 0.0) -> list[GnssEpoch]:
        """The epochs due by ``t_s`` (oldest first), the robot being at ``(x1_m, x2_m)`` now."""
        rx = self.receiver
        while rx.next_epoch_s <= t_s:
            self._pending.append(rx.measure(x1_m, x2_m, theta_rad, speed_mps))
        out: list[GnssEpoch] = []
        while self._pending and self._pending[0].due_s <= t_s:
            out.append(self._pending.popleft())
        return out

    def next_event_s(self) -> float:
        """When the next update has something to do (an epoch to measure or one to release)."""
        due = self._pending[0].due_s if self._pending else math.inf
        return min(self.receiver.next_epoch_s, due)


class GnssSensor:
    """The receiver on the emulator's time grid: each epoch measured at its time, handed on when due.

    The emulator core calls :meth:`on_time` at every :meth:`next_time_s`
    with the true pose then (:meth:`hil_sim.emulator.core.EmulatorCore.attach`);
    ``deliver`` gets each epoch at its due time (epoch + latency).
    """

    def __init__(self, receiver: GnssReceiver, deliver: Callable[[GnssEpoch], None]) -> None:
        self.receiver = receiver
        self.deliver = deliver
        self._pending: deque[GnssEpoch] = deque()
        self._last: tuple[float, float, float] | None = None

    def next_time_s(self) -> float:
        """When the sensor next has something to do."""
        due = self._pending[0].due_s if self._pending else math.inf
        return min(self.receiver.next_epoch_s, due)

    def on_time(self, t_s: float, pose: tuple[float, float, float]) -> None:
        """Measure the epochs due by ``t_s`` with the pose now; hand on those whose time to leave has come."""
        rx = self.receiver
        while rx.next_epoch_s <= t_s + 1e-9:
            speed = 0.0
            if self._last is not None and t_s > self._last[0]:
                speed = math.hypot(pose[0] - self._last[1], pose[1] - self._last[2]) / (t_s - self._last[0])
            self._last = (t_s, pose[0], pose[1])
            self._pending.append(rx.measure(pose[0], pose[1], pose[2], speed))
        while self._pending and self._pending[0].due_s <= t_s + 1e-9:
            self.deliver(self._pending.popleft())


def nmea_log(epochs: Iterable[GnssEpoch]) -> str:
    """A log for gpsfake: every epoch's sentences in order."""
    return "".join(e.text() for e in epochs)


class UdpNmeaSender:
    """Each epoch's sentences as one UDP datagram to a gpsd reading ``udp://HOST:PORT``.

    Parameters
    ----------
    port
        gpsd's UDP source port.
    host
        Its address (loopback).
    """

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.address = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0
        self.errors = 0

    def send(self, epoch: GnssEpoch) -> None:
        """Send one epoch (a failure is counted, never raised: gpsd may not be up yet)."""
        try:
            self._sock.sendto(epoch.text().encode("ascii"), self.address)
            self.sent += 1
        except OSError:
            self.errors += 1

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
