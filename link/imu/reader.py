"""The gyro read off the control cycle: a reader thread on pymavlink, a bounded queue, one ``drain`` per cycle.

The thread opens the board's link (``[imu] url``: a serial device, or a UDP
or TCP endpoint; pymavlink's ``mavlink_connection``), reads every message,
and queues the IMU ones stamped with their arrival on the robot's clock; when
the queue is full the oldest is dropped and counted. Until samples of the
configured message come it asks the board, every ``_REQUEST_EVERY_S``, to
stream it at ``request_rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL to the system
it heard). The control cycle calls :meth:`MavlinkImuReader.drain` once: it
converts what is queued (:class:`~link.imu.convert.ImuConverter`) without
waiting, so all conversion state lives in the cycle's thread.

Nothing raises into the caller: a link that cannot be opened, or one that
fails while read, is counted, closed and opened again after a back-off.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil  # type: ignore[import-untyped]

from firmware_model.fusion.gyro import YawRateSample
from link.imu.convert import ImuConverter, ImuReport, report_of
from link.imu.imu_config import ImuConfig

#: Ask again for the stream this often until it comes.
_REQUEST_EVERY_S = 2.0
_READ_TIMEOUT_S = 0.25
_BACKOFF_S = 1.0
_MESSAGE_IDS = {"HIGHRES_IMU": 105, "SCALED_IMU": 26, "SCALED_IMU2": 116, "SCALED_IMU3": 129}
_SET_MESSAGE_INTERVAL = 511
#: Opens the link: ``(url, baud) -> connection`` (pymavlink's ``mavlink_connection`` by default).
Connect = Callable[[str, int], Any]


def _connect(url: str, baud: int) -> Any:
    return mavutil.mavlink_connection(url, baud=baud, source_system=255, source_component=190,
                                      autoreconnect=True)


class MavlinkImuReader:
    """Yaw-rate samples from a flight-controller board, one :meth:`drain` per control cycle.

    The runner's yaw-rate source (:class:`~link.runtime.ports.YawRateSource`,
    ``name`` ``"imu"``): built when ``[localisation] gyro`` is on.

    Parameters
    ----------
    config
        The ``[imu]`` section.
    clock
        The robot's clock (the cycle's ``now_s`` is read from it).
    connect
        Opens the link (tests give a loopback endpoint of their own).
    """

    name = "imu"
    outputs: tuple[str, ...] = ()

    def __init__(self, config: ImuConfig, *, clock: Callable[[], float] = time.monotonic,
                 connect: Connect = _connect) -> None:
        self.config = config
        self.converter = ImuConverter(config)
        self._clock = clock
        self._connect = connect
        self._queue: deque[tuple[float, ImuReport]] = deque(maxlen=config.queue_max)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.messages = 0
        self.dropped = 0
        self.bad_data = 0
        self.requests_sent = 0
        self.link_errors = 0
        self._wanted = 0

    # ----- the cycle's side ---------------------------------------------------------------------

    def drain(self, now_s: float) -> list[YawRateSample]:
        """Every sample received since the last call that passed the checks, oldest first. Never blocks."""
        out: list[YawRateSample] = []
        q = self._queue
        while q:
            try:
                arrival_s, report = q.popleft()
            except IndexError:  # pragma: no cover - only this thread pops
                break
            sample = self.converter.take(report, arrival_s)
            if sample is not None:
                out.append(sample)
        return out

    def report(self) -> dict[str, object]:
        """``report.json``'s ``localisation.sources.imu``: the link's counts and the samples'."""
        return {"url": self.config.url, "message": self.config.message, "messages": self.messages,
                "dropped": self.dropped, "bad_data": self.bad_data, "requests_sent": self.requests_sent,
                "link_errors": self.link_errors, **self.converter.report()}

    # ----- lifetime -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the reader thread (it opens the link, and opens it again after a failure)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="imu-reader", daemon=True)
            self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (it closes the link)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    def close(self) -> None:
        """Stop the reader (idempotent)."""
        self.stop()

    def __enter__(self) -> MavlinkImuReader:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ----- the reader thread --------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                conn = self._connect(self.config.url, self.config.baud)
            except Exception:  # noqa: BLE001 - a link that cannot be opened now: counted, tried again
                self.link_errors += 1
                self._stop.wait(_BACKOFF_S)
                continue
            try:
                self._pump(conn)
            except Exception:  # noqa: BLE001 - the thread must outlive anything the link raises: counted
                self.link_errors += 1
                self._stop.wait(_BACKOFF_S)
            finally:
                conn.close()

    def _pump(self, conn: Any) -> None:
        next_request = 0.0
        wanted = self.config.message
        while not self._stop.is_set():
            msg = conn.recv_match(blocking=True, timeout=_READ_TIMEOUT_S)
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                self.bad_data += 1
                continue
            self.messages += 1
            report = report_of(msg)
            if report is not None:
                if len(self._queue) == self._queue.maxlen:
                    self.dropped += 1
                self._queue.append((self._clock(), report))
                if report.message == wanted:
                    self._wanted += 1
            now = time.monotonic()
            if self._wanted == 0 and now >= next_request:
                self._request(conn, msg.get_srcSystem(), msg.get_srcComponent())
                next_request = now + _REQUEST_EVERY_S

    def _request(self, conn: Any, system: int, component: int) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for the configured message at ``request_rate_hz`` (if set)."""
        rate = self.config.request_rate_hz
        if rate is None:
            return
        conn.mav.command_long_send(system, component, _SET_MESSAGE_INTERVAL, 0,
                                   _MESSAGE_IDS[self.config.message], 1e6 / rate, 0, 0, 0, 0, 0)
        self.requests_sent += 1
