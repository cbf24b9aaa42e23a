"""The endpoints of an ODrive's object tree the emulator does not model: stored, typed, range-checked.

A 0.6 drive answers every endpoint of its ``flat_endpoints.json`` by RxSdo /
TxSdo (:mod:`link.odrive.sdo`). The few the emulator acts on are modelled
(:mod:`hil_sim.emulator.odrive.endpoint_model`); every other property is a
typed value here, one :class:`EndpointStore` per drive and copy (factory,
saved, live: :mod:`hil_sim.emulator.odrive.endpoints`), which starts at the
type's zero.

How a value travels in the frame's value field (bytes 4..7)
-----------------------------------------------------------
:data:`VALUE_FORMATS` says it per type: little-endian, as wide as the type
(``bool`` and ``uint8`` one byte, ``uint16`` two, ``uint32``, ``int32``,
``float`` and ``endpoint_ref`` four). A 64-bit endpoint (``uint64``,
``int64``) does not fit a classic CAN frame's four value bytes: here its low
32 bits travel (zero- or sign-extended when written); ODrive does not say
what its firmware does with them. A write is refused (the value kept) when
the frame ends before the type's bytes do, or when a ``bool`` is neither 0
nor 1; a float may be any float32, NaN included (ODrive's own
``can_restore_config.py`` writes NaN and reads it back).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

from link.odrive import sdo

__all__ = ["VALUE_FORMATS", "EndpointStore", "pack_outputs", "stored_value_u32", "value_width"]

#: How each endpoint type travels in the value field: ``struct`` code of what travels.
VALUE_FORMATS: Final[Mapping[str, str]] = MappingProxyType({
    "bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h", "uint32": "I", "int32": "i",
    "float": "f", "endpoint_ref": "I", "uint64": "I", "int64": "i",
})

#: Offset of the value field in an RxSdo/TxSdo frame.
VALUE_OFFSET: Final = 4


def value_width(type_name: str) -> int | None:
    """Bytes ``type_name`` takes in the value field; ``None`` for a type that has no value (a function)."""
    fmt = VALUE_FORMATS.get(type_name)
    return None if fmt is None else struct.calcsize("<" + fmt)


def _zero(type_name: str) -> sdo.Value:
    return False if type_name == "bool" else (0.0 if type_name == "float" else 0)


def decode_value(type_name: str, value_u32: int, frame_len: int) -> sdo.Value | None:
    """The value a write carries, or ``None`` when it is refused (cut short, a bool not 0/1)."""
    fmt = VALUE_FORMATS.get(type_name)
    if fmt is None:
        return None
    width = struct.calcsize("<" + fmt)
    if frame_len < VALUE_OFFSET + width:
        return None  # the frame ends inside the value
    raw = int(value_u32).to_bytes(4, "little")[:width]
    if fmt == "?":
        return None if raw[0] > 1 else bool(raw[0])
    out: sdo.Value = struct.unpack("<" + fmt, raw)[0]
    return out


def stored_value_u32(type_name: str, value: sdo.Value) -> int:
    """``value`` as the u32 of the TxSdo value field (64-bit types: their low 32 bits)."""
    fmt = VALUE_FORMATS[type_name]
    if fmt in ("I", "i") and type_name in ("uint64", "int64"):
        value = int(value) & 0xFFFF_FFFF
        fmt = "I"
    if fmt == "f":
        raw = struct.pack("<f", float(value))
    elif fmt == "?":
        raw = struct.pack("<?", bool(value))
    else:
        raw = struct.pack("<" + fmt, int(value))
    return int.from_bytes(raw.ljust(4, b"\0"), "little")


def pack_outputs(types: tuple[str, ...], values: tuple[sdo.Value, ...]) -> int:
    """A function's outputs as the TxSdo value field: packed one after the other, cut at four bytes."""
    raw = b"".join(int(stored_value_u32(t, v)).to_bytes(4, "little")[:value_width(t) or 0]
                   for t, v in zip(types, values, strict=True))
    return int.from_bytes(raw[:4].ljust(4, b"\0"), "little")


class EndpointStore:
    """The typed values of the endpoints a table has and the emulator does not model.

    Parameters
    ----------
    endpoints
        The properties to store (functions are called, never stored).
    """

    __slots__ = ("_types", "values")

    def __init__(self, endpoints: Mapping[int, str]) -> None:
        self._types = dict(endpoints)
        #: Endpoint id -> value (the type's zero at first).
        self.values: dict[int, sdo.Value] = {eid: _zero(t) for eid, t in self._types.items()}

    def __contains__(self, endpoint_id: int) -> bool:
        return endpoint_id in self._types

    def read_u32(self, endpoint_id: int) -> int:
        """The value field of a TxSdo answering a read of ``endpoint_id``."""
        return stored_value_u32(self._types[endpoint_id], self.values[endpoint_id])

    def write(self, endpoint_id: int, value_u32: int, frame_len: int) -> bool:
        """Store what an RxSdo write carries; False (the value kept) when its type refuses it."""
        value = decode_value(self._types[endpoint_id], value_u32, frame_len)
        if value is None:
            return False
        self.values[endpoint_id] = value
        return True

    def copy(self) -> EndpointStore:
        """An independent copy (the saved and the live configuration)."""
        out = EndpointStore.__new__(EndpointStore)
        out._types = self._types
        out.values = dict(self.values)
        return out
