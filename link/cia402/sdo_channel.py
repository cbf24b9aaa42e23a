"""A non-blocking SDO client channel: one request in flight, advanced by the loop's polls.

canopen's :class:`canopen.sdo.SdoClient` blocks on a queue until the
server answers. That suits a tool in wall time (:mod:`link.cia402.tools`
uses it), not the control loop: in lockstep the emulated drives answer
only when the bench advances them, which it does between the loop's calls,
never while one blocks. :class:`SdoChannel` frames the same CiA 301
transfers with canopen's own protocol constants and OD codecs, but returns
at once: :meth:`SdoChannel.start` gives the request frame,
:meth:`SdoChannel.on_response` takes each answer (and may give the next
segment request), :meth:`SdoChannel.check_timeout` re-sends or gives up on
the loop's clock. Expedited downloads (values of at most 4 bytes, all the
bring-up writes) and uploads, expedited or segmented, are supported.

Nothing here raises on a bad answer: an unexpected frame ends the transfer
with an :class:`SdoOutcome` saying why (and an abort frame to send).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

from canopen.sdo.constants import (
    ABORT_INVALID_COMMAND_SPECIFIER,
    ABORT_TIMED_OUT,
    ABORT_TOGGLE_NOT_ALTERNATED,
    EXPEDITED,
    NO_MORE_DATA,
    REQUEST_ABORTED,
    REQUEST_DOWNLOAD,
    REQUEST_SEGMENT_UPLOAD,
    REQUEST_UPLOAD,
    RESPONSE_ABORTED,
    RESPONSE_DOWNLOAD,
    RESPONSE_SEGMENT_UPLOAD,
    RESPONSE_UPLOAD,
    SDO_STRUCT,
    SIZE_SPECIFIED,
    TOGGLE_BIT,
)

#: Uploads longer than this are refused (a node that announces more is wrong or hostile).
MAX_UPLOAD_BYTES: Final = 4096


@dataclass(frozen=True, slots=True)
class SdoRequest:
    """One SDO transfer: a write of ``data`` (expedited, 1..4 bytes) or, ``data`` ``None``, a read."""

    index: int
    subindex: int
    data: bytes | None = None
    what: str = ""

    def describe(self) -> str:
        """``"0x6060:00 (modes of operation = 3)"``."""
        text = f"0x{self.index:04X}:{self.subindex:02X}"
        return f"{text} ({self.what})" if self.what else text


@dataclass(frozen=True, slots=True)
class SdoOutcome:
    """How a transfer ended: ``ok`` with the value read (``b""`` for a write), or why not."""

    request: SdoRequest
    ok: bool
    value: bytes = b""
    abort_code: int | None = None
    detail: str = ""


def download_frame(req: SdoRequest) -> bytes:
    """The initiate-download request of an expedited write (CiA 301 7.2.4.3.3)."""
    data = req.data or b""
    if not 1 <= len(data) <= 4:
        raise ValueError(f"an expedited SDO write holds 1..4 bytes, got {len(data)}")
    command = REQUEST_DOWNLOAD | EXPEDITED | SIZE_SPECIFIED | ((4 - len(data)) << 2)
    return SDO_STRUCT.pack(command, req.index, req.subindex) + data.ljust(4, b"\x00")


def upload_frame(req: SdoRequest) -> bytes:
    """The initiate-upload request of a read."""
    return SDO_STRUCT.pack(REQUEST_UPLOAD, req.index, req.subindex) + b"\x00" * 4


def abort_frame(index: int, subindex: int, code: int) -> bytes:
    """An abort-transfer request."""
    return SDO_STRUCT.pack(REQUEST_ABORTED, index, subindex) + struct.pack("<L", code)


class SdoChannel:
    """One node's SDO client channel (see the module docstring).

    Parameters
    ----------
    timeout_s
        Reply time-out of each request, on the caller's clock.
    retries
        Times a request that timed out is sent again before the transfer fails.
    """

    def __init__(self, *, timeout_s: float, retries: int) -> None:
        self.timeout_s = timeout_s
        self.retries = retries
        self._req: SdoRequest | None = None
        self._frame = b""
        self._sent_s = 0.0
        self._tries = 0
        self._toggle = 0
        self._size: int | None = None
        self._buf = bytearray()
        #: Counters: requests started, frames re-sent after a time-out, transfers failed.
        self.started = 0
        self.resent = 0
        self.failed = 0

    @property
    def busy(self) -> bool:
        """A transfer is in flight."""
        return self._req is not None

    def start(self, req: SdoRequest, now_s: float) -> bytes:
        """Begin ``req``; the frame payload to send to the server (COB-ID 0x600 + node id)."""
        self._req = req
        self._toggle = 0
        self._size = None
        self._buf = bytearray()
        self._tries = 0
        self.started += 1
        self._frame = upload_frame(req) if req.data is None else download_frame(req)
        self._sent_s = now_s
        return self._frame

    def cancel(self) -> None:
        """Forget the transfer in flight (the node rebooted: it will not answer it)."""
        self._req = None

    def check_timeout(self, now_s: float) -> tuple[bytes | None, SdoOutcome | None]:
        """``(frame to send, outcome)`` once the reply is late: the request again, or an abort and a failure."""
        req = self._req
        if req is None or now_s - self._sent_s < self.timeout_s:
            return None, None
        if self._tries < self.retries:
            self._tries += 1
            self.resent += 1
            self._sent_s = now_s
            return self._frame, None
        return abort_frame(req.index, req.subindex, ABORT_TIMED_OUT), self._fail("no SDO response", None)

    def on_response(self, data: bytes, now_s: float) -> tuple[bytes | None, SdoOutcome | None]:
        """Take one server frame (COB-ID 0x580 + node id): ``(frame to send next, outcome when done)``."""
        req = self._req
        if req is None:
            return None, None  # nothing asked: a late or a foreign answer
        if len(data) != 8:
            return None, None  # not an SDO frame (CiA 301: always 8 bytes); the time-out decides
        command = data[0]
        if command == RESPONSE_ABORTED:
            code = struct.unpack_from("<L", data, 4)[0]
            return None, self._fail(f"aborted with 0x{code:08X}", code)
        if self._size is not None:  # a segmented upload under way
            return self._segment(req, data, now_s)
        index, subindex = struct.unpack_from("<HB", data, 1)
        if (index, subindex) != (req.index, req.subindex):
            return None, None  # an answer about another object: not ours
        if req.data is not None:
            if command & 0xE0 != RESPONSE_DOWNLOAD:
                return self._protocol_error(req, command)
            return None, self._done(b"")
        if command & 0xE0 != RESPONSE_UPLOAD:
            return self._protocol_error(req, command)
        if command & EXPEDITED:
            n = 4 - ((command >> 2) & 0x3) if command & SIZE_SPECIFIED else 4
            return None, self._done(bytes(data[4:4 + n]))
        size = struct.unpack_from("<L", data, 4)[0] if command & SIZE_SPECIFIED else MAX_UPLOAD_BYTES
        if size > MAX_UPLOAD_BYTES:
            return abort_frame(req.index, req.subindex, ABORT_INVALID_COMMAND_SPECIFIER), self._fail(
                f"announces {size} bytes (more than {MAX_UPLOAD_BYTES})", None)
        self._size = size
        return self._next_segment(now_s), None

    def _segment(self, req: SdoRequest, data: bytes, now_s: float) -> tuple[bytes | None, SdoOutcome | None]:
        command = data[0]
        if command & 0xE0 != RESPONSE_SEGMENT_UPLOAD:
            return self._protocol_error(req, command)
        if command & TOGGLE_BIT != self._toggle:
            return abort_frame(req.index, req.subindex, ABORT_TOGGLE_NOT_ALTERNATED), self._fail(
                "toggle bit not alternated", None)
        n = 7 - ((command >> 1) & 0x7)
        self._buf += data[1:1 + n]
        self._toggle ^= TOGGLE_BIT
        if command & NO_MORE_DATA or len(self._buf) >= (self._size or 0):
            value = bytes(self._buf)
            self._size = None
            return None, self._done(value)
        return self._next_segment(now_s), None

    def _next_segment(self, now_s: float) -> bytes:
        self._frame = bytes([REQUEST_SEGMENT_UPLOAD | self._toggle]) + b"\x00" * 7
        self._sent_s = now_s
        self._tries = 0
        return self._frame

    def _protocol_error(self, req: SdoRequest, command: int) -> tuple[bytes, SdoOutcome]:
        return abort_frame(req.index, req.subindex, ABORT_INVALID_COMMAND_SPECIFIER), self._fail(
            f"unexpected response 0x{command:02X}", None)

    def _done(self, value: bytes) -> SdoOutcome:
        assert self._req is not None
        out = SdoOutcome(self._req, True, value)
        self._req = None
        return out

    def _fail(self, detail: str, code: int | None) -> SdoOutcome:
        assert self._req is not None
        out = SdoOutcome(self._req, False, abort_code=code, detail=detail)
        self._req = None
        self._size = None
        self.failed += 1
        return out
