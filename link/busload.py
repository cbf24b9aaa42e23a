"""CAN bus load: the frames the drive client counted, at their worst-case length on the wire.

A classic CAN frame of ``n`` data bytes takes, with an 11-bit identifier,
``34 + 8 n`` bits that bit stuffing applies to (start of frame, identifier,
RTR, IDE, r0, DLC, data, CRC), 13 more that it does not (CRC delimiter, ACK
slot and delimiter, end of frame, the 3-bit intermission), and at worst
``floor((34 + 8 n - 1) / 4)`` stuff bits: 135 bits for 8 bytes, 47 + 8 = 55
for a remote (RTR) frame, which carries no data field whatever its DLC
(Tindell and Burns; Davis et al. 2007, "Controller Area Network (CAN)
schedulability analysis: refuted, revisited and revised"). A 29-bit
identifier adds 20 stuffable bits (``54 + 8 n``).

:class:`BusTraffic` counts frames, data bytes and those bits per direction
(the drive client calls it for every frame it sends and every frame it
receives from the bus, its own echoes excluded) and the time span they
cover; :func:`bus_load_section` turns the counts into the report's
``timing.bus_load``: fractions of ``drives.bitrate`` per direction and in
total, with a warning above ``drives.bus_load_warn_fraction``. Emulated
buses (virtual, udp) carry any load; the figures say what a real bus at that
bitrate would have had to carry.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypedDict

import can

from link.drives_config import DrivesConfig


def frame_bits_worst_case(data_bytes: int, *, extended_id: bool = False, remote: bool = False) -> int:
    """Bits a classic CAN data or remote frame takes on the wire with worst-case stuffing.

    Examples: 8 data bytes -> 135; 0 (or a remote frame) -> 55; 8 bytes with a
    29-bit identifier -> 160.
    """
    n = 0 if remote else max(0, min(8, int(data_bytes)))
    stuffable = (54 if extended_id else 34) + 8 * n
    return stuffable + 13 + (stuffable - 1) // 4


#: Worst-case bits by data length, 11-bit and 29-bit identifiers (counted for every frame).
_BITS_STD = tuple(frame_bits_worst_case(n) for n in range(9))
_BITS_EXT = tuple(frame_bits_worst_case(n, extended_id=True) for n in range(9))


class BusTraffic:
    """Frames, data bytes and worst-case wire bits per direction, and the time they span."""

    def __init__(self) -> None:
        self.frames_tx = self.frames_rx = 0
        self.data_bytes_tx = self.data_bytes_rx = 0
        self.wire_bits_tx = self.wire_bits_rx = 0
        self.first_s: float | None = None
        self.last_s: float | None = None

    # sent and received run for every frame: _size and _stamp inline (the same arithmetic).

    def sent(self, msg: can.Message, now_s: float) -> None:
        """Count a frame sent at ``now_s``."""
        n = 0 if msg.is_remote_frame else min(8, len(msg.data))
        self.frames_tx += 1
        self.data_bytes_tx += n
        self.wire_bits_tx += (_BITS_EXT if msg.is_extended_id else _BITS_STD)[n]
        if self.first_s is None:
            self.first_s = now_s
        self.last_s = now_s

    def received(self, msg: can.Message, now_s: float) -> None:
        """Count a frame received at ``now_s`` (not an echo of our own)."""
        n = 0 if msg.is_remote_frame else min(8, len(msg.data))
        self.frames_rx += 1
        self.data_bytes_rx += n
        self.wire_bits_rx += (_BITS_EXT if msg.is_extended_id else _BITS_STD)[n]
        if self.first_s is None:
            self.first_s = now_s
        self.last_s = now_s

    def received_classic(self, frames: int, data_bytes: int, now_s: float) -> None:
        """Count ``frames`` received at ``now_s``, each a classic data frame of ``data_bytes`` with an
        11-bit identifier: what as many :meth:`received` calls count."""
        n = min(8, data_bytes)
        self.frames_rx += frames
        self.data_bytes_rx += frames * n
        self.wire_bits_rx += frames * _BITS_STD[n]
        if self.first_s is None:
            self.first_s = now_s
        self.last_s = now_s

    @property
    def span_s(self) -> float:
        """From the first counted frame to the last (0 before two)."""
        return 0.0 if self.first_s is None or self.last_s is None else self.last_s - self.first_s

    def counters(self) -> dict[str, int | float]:
        """The ``can`` section's traffic keys."""
        return {"data_bytes_tx": self.data_bytes_tx, "data_bytes_rx": self.data_bytes_rx,
                "wire_bits_tx": self.wire_bits_tx, "wire_bits_rx": self.wire_bits_rx,
                "traffic_span_s": self.span_s}


class BusLoadSection(TypedDict):
    """CAN bus load the run generated (:func:`bus_load_section`): the run report's ``timing.bus_load``.

    Fractions of ``bitrate_bps`` over ``span_s`` (first to last frame the
    drive client counted), each frame at its worst-case length (bit stuffing
    included); ``rx`` counts every frame received from the bus (the drives'
    and any other node's), not the bus's echoes of our own.
    """

    bitrate_bps: int
    span_s: float
    frames_tx: int
    frames_rx: int
    bits_tx: int
    bits_rx: int
    tx_fraction: float | None
    rx_fraction: float | None
    total_fraction: float | None
    warn_fraction: float
    warning: str | None


def bus_load_section(can_section: Mapping[str, object] | None, drives: DrivesConfig) -> BusLoadSection | None:
    """The report's ``timing.bus_load`` from a ``can`` section's counters, or ``None`` without them.

    ``None`` also when the section has no traffic keys (a port that does not
    count them). Fractions are ``None`` for a span of zero.
    """
    if can_section is None or "wire_bits_tx" not in can_section:
        return None

    def num(key: str) -> float:
        value = can_section.get(key, 0)
        return float(value) if isinstance(value, (int, float)) else 0.0

    bits_tx, bits_rx, span = int(num("wire_bits_tx")), int(num("wire_bits_rx")), num("traffic_span_s")
    capacity = span * drives.bitrate
    tx = bits_tx / capacity if capacity > 0 else None
    rx = bits_rx / capacity if capacity > 0 else None
    total = (bits_tx + bits_rx) / capacity if capacity > 0 else None
    warning = None
    if total is not None and total > drives.bus_load_warn_fraction:
        warning = (f"the run loaded a {drives.bitrate / 1e6:g} Mbit/s bus to {100 * total:.0f} % "
                   f"(above {100 * drives.bus_load_warn_fraction:g} %): lengthen T or slow the drives' streams")
    return {"bitrate_bps": drives.bitrate, "span_s": span, "frames_tx": int(num("frames_tx")),
            "frames_rx": int(num("frames_rx")), "bits_tx": bits_tx, "bits_rx": bits_rx,
            "tx_fraction": tx, "rx_fraction": rx, "total_fraction": total,
            "warn_fraction": drives.bus_load_warn_fraction, "warning": warning}
