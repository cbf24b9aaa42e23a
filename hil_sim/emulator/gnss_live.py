"""The emulated receiver on the wall clock: epochs sampled as time passes, sentences sent when due.

For the wall-clock HIL path ``emulator -> NMEA -> gpsd -> the robot's
reader``: a thread wakes at each event of a
:class:`~hil_sim.emulator.gnss.GnssStream` (an epoch to measure, ``k /
rate_hz`` after :meth:`LiveGnssFeed.start`, or one to send, ``latency_s``
later), reads the truth then and sends what is due to gpsd's UDP source
(:class:`~hil_sim.emulator.gnss.UdpNmeaSender`). The emulator process hands
it its true pose as a callable (or calls ``GnssStream.update`` from its own
loop instead). The sentences carry the receiver's own UTC (``utc_at_zero_s``
plus the time since start), so the robot's reader maps them with its jitter
correction as it would a real receiver's.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from hil_sim.emulator.gnss import GnssEpoch, GnssReceiver, GnssStream, UdpNmeaSender

#: The true ``(x1_m, x2_m, theta_rad, speed_mps)`` at a time since the feed started.
Truth = Callable[[float], tuple[float, float, float, float]]


class LiveGnssFeed:
    """A thread that runs a :class:`GnssReceiver` against the wall clock and sends its epochs.

    Parameters
    ----------
    receiver
        The receiver model.
    sender
        Where the sentences go.
    truth
        The true pose at a time since start.
    clock
        A monotonic clock (s).
    """

    def __init__(self, receiver: GnssReceiver, sender: UdpNmeaSender, truth: Truth, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = GnssStream(receiver)
        self.sender = sender
        self.truth = truth
        self.epochs: list[GnssEpoch] = []
        self._clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    def start(self) -> None:
        """Start at the receiver's epoch 0 now."""
        self._t0 = self._clock()
        self._thread = threading.Thread(target=self._run, name="gnss-feed", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (the socket stays the caller's)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(max(self._t0 + self.stream.next_event_s() - self._clock(), 0.0)):
            t = self._clock() - self._t0
            for epoch in self.stream.update(t, *self.truth(t)):
                self.epochs.append(epoch)
                self.sender.send(epoch)
