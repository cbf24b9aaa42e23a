"""MAVLink 2 framing of outgoing messages without building pymavlink message objects.

The endpoint streams a few messages many times a second from inside the
control cycle. pymavlink's ``xxx_encode(...).pack(mav)`` builds a message
object, a header object and a CRC object per packet (about 5 us each here);
:class:`Framer` packs the same bytes from the message class's own metadata
(``unpacker``, ``orders``, ``array_lengths``, ``crc_extra``), in about a
third of the time. The bytes are identical to pymavlink's, signature
included (``tests/link/test_mavlink_framing.py`` checks every streamed
message, signed and unsigned), so any MAVLink 2 receiver parses them.

The frame (MAVLink 2, ``mavlink.io/en/guide/serialization.html``): STX
0xFD, payload length, incompatibility flags (0x01 when signed),
compatibility flags, sequence, system id, component id, 24-bit message id;
the payload with trailing zero bytes cut (at least one byte stays); the
CRC-16/MCRF4XX of everything after STX plus the message's CRC_EXTRA byte;
when signed, link id, 48-bit timestamp and the first 6 bytes of
SHA-256(key + frame so far).
"""

from __future__ import annotations

import hashlib
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

_mcrf4xx: Callable[[bytes, int], int] | None
try:  # pymavlink 2.4.50 depends on fastcrc; its own CRC class is the fallback
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx  # type: ignore[import-not-found, import-untyped, unused-ignore]
except ImportError:  # pragma: no cover - fastcrc ships with pymavlink
    _mcrf4xx = None

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN_TAIL = struct.Struct("<BQ")  # link id and timestamp; the timestamp's top 2 bytes are cut
_STX = mavlink2.PROTOCOL_MARKER_V2
_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED


def _crc16(data: bytes, crc_extra: int) -> int:
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data + bytes((crc_extra,)), 0xFFFF))
    crc = mavlink2.x25crc(data)  # pragma: no cover
    crc.accumulate(bytes((crc_extra,)))  # pragma: no cover
    return int(crc.crc)  # pragma: no cover


@dataclass(frozen=True, slots=True)
class _Layout:
    """How one message class goes on the wire."""

    msg_id: int
    crc_extra: int
    pack: Callable[..., bytes]
    wire_order: Callable[[Sequence[Any]], Any] | None  # None: arrays, use the slow path
    plan: tuple[tuple[int, int], ...]  # (argument index, array length or 0), in wire order


def _layout(cls: Any) -> _Layout:
    arg_index = {name: i for i, name in enumerate(cls.fieldnames)}
    # A char[n] field is one bytes value in the struct ("35s"); other arrays are n values ("16d").
    plan = tuple((arg_index[name], 0 if cls.fieldtypes[arg_index[name]] == "char" else int(n))
                 for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    simple = all(n == 0 for _, n in plan)
    getter = operator.itemgetter(*(i for i, _ in plan)) if simple and len(plan) > 1 else None
    return _Layout(int(cls.id), int(cls.crc_extra), cls.unpacker.pack, getter, plan)


class Framer:
    """Packs messages of a pymavlink MAVLink 2 dialect as ``mav`` would.

    Parameters
    ----------
    mav
        The endpoint's ``MAVLink`` object: its ``seq``, ``srcSystem``,
        ``srcComponent`` and ``signing`` state are used (and the signing
        timestamp advanced by one per signed packet, as pymavlink does).
        ``seq`` is left to the caller, as with ``msg.pack(mav)``.
    """

    def __init__(self, mav: Any) -> None:
        self._mav = mav
        self._layouts: dict[type, _Layout] = {}

    def frame(self, cls: type, args: Sequence[Any]) -> bytes:
        """The packet of message class ``cls`` (e.g. ``MAVLink_heartbeat_message``) with ``args``.

        ``args`` are the fields in the order of the class's constructor
        (``cls.fieldnames``, as ``mav.xxx_encode`` takes them); an array
        field is one sequence of its full length, a ``char`` array one
        ``bytes`` value.

        Raises
        ------
        struct.error
            A value does not fit its field (as pymavlink's ``pack`` would).
        """
        layout = self._layouts.get(cls)
        if layout is None:
            layout = self._layouts[cls] = _layout(cls)
        if layout.wire_order is not None:
            payload = layout.pack(*layout.wire_order(args))
        elif len(layout.plan) == 1:
            index, n = layout.plan[0]
            payload = layout.pack(*args[index]) if n else layout.pack(args[index])
        else:
            values: list[Any] = []
            for index, n in layout.plan:
                if n:
                    values.extend(args[index])
                else:
                    values.append(args[index])
            payload = layout.pack(*values)
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 cuts trailing zeros, keeps one byte
        mav = self._mav
        signing = mav.signing
        signed = bool(signing.sign_outgoing)
        msg_id = layout.msg_id
        body = _HEADER.pack(_STX, len(payload), _SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
                            mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16) + payload
        frame = body + _CRC.pack(_crc16(body[1:], layout.crc_extra))
        if not signed:
            return frame
        frame += _SIGN_TAIL.pack(signing.link_id, signing.timestamp)[:7]
        frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
        signing.timestamp += 1
        return frame
