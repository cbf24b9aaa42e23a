"""Telemetry log (``.tlog``) of both directions, readable by ``mavlogdump.py``.

A tlog is a sequence of records: an 8-byte big-endian Unix time in
microseconds, then one raw MAVLink packet (reference B3). pymavlink's own
``setup_logfile`` logs nothing on UDP links, so the endpoint writes records
itself. Packets are logged as they went over the wire, signatures included
(a signature is no secret; SETUP_SIGNING, which would carry a key, is never
logged). Writes go to a buffered file flushed about once a second.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")

PacketTap = Callable[[float, bytes], None]
"""``tap(unix_s, packet)``: sees each packet logged, with its stamp (the run's recorder's MAVLink channel)."""


class TlogWriter:
    """Append timestamped packets to a tlog file (created or truncated); ``tap`` sees each one (:data:`PacketTap`)."""

    def __init__(self, path: str | Path, *, tap: PacketTap | None = None) -> None:
        self.path = Path(path)
        self._tap = tap
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._last_flush_s = 0.0

    def write(self, unix_s: float, packet: bytes) -> None:
        """Append one packet stamped with Unix time ``unix_s``."""
        usec = int(unix_s * 1e6) & ~3  # as pymavlink stamps its own logs
        self._file.write(_STAMP.pack(usec) + bytes(packet))
        if self._tap is not None:
            self._tap(unix_s, packet)

    def maybe_flush(self, unix_s: float, every_s: float = 1.0) -> None:
        """Flush if the last flush is more than ``every_s`` old."""
        if unix_s - self._last_flush_s >= every_s:
            self._file.flush()
            self._last_flush_s = unix_s

    def close(self) -> None:
        """Flush and close."""
        if not self._file.closed:
            self._file.close()
