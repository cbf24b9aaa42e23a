"""Frame log of both directions, written with python-can's own writers.

The format follows the file suffix, as :func:`can.Logger` chooses it:
``.log`` (candump ``-L``, the project default), ``.asc``, ``.blf`` (and the
other formats python-can writes). Every record carries the timestamp the
caller supplies (simulated time in lock-step runs, so a ``.log`` is
byte-for-byte reproducible) and its direction (``is_rx``; candump ``R``/``T``,
ASC ``Rx``/``Tx``). Such files are readable by ``python -m can.player``,
``python -m can.logconvert`` and ``cantools decode <project DBC>``.

Notes
-----
* The candump format does not store an RTR frame's DLC (python-can writes
  ``123#R``), so requests read back from a ``.log`` have DLC 0; ``.asc`` and
  ``.blf`` keep it.
* Records are written in the order frames were sent and taken, and their
  timestamps never go backwards: a frame whose own time is earlier than the
  record before it (taken after a frame from another source stamped later)
  carries that record's time. (python-can's candump writer means to clamp so
  but compares with the first record only.)
* ``.asc`` puts the date of the first timestamp in its header, ``.blf`` wall
  time in its file header; only ``.log`` is fully deterministic.
* In batches (``write_through=False``, lockstep) a ``.log`` is written
  without python-can's writer taking each record: the lines it would write
  (:class:`link.candump.CandumpLines`, the same bytes) are kept and written
  :data:`BATCH_RECORDS` at a time, and at :meth:`CanLogger.flush` and
  :meth:`CanLogger.close`.
"""

from __future__ import annotations

import math
import os
import pathlib
import threading
from types import TracebackType
from typing import Protocol

import can
from can.io.canutils import CanutilsLogWriter
from can.io.generic import MessageWriter

from link.candump import CandumpLines, candump_channel
from link.errors import LinkError

#: Records of a ``.log`` written in batches kept before they are written (about 40 kB of lines).
BATCH_RECORDS = 1024

#: The writer class :func:`can.Logger` chose for a suffix, where it is python-can's own (see
#: :func:`_open_writer`).
_OWN_WRITERS: dict[str, type[MessageWriter]] = {}


class LogFormatError(LinkError, ValueError):
    """The log file suffix is not a format python-can can write."""


class FrameTap(Protocol):
    """What sees each record of the log as it is kept, with the time it was kept with (the run's recorder,
    :class:`link.runtime.recording.recorder.Recorder`)."""

    def can_frame(self, msg: can.Message, timestamp_s: float, is_rx: bool) -> None:
        """A record written through, or an error frame in batches. ``msg`` is the caller's: a tap that keeps
        anything of it copies it at once."""
        ...

    def can_line(self, line: str, dlc: int) -> None:
        """A record kept for a batch (a ``.log`` in lockstep): its line, as the file will hold it, and its DLC
        (which the line does not hold for a remote frame). The line is a new string, kept as it is; this is
        the cheap way in, since the line is made for the file anyway."""
        ...


def _open_writer(path: str) -> MessageWriter:
    """``can.Logger(path)``: for a suffix it has already answered with one of python-can's own
    writers in this process, that writer's class at once, as ``can.Logger`` makes it.

    ``can.Logger`` (python-can 4.4 on) looks through every installed package's entry points
    for writer plugins on each call: a few milliseconds per run of a sweep. A suffix's writer
    does not change within a process: from 4.4 on a plugin never takes a suffix python-can's
    own writer has, and before, the plugins were read once per process. So the class found the
    first time is the class it would find again, and it is made as ``can.Logger`` makes it
    (``cls(file=path)``). A plugin's writer, a compressed ``.gz`` log (``can.Logger`` wraps
    the file), an unknown suffix (its ``ValueError``): ``can.Logger`` itself, every time.
    """
    suffix = pathlib.PurePath(path).suffix.lower()  # as can.Logger reads it
    own = _OWN_WRITERS.get(suffix)
    if own is not None:
        return own(file=path)
    writer = can.Logger(path)
    if suffix != ".gz" and type(writer).__module__.startswith("can.io."):
        _OWN_WRITERS[suffix] = type(writer)
    return writer


