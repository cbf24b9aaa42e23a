"""The emulated pose source's packets delivered to the robot: in its own process, or over UDP.

The robot takes a companion computer's poses on its companion link
(:class:`~link.mavlink.companion.CompanionLink`, the deployed code, decoding
with the deployed handlers). The bench feeds that link the emulated source's
packets (:class:`~hil_sim.emulator.pose_source.PosePublisher`):

- :class:`ScheduledPoseTransport`, for the in-process plants (lockstep or
  wall time): a :class:`~link.mavlink.transport.Transport` (the wires' seam
  made to be implemented) whose every read first lets the publisher take
  the true pose when one is due, then hands over the packets whose arrival
  time has come on the loop's clock. In lockstep nothing else moves: the
  same seed is the same run, bit for bit.
- :class:`UdpPoseSender`, for ``difftrack emulator`` in its own process: a
  thread that does what a companion computer's pymavlink does, listening on
  ``udpin:HOST:PORT``, answering to the vehicle whose heartbeat came there,
  and sending each packet at its arrival time on the monotonic clock.

:class:`PoseSourceReport` puts the publisher's counts in ``report.json``
(``emulated_pose``) through the runner's observer hook.
"""

from __future__ import annotations

import heapq
import itertools
import socket
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from hil_sim.emulator.pose_source import PosePublisher
from hil_sim.run_config import RunConfig
from hil_sim.truth import TruthSource
from link.errors import BusSpecError
from link.mavlink.signing import load_signing_key, signing_timestamp
from link.mavlink.transport import Transport
from link.runtime.gcs import GcsBridge
from link.runtime.mavlink_pose import open_pose_sources
from link.runtime.observer import CycleObserver, CycleRecord
from link.runtime.ports import PoseSource
from link.runtime.trace import TruthColumns

Pose = tuple[float, float, float]
#: A packet due at a time counts as arrived at a loop time this much earlier (k * T against t + latency).
_ARRIVAL_EPSILON_S = 1e-9


class _Arrivals:
    """Packets by arrival time (jitter and bursts reorder them)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, bytes]] = []
        self._seq = itertools.count()

    def push(self, arrival_s: float, packet: bytes) -> None:
        heapq.heappush(self._heap, (arrival_s, next(self._seq), packet))

    def next_s(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    def pop_due(self, now_s: float, max_n: int) -> list[bytes]:
        out: list[bytes] = []
        heap = self._heap
        while heap and heap[0][0] <= now_s + _ARRIVAL_EPSILON_S and len(out) < max_n:
            out.append(heapq.heappop(heap)[2])
        return out


class ScheduledPoseTransport(Transport):
    """The emulated source's packets at their arrival times on the loop's clock (see the module docstring).

    Parameters
    ----------
    publisher
        The emulated source (its sink is set to this transport).
    truth
        The true pose now (the plant's, as of its newest sense).
    clock
        The loop's time (the scheduler's ``now_s``).
    """

    datagrams = True

    def __init__(self, publisher: PosePublisher, truth: Callable[[], Pose], clock: Callable[[], float]) -> None:
        self.publisher = publisher
        self._truth = truth
        self._clock = clock
        self._arrivals = _Arrivals()
        publisher.sink = self._arrivals.push
        self.dropped = 0
        self.heartbeats_seen = 0

    def _pump(self) -> float:
        """The pose due by now taken (one per call at most: the truth is the truth now); the time now."""
        now = self._clock()
        if self.publisher.due(now):
            self.publisher.sample(now, self._truth())
        return now

    def readable(self) -> bool:
        now = self._pump()
        nxt = self._arrivals.next_s()
        return nxt is not None and nxt <= now + _ARRIVAL_EPSILON_S

    def receive(self, max_chunks: int) -> list[bytes]:
        return self._arrivals.pop_due(self._pump(), max_chunks)

    def write(self, buf: bytes) -> bool:
        """The vehicle's heartbeat on the companion link: the emulated source needs none."""
        self.heartbeats_seen += 1
        return True

    def close(self) -> None:
        """Nothing to release."""


