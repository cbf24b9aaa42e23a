"""The emulated drive's SDO server (CiA 301 7.2.4): expedited and segmented transfers, both ways.

:meth:`SdoServer.handle` takes one request frame's payload (COB-ID 0x600 +
node id) and returns the answer's (0x580 + node id), or ``None`` when there is
nothing to answer (an abort from the client). One transfer at a time, as
CiA 301 allows on one channel; a new initiate ends any transfer under way.
Block transfers are refused (abort 0x05040001); a frame that is not 8 bytes
is not an SDO frame and is dropped (counted by the node).
"""

from __future__ import annotations

import struct

from canopen.sdo.constants import (
    ABORT_GENERAL_ERROR,
    ABORT_INVALID_COMMAND_SPECIFIER,
    ABORT_LENGTH_NOT_MATCHED,
    ABORT_TOGGLE_NOT_ALTERNATED,
    EXPEDITED,
    NO_MORE_DATA,
    REQUEST_ABORTED,
    REQUEST_BLOCK_DOWNLOAD,
    REQUEST_BLOCK_UPLOAD,
    REQUEST_DOWNLOAD,
    REQUEST_SEGMENT_DOWNLOAD,
    REQUEST_SEGMENT_UPLOAD,
    REQUEST_UPLOAD,
    RESPONSE_ABORTED,
    RESPONSE_DOWNLOAD,
    RESPONSE_SEGMENT_DOWNLOAD,
    RESPONSE_SEGMENT_UPLOAD,
    RESPONSE_UPLOAD,
    SDO_STRUCT,
    SIZE_SPECIFIED,
    TOGGLE_BIT,
)

from hil_sim.emulator.cia402.objects import ObjectStore, SdoAbort


def abort_response(index: int, sub: int, code: int) -> bytes:
    """An abort-transfer answer."""
    return SDO_STRUCT.pack(RESPONSE_ABORTED, index, sub) + struct.pack("<L", code)


class SdoServer:
    """One drive's SDO server channel over its :class:`ObjectStore` (see the module docstring).

    Attributes
    ----------
    requests, aborts_sent, aborts_received
        Counters.
    """

    def __init__(self, store: ObjectStore) -> None:
        self.store = store
        self._key = (0, 0)
        self._upload: bytes | None = None  # the value being uploaded in segments
        self._download: bytearray | None = None  # the value being downloaded in segments
        self._size: int | None = None
        self._toggle = 0
        self.requests = 0
        self.aborts_sent = 0
        self.aborts_received = 0

    def reset(self) -> None:
        """Forget any transfer (a reboot, a communication reset)."""
        self._upload = self._download = None

    def handle(self, data: bytes) -> bytes | None:
        """Answer one request (see the module docstring)."""
        self.requests += 1
        ccs = data[0] & 0xE0
        try:
            if ccs == REQUEST_ABORTED:
                self.aborts_received += 1
                self.reset()
                return None
            if ccs == REQUEST_UPLOAD:
                return self._initiate_upload(data)
            if ccs == REQUEST_DOWNLOAD:
                return self._initiate_download(data)
            if ccs == REQUEST_SEGMENT_UPLOAD and self._upload is not None:
                return self._upload_segment(data)
            if ccs == REQUEST_SEGMENT_DOWNLOAD and self._download is not None:
                return self._download_segment(data)
            if ccs in (REQUEST_BLOCK_UPLOAD, REQUEST_BLOCK_DOWNLOAD):
                self._key = SDO_STRUCT.unpack_from(data)[1:]  # an initiate names its object
            raise SdoAbort(ABORT_INVALID_COMMAND_SPECIFIER)
        except SdoAbort as exc:
            self.reset()
            self.aborts_sent += 1
            return abort_response(*self._key, exc.code)
        except (ValueError, TypeError, struct.error):
            self.reset()
            self.aborts_sent += 1
            return abort_response(*self._key, ABORT_GENERAL_ERROR)

    def _initiate_upload(self, data: bytes) -> bytes:
        _, index, sub = SDO_STRUCT.unpack_from(data)
        self.reset()
        self._key = (index, sub)
        value = self.store.read(index, sub)
        if 1 <= len(value) <= 4:
            command = RESPONSE_UPLOAD | EXPEDITED | SIZE_SPECIFIED | ((4 - len(value)) << 2)
            return SDO_STRUCT.pack(command, index, sub) + value.ljust(4, b"\x00")
        self._upload = value
        self._toggle = 0
        return SDO_STRUCT.pack(RESPONSE_UPLOAD | SIZE_SPECIFIED, index, sub) + struct.pack("<L", len(value))

    def _upload_segment(self, data: bytes) -> bytes:
        assert self._upload is not None
        if data[0] & TOGGLE_BIT != self._toggle:
            raise SdoAbort(ABORT_TOGGLE_NOT_ALTERNATED)
        chunk, self._upload = self._upload[:7], self._upload[7:]
        command = RESPONSE_SEGMENT_UPLOAD | self._toggle | ((7 - len(chunk)) << 1)
        self._toggle ^= TOGGLE_BIT
        if not self._upload:
            command |= NO_MORE_DATA
            self._upload = None
        return bytes([command]) + chunk.ljust(7, b"\x00")

    def _initiate_download(self, data: bytes) -> bytes:
        command, index, sub = SDO_STRUCT.unpack_from(data)
        self.reset()
        self._key = (index, sub)
        if command & EXPEDITED:
            n = 4 - ((command >> 2) & 0x3) if command & SIZE_SPECIFIED else 4
            self.store.write(index, sub, bytes(data[4:4 + n]))
        else:
            self.store.variable(index, sub)  # a transfer to no object is refused at once
            self._download = bytearray()
            self._size = struct.unpack_from("<L", data, 4)[0] if command & SIZE_SPECIFIED else None
            self._toggle = 0
        return SDO_STRUCT.pack(RESPONSE_DOWNLOAD, index, sub) + b"\x00" * 4

    def _download_segment(self, data: bytes) -> bytes:
        assert self._download is not None
        command = data[0]
        if command & TOGGLE_BIT != self._toggle:
            raise SdoAbort(ABORT_TOGGLE_NOT_ALTERNATED)
        n = 7 - ((command >> 1) & 0x7)
        self._download += data[1:1 + n]
        answer = bytes([RESPONSE_SEGMENT_DOWNLOAD | self._toggle]) + b"\x00" * 7
        self._toggle ^= TOGGLE_BIT
        if command & NO_MORE_DATA:
            value, self._download = bytes(self._download), None
            if self._size is not None and len(value) != self._size:
                raise SdoAbort(ABORT_LENGTH_NOT_MATCHED)
            self.store.write(*self._key, value)
        return answer