class CanLogger:
    """Write CAN frames (both directions) to a python-can log file.

    Parameters
    ----------
    path
        Destination; the suffix chooses the writer (``.log`` for candump).
    channel
        Channel written with every record; ``None`` lets the writer choose
        (``vcan0`` for ``.log``, 1 for ``.asc``).
    write_through
        True (wall time, a robot): each record is pushed to the operating
        system as it is written, so a process that is killed loses none of
        the records counted. False (lockstep simulated time): records reach
        the file in batches (the writer's file buffer, :meth:`flush`,
        :meth:`close`); a process killed mid-run loses at most the newest
        batch, which a re-run of the same seed reproduces bit for bit.
    tap
        Sees every record kept (:class:`FrameTap`: the frame written
        through, or in batches its line): the run's recording takes its CAN
        channel from the log here, the frames as logged; ``None``: nothing.

    Attributes
    ----------
    records_written
        Frames handed to the writer without error; each :meth:`write` call
        adds at most one, so the count is exact (no duplicate, no drop). In
        batches, the records of a batch count when the batch is written
        (every one by :meth:`close`).
    write_errors
        :meth:`write` calls whose writer raised (the frame is not in the file);
        in batches, every record of a batch whose write raised.
    """

    def __init__(self, path: str | os.PathLike[str], *, channel: str | int | None = None,
                 write_through: bool = True, tap: FrameTap | None = None) -> None:
        self.path = os.fspath(path)
        self._tap = tap
        self.channel = channel
        self.write_through = write_through
        try:
            self._writer: MessageWriter = _open_writer(self.path)
        except ValueError as exc:
            raise LogFormatError(f"cannot write a CAN log to {self.path!r}: {exc}") from exc
        self._lock = threading.Lock()
        # python-can's own writers turn a record into text or bytes at once and keep nothing of
        # it, so one record is refilled (under the lock) for each write; another writer (a
        # plugin) gets a fresh Message per record.
        self._scratch: can.Message | None = (can.Message() if type(self._writer).__module__.startswith("can.io.")
                                             else None)
        self._closed = False
        self._last_s = -math.inf
        self.records_written = 0
        self.write_errors = 0
        # In batches, a .log's lines (python-can's own writer's bytes), written BATCH_RECORDS at a time.
        self._lines: list[str] | None = None
        if not write_through and type(self._writer) is CanutilsLogWriter:
            self._lines = []
            self._candump = CandumpLines()
            self._candump_channel = candump_channel(channel, self._writer.channel)

    def write(self, msg: can.Message, timestamp_s: float, *, is_rx: bool) -> bool:
        """Append one record; return True when it was written (in batches: kept for the next batch).

        ``msg`` is not modified (a copy carries ``timestamp_s`` and ``is_rx``).
        Writer errors (disk full...) are counted in :attr:`write_errors`, not
        raised, since this runs inside the control loop.

        Raises
        ------
        LinkError
            The logger was closed (a programming error).
        """
        with self._lock:
            if self._closed:
                raise LinkError(f"CAN log {self.path!r} is closed")
            t = float(timestamp_s)
            if t < self._last_s:  # never backwards (see the module's notes); NaN is not < anything
                t = self._last_s
            elif t == t:
                self._last_s = t
            timestamp_s = t
            lines = self._lines
            if lines is not None:
                line = self._candump.line(msg, t, self._candump_channel, is_rx)
                lines.append(line)
                if len(lines) >= BATCH_RECORDS:
                    self._write_lines()
                tap = self._tap
                if tap is not None:  # the tap sees each record as it is kept: its line (an error frame's
                    if msg.is_error_frame:  # line holds neither its id nor its direction: the frame)
                        tap.can_frame(msg, timestamp_s, is_rx)
                    else:
                        tap.can_line(line, msg.dlc)
                return True
            record = self._scratch
            if record is None:
                record = can.Message(
                    timestamp=float(timestamp_s), arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame, dlc=msg.dlc,
                    data=None if msg.is_remote_frame else msg.data, is_fd=msg.is_fd,
                    bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                    is_rx=is_rx, channel=self.channel)
            else:  # the same fields, as can.Message(...) above would set them
                record.timestamp = float(timestamp_s)
                record.arbitration_id = msg.arbitration_id
                record.is_extended_id = msg.is_extended_id
                record.is_remote_frame = msg.is_remote_frame
                record.is_error_frame = msg.is_error_frame
                record.dlc = msg.dlc
                record.data = bytearray() if msg.is_remote_frame else msg.data
                record.is_fd = msg.is_fd
                record.bitrate_switch = msg.bitrate_switch
                record.error_state_indicator = msg.error_state_indicator
                record.is_rx = is_rx
                record.channel = self.channel
            try:
                self._writer.on_message_received(record)
                if self.write_through:
                    # Write through to the OS at once: a process killed at any moment (SIGKILL,
                    # a crash, power cut aside) keeps every record written before it died.
                    self._flush_file()
            except (OSError, ValueError, TypeError):
                self.write_errors += 1
                return False
            self.records_written += 1
            if self._tap is not None:
                self._tap.can_frame(msg, timestamp_s, is_rx)
            return True

    def _write_lines(self) -> None:
        """Write the batch of lines kept (under the lock); count them written, or failed."""
        lines = self._lines
        if not lines:
            return
        n = len(lines)
        try:
            self._writer.file.write("".join(lines))  # type: ignore[attr-defined]  # a CanutilsLogWriter's
        except (OSError, ValueError, TypeError):
            self.write_errors += n
        else:
            self.records_written += n
        lines.clear()

    def _flush_file(self) -> None:
        file = getattr(self._writer, "file", None)
        if file is not None and hasattr(file, "flush"):
            file.flush()

    def flush(self) -> None:
        """Push buffered records to the file (where the writer supports it)."""
        with self._lock:
            if not self._closed:
                self._write_lines()
                self._flush_file()

    def close(self) -> None:
        """Finish the file (writes trailers, e.g. BLF). Idempotent; a failing last flush is counted."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._write_lines()
                self._writer.stop()
            except (OSError, ValueError):
                self.write_errors += 1

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def __enter__(self) -> CanLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
