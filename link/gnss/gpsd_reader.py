"""gpsd read off the control cycle: a reader thread, a bounded queue, one ``drain`` per cycle.

gpsd is the daemon every Linux GPS client talks to: it owns the receiver's
serial device, decodes its NMEA (or binary) stream and serves JSON reports on
``127.0.0.1:2947``. The client library is `gpsdclient`_ (MIT, pure Python,
typed, no dependencies): it opens the socket, sends ``?WATCH`` for JSON,
checks gpsd's ``VERSION`` greeting and yields one report per line. Chosen
over the alternatives on PyPI because ``gps3`` stopped at Python 3.5 (2016),
``gps`` on PyPI is gpsd 3.19's module of 2019 (the current one ships only
with the system's gpsd, as ``python3-gps``, for the system's Python), and
``gpsd-py3`` is unmaintained since 2017; gpsd's JSON protocol itself is
stable (protocol 3.x since gpsd 3.0), which is what a thin client needs.

.. _gpsdclient: https://pypi.org/project/gpsdclient/

Threads
-------
The reader thread blocks on the socket and does nothing but put each line,
stamped with its arrival (the robot's clock and the wall clock), into a
bounded queue; when it is full the oldest line is dropped and counted. The
control cycle calls :meth:`GpsdReader.drain` once: it takes what is queued
without waiting, parses it and converts the fixes
(:class:`~link.gnss.fix.FixConverter`), so all conversion state lives in the
cycle's thread and nothing in the cycle ever blocks on gpsd.

Trouble
-------
Nothing raises into the caller. A refused connection, a peer that is not
gpsd (no ``VERSION`` greeting), a connection gpsd closes (gpsd killed or
restarted), bytes that are not text, or ``silence_s`` without a line: the
connection is closed, counted under its reason (:data:`LINK_EVENTS`), and
made again after a back-off that doubles up to ``backoff_max_s``.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from gpsdclient.client import GPSDClient

from firmware_model.fusion import PoseMeasurement
from link.gnss.fix import FixConverter, FixCounts, GpsFix, fix_report, gps_fix_type, gps_raw
from link.gnss.gnss_config import GnssConfig
from link.mavlink.gps_raw import GpsRaw
from link.mavlink.mission import LocalOrigin

#: Why a connection ended or failed (each counted).
LINK_EVENTS = ("refused", "not_gpsd", "closed", "silent", "lost", "not_text", "error")

#: ``GPSDClient(host, port, timeout)`` or a stand-in with its ``json_stream``/``close``/``sock``.
ClientFactory = Callable[[str, int, float], GPSDClient]


@dataclass(slots=True)
class LinkCounts:
    """The reader thread's own counts (written by that thread only)."""

    connects: int = 0
    lines: int = 0
    dropped: int = 0
    events: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LINK_EVENTS, 0))


@dataclass(frozen=True, slots=True)
class GpsCounts:
    """A snapshot of everything counted: the link's and the fixes'."""

    connected: bool
    connects: int
    lines: int
    dropped: int
    events: dict[str, int]
    fixes: FixCounts


def _default_client(host: str, port: int, timeout_s: float) -> GPSDClient:
    return GPSDClient(host=host, port=port, timeout=timeout_s)