class UdpPoseSender:
    """The emulated source over UDP, as a companion computer (see the module docstring).

    Parameters
    ----------
    url
        ``udpin:HOST:PORT``: where the vehicle's companion (or ground-station) link sends its heartbeat.
    publisher
        The emulated source (its sink is set here).
    truth
        The true pose now (another thread's emulator, moved at every step).
    clock
        The source's time (the emulator's: its stamps and due times).

    Raises
    ------
    link.errors.BusSpecError
        A url that is not ``udpin:HOST:PORT``, or a port that cannot be bound.
    """

    def __init__(self, url: str, publisher: PosePublisher, truth: Callable[[], Pose],
                 clock: Callable[[], float]) -> None:
        parts = url.split(":")
        if len(parts) != 3 or parts[0] != "udpin" or not parts[2].isdigit():
            raise BusSpecError(f"emulated pose: expected udpin:HOST:PORT, got {url!r}")
        try:
            self._sock = socket.socket(socket.AF_INET6 if ":" in parts[1] else socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((parts[1], int(parts[2])))
        except OSError as exc:
            raise BusSpecError(f"emulated pose: {url}: {exc}") from exc
        self._sock.settimeout(0.002)
        self.publisher = publisher
        self._arrivals = _Arrivals()
        publisher.sink = self._arrivals.push
        self._truth = truth
        self._clock = clock
        self.peer: tuple[str, int] | None = None
        self.sent = 0
        self.unsent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="emulated-pose", daemon=True)

    def start(self) -> None:
        """Start sending (the thread)."""
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            now = self._clock()
            if self.publisher.due(now):
                self.publisher.sample(now, self._truth())
            for packet in self._arrivals.pop_due(now, 64):
                if self.peer is None:
                    self.unsent += 1
                    continue
                try:
                    self._sock.sendto(packet, self.peer)
                    self.sent += 1
                except OSError:
                    self.unsent += 1
            try:
                _, addr = self._sock.recvfrom(65535)   # the vehicle's heartbeat: where to answer
                self.peer = (addr[0], addr[1])
            except (TimeoutError, BlockingIOError):
                pass
            except OSError:
                time.sleep(0.002)

    def close(self) -> None:
        """Stop the thread and release the socket; idempotent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._sock.close()

    def summary(self) -> dict[str, object]:
        """The publisher's counts, and the packets sent or not (no vehicle heard yet)."""
        return {**self.publisher.counts.as_dict(), "udp_sent": self.sent, "udp_unsent": self.unsent}


class PoseSourceReport:
    """The emulated source's counts into ``report.json`` (``emulated_pose``), by the runner's observer hook."""

    knows_truth = False
    outputs: tuple[str, ...] = ()

    def __init__(self, publisher: PosePublisher) -> None:
        self.publisher = publisher

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """Nothing per cycle."""
        return None

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """``{"emulated_pose": counts}``."""
        return {"emulated_pose": self.publisher.counts.as_dict()}


def publisher_of(config: RunConfig) -> PosePublisher:
    """The emulated source of ``config`` (signing with the robot's key when its signing is on)."""
    path = config.mavlink.signing_key_path
    return PosePublisher(config.emulated_pose, config.seed, lambda _t, _b: None,
                         signing_key=load_signing_key(path) if path is not None else None,
                         signing_timestamp=signing_timestamp(time.time()))


def emulated_pose_sources(config: RunConfig, port: object, clock: Callable[[], float], gcs: GcsBridge | None
                          ) -> tuple[tuple[PoseSource, ...], tuple[CycleObserver, ...]]:
    """The run's pose sources (``[localisation]`` on), and the observer that reports the emulated one.

    With ``[emulated_pose]`` on and a plant whose truth is live (in this
    process), the robot's companion link reads :class:`ScheduledPoseTransport`;
    otherwise the links are the configured ones (the emulator's process
    sends to ``[mavlink] companion_url`` itself).
    """
    live = isinstance(port, TruthSource) and not port.deferred
    if not (config.emulated_pose.enabled and config.localisation.enabled and live):
        return open_pose_sources(config, gcs), ()
    assert isinstance(port, TruthSource)
    publisher = publisher_of(config)

    def truth() -> Pose:
        x1, x2, th, _, _ = port.truth_now()
        return x1, x2, th

    transport = ScheduledPoseTransport(publisher, truth, clock)
    return open_pose_sources(config, gcs, companion_transport=transport), (PoseSourceReport(publisher),)
