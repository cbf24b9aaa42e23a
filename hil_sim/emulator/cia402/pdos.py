"""The emulated drive's PDOs: TPDOs built from the mapping on SYNC, RPDOs decoded into the objects,
and the rules CiA 301 puts on changing a mapping.

Everything reads the mapping from the :class:`~hil_sim.emulator.cia402.objects.ObjectStore`
(0x1400.. / 0x1600.. receive, 0x1800.. / 0x1A00.. transmit), so what an SDO
client writes is what the next PDO carries.
"""

from __future__ import annotations

from dataclasses import dataclass

from canopen.sdo.constants import (
    ABORT_APPLICATION_DEVICE_STATE,
    ABORT_INVALID_VALUE,
    ABORT_PDO_CANNOT_MAP,
    ABORT_PDO_LENGTH_EXCEEDED,
)

from hil_sim.emulator.cia402.objects import ObjectStore, Value, as_value
from link.cia402 import profile as p

RPDO_COMM = range(0x1400, 0x1600)
RPDO_MAP = range(0x1600, 0x1800)
TPDO_COMM = range(0x1800, 0x1A00)
TPDO_MAP = range(0x1A00, 0x1C00)
_VALID_TRANS_TYPES = frozenset(range(0, 241)) | {252, 253, 254, 255}


@dataclass(frozen=True, slots=True)
class Pdo:
    """One PDO as the store describes it now."""

    comm_index: int
    map_index: int
    cob_id: int
    valid: bool
    trans_type: int
    entries: tuple[tuple[int, int, int], ...]  # (index, sub, bits)

    @property
    def length_bytes(self) -> int:
        """Bytes the PDO carries."""
        return sum(bits for _, _, bits in self.entries) // 8


def pdo(store: ObjectStore, comm_index: int) -> Pdo:
    """The PDO of ``comm_index`` (receive 0x14xx or transmit 0x18xx)."""
    map_index = comm_index + 0x200
    raw = store.get(comm_index, 1)
    n = store.get(map_index, 0)
    entries = []
    for sub in range(1, n + 1):
        e = store.get(map_index, sub)
        entries.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
    return Pdo(comm_index, map_index, raw & p.PDO_COB_ID_MASK, not raw & p.PDO_NOT_VALID,
               store.get(comm_index, 2), tuple(entries))


def pdos(store: ObjectStore, comm: range) -> list[Pdo]:
    """Every PDO of the store in ``comm`` (:data:`RPDO_COMM` or :data:`TPDO_COMM`)."""
    return [pdo(store, i) for i in store.sorted_indices if i in comm]


def tpdo_payload(store: ObjectStore, one: Pdo) -> bytes:
    """The TPDO's data now: each mapped object's value, in order (byte-aligned objects)."""
    out = bytearray()
    for index, sub, bits in one.entries:
        out += store.read(index, sub)[:bits // 8]
    return bytes(out)


def rpdo_values(store: ObjectStore, one: Pdo, data: bytes) -> list[tuple[int, int, Value]] | None:
    """The RPDO's mapped values decoded; ``None`` when ``data`` is shorter than the mapping (CiA 301:
    such a PDO is not processed)."""
    if len(data) < one.length_bytes:
        return None
    out: list[tuple[int, int, Value]] = []
    at = 0
    for index, sub, bits in one.entries:
        n = bits // 8
        var = store.variable(index, sub)
        out.append((index, sub, as_value(var.decode_raw(bytes(data[at:at + n])))))
        at += n
    return out


def check_pdo_write(store: ObjectStore, index: int, sub: int, value: Value) -> int | None:
    """CiA 301's rules on a PDO parameter write; the abort code, or ``None`` (accepted)."""
    if not isinstance(value, int):
        return None
    if index in RPDO_COMM or index in TPDO_COMM:
        return _check_comm(store, index, sub, value)
    if index in RPDO_MAP or index in TPDO_MAP:
        return _check_mapping(store, index, sub, value)
    return None


def _check_comm(store: ObjectStore, index: int, sub: int, value: int) -> int | None:
    """A communication parameter: a valid PDO's COB-ID is fixed; reserved transmission types are refused."""
    if sub == 1:
        current = store.get(index, 1)
        changing = (value & p.PDO_COB_ID_MASK) != (current & p.PDO_COB_ID_MASK)
        if changing and not current & p.PDO_NOT_VALID and not value & p.PDO_NOT_VALID:
            return ABORT_INVALID_VALUE
    if sub == 2 and value not in _VALID_TRANS_TYPES:
        return ABORT_INVALID_VALUE
    return None


def _check_mapping(store: ObjectStore, index: int, sub: int, value: int) -> int | None:
    """A mapping parameter: fixed while its PDO is valid; entries change only while the count is 0, each a
    mappable object of its full length; the count only over set entries of at most 64 bits in all."""
    if not store.get(index - 0x200, 1) & p.PDO_NOT_VALID:
        return ABORT_APPLICATION_DEVICE_STATE
    if sub == 0:
        entries = [store.get(index, s) if (index, s) in store.vars else 0 for s in range(1, value + 1)]
        if any(e == 0 for e in entries):
            return ABORT_PDO_CANNOT_MAP
        return ABORT_PDO_LENGTH_EXCEEDED if sum(e & 0xFF for e in entries) > 64 else None
    if store.get(index, 0) != 0:
        return ABORT_APPLICATION_DEVICE_STATE
    if value == 0:
        return None
    target = store.vars.get((value >> 16, (value >> 8) & 0xFF))
    bits = value & 0xFF
    if target is None or not target.pdo_mappable or bits != len(target) or bits % 8:
        return ABORT_PDO_CANNOT_MAP
    return None