class GpsdReader:
    """Position measurements from gpsd, one :meth:`drain` per control cycle: the runner's GPS pose source.

    A :class:`~link.runtime.ports.PoseSource` (``name`` ``"gpsd"``): the
    runtime builds one when ``[gnss] enabled`` (:func:`link.gnss.open_gpsd`),
    drains it every cycle, reports its counts and closes it with the run.

    Parameters
    ----------
    config
        Where gpsd is and how fixes are timed, weighted and refused.
    origin
        The local frame's geodetic origin.
    clock
        The robot's clock, the one the cycle's ``now_s`` is read from
        (monotonic in a wall-clock run).
    wall_clock
        UTC seconds (the ``synchronised`` clock mode compares it with the fix times).
    client_factory
        Makes the gpsd client for each connection (tests give another port).
    """

    name = "gpsd"
    outputs: tuple[str, ...] = ()

    def __init__(self, config: GnssConfig, origin: LocalOrigin, *,
                 clock: Callable[[], float] = time.monotonic, wall_clock: Callable[[], float] = time.time,
                 client_factory: ClientFactory = _default_client) -> None:
        self.config = config
        self.converter = FixConverter(config, origin)
        self.link = LinkCounts()
        self._clock = clock
        self._wall = wall_clock
        self._factory = client_factory
        self._queue: deque[tuple[float, float, str]] = deque(maxlen=config.queue_max)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._client: GPSDClient | None = None
        self._connected = False

    # ----- the cycle's side ---------------------------------------------------------------------

    def drain(self, now_s: float) -> list[PoseMeasurement]:
        """Every fix received since the last call that passed the checks, oldest first. Never blocks."""
        out: list[PoseMeasurement] = []
        q = self._queue
        while q:
            try:
                arrival_s, wall_s, line = q.popleft()
            except IndexError:  # pragma: no cover - only this thread pops
                break
            m = self.converter.take(line, arrival_s, wall_s, now_s)
            if m is not None:
                out.append(m)
        return out

    @property
    def last_fix(self) -> GpsFix | None:
        """The newest TPV report taken by :meth:`drain` (refused or not): what GPS_RAW_INT reports."""
        return self.converter.last_fix

    @property
    def last_taken_s(self) -> float | None:
        """Robot time of the newest fix :meth:`drain` returned (``None`` before the first)."""
        return self.converter.last_taken_s

    def counts(self) -> GpsCounts:
        """What was counted so far (a snapshot)."""
        k = self.link
        return GpsCounts(self._connected, k.connects, k.lines, k.dropped, dict(k.events),
                         self.converter.counts.copy())

    def gps_raw(self) -> GpsRaw | None:
        """The newest report :meth:`drain` took, for GPS_RAW_INT (the cycle's thread only)."""
        return gps_raw(self.converter)

    def report(self) -> dict[str, object]:
        """``report.json``'s ``localisation.sources.gpsd``: the link's counts and the fixes'."""
        c = self.counts()
        return {"connected": c.connected, "connects": c.connects, "lines": c.lines, "dropped": c.dropped,
                "events": c.events, **fix_report(c.fixes), "last_fix_type": gps_fix_type(self.last_fix)}

    def close(self) -> None:
        """Stop the reader (idempotent)."""
        self.stop()

    # ----- lifetime -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the reader thread (it connects, and reconnects, by itself)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="gpsd-reader", daemon=True)
            self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close the connection (wakes a blocked read by shutting the socket)."""
        self._stop.set()
        self._shutdown_socket()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    def __enter__(self) -> GpsdReader:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ----- the reader thread --------------------------------------------------------------------

    def _shutdown_socket(self) -> None:
        client = self._client
        sock = getattr(client, "sock", None) if client is not None else None
        if isinstance(sock, socket.socket):
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _run(self) -> None:
        cfg = self.config
        backoff = cfg.backoff_initial_s
        while not self._stop.is_set():
            good, event = self._session()
            if event is not None:
                self.link.events[event] += 1
            if self._stop.is_set():
                break
            backoff = cfg.backoff_initial_s if good else min(2.0 * backoff, cfg.backoff_max_s)
            self._stop.wait(backoff)

    def _session(self) -> tuple[bool, str | None]:
        """One connection, until it ends: ``(whether any line came, why it ended)``."""
        cfg = self.config
        client = self._factory(cfg.host, cfg.port, cfg.silence_s)
        self._client = client
        got = False
        try:
            got = self._pump(client.json_stream())
            return got, None if self._stop.is_set() else "closed"
        except TimeoutError:
            return got, "silent"
        except ConnectionRefusedError:
            return got, "refused"
        except UnicodeDecodeError:
            return got, "not_text"
        except OSError as exc:
            # gpsdclient raises a bare OSError (no errno) when the greeting is not gpsd's.
            return got, "lost" if exc.errno is not None or self._stop.is_set() else "not_gpsd"
        except Exception:  # noqa: BLE001 - the thread must outlive anything the client raises: counted
            return got, "error"
        finally:
            self._connected = False
            self._client = None
            client.close()  # type: ignore[no-untyped-call]  # gpsdclient leaves close() unannotated

    def _pump(self, lines: Iterable[str]) -> bool:
        got = False
        for line in lines:
            if not got:
                got = True
                self._connected = True
                self.link.connects += 1
            if self._stop.is_set():
                break
            self.link.lines += 1
            if len(self._queue) == self._queue.maxlen:
                self.link.dropped += 1
            self._queue.append((self._clock(), self._wall(), line))
        return got
