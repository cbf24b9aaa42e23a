"""The PDO mapping: the project's layout, the SDO writes that set it, and finding it in a drive's EDS.

The project's layout (:data:`LAYOUTS`, ``[cia402] pdo_mapping = "sdo"``):

========  ===========  =====================================================  ==========================
PDO       COB-ID       mapped objects (bits)                                  transmission
========  ===========  =====================================================  ==========================
RPDO1     0x200 + id   controlword 0x6040 (16), target velocity 0x60FF (32)   255: applied on reception
TPDO1     0x180 + id   statusword 0x6041 (16), modes display 0x6061 (8),      1: on every SYNC
                       error code 0x603F (16)
TPDO2     0x280 + id   position actual 0x6064 (32), velocity actual 0x606C    1: on every SYNC
                       (32)
========  ===========  =====================================================  ==========================

:func:`mapping_writes` is CiA 301's sequence for one PDO (invalidate the
COB-ID, set the transmission type, zero the entry count, write the entries,
set the count, validate the COB-ID); :func:`apply_layout` puts the same layout
into canopen's in-memory :class:`canopen.pdo.PdoMap`, which then decodes
the TPDOs and encodes the RPDO. With ``pdo_mapping = "configured"`` the maps
come from the EDS (:func:`find_objects` checks that they carry what the loop
needs).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

from canopen import RemoteNode
from canopen.pdo import PdoMap, PdoVariable

from link.cia402 import profile as p
from link.cia402.sdo_channel import SdoRequest
from link.errors import LinkError


class MappingError(LinkError, ValueError):
    """The PDO mapping does not carry an object the loop needs."""


@dataclass(frozen=True, slots=True)
class PdoLayout:
    """One PDO of the project's layout."""

    name: str
    comm_index: int
    map_index: int
    cob_base: int
    trans_type: int
    entries: tuple[tuple[int, int, int], ...]  # (index, sub-index, bits)
    rtr_not_allowed: bool = False

    def cob_id(self, node_id: int) -> int:
        """The PDO's COB-ID for ``node_id`` (pre-defined connection set)."""
        return self.cob_base + node_id


RPDO1: Final = PdoLayout("RPDO1", p.RPDO1_COMM, p.RPDO1_MAPPING, p.RPDO1_BASE, 255,
                         ((p.CONTROLWORD, 0, 16), (p.TARGET_VELOCITY, 0, 32)))
TPDO1: Final = PdoLayout("TPDO1", p.TPDO1_COMM, p.TPDO1_MAPPING, p.TPDO1_BASE, 1,
                         ((p.STATUSWORD, 0, 16), (p.MODES_DISPLAY, 0, 8), (p.ERROR_CODE, 0, 16)), True)
TPDO2: Final = PdoLayout("TPDO2", p.TPDO2_COMM, p.TPDO2_MAPPING, p.TPDO2_BASE, 1,
                         ((p.POSITION_ACTUAL, 0, 32), (p.VELOCITY_ACTUAL, 0, 32)), True)
LAYOUTS: Final = (RPDO1, TPDO1, TPDO2)

#: What the loop reads from the TPDOs (required) and may read (optional), and writes in an RPDO.
TPDO_REQUIRED: Final = (p.STATUSWORD, p.POSITION_ACTUAL, p.VELOCITY_ACTUAL)
TPDO_OPTIONAL: Final = (p.ERROR_CODE, p.MODES_DISPLAY)
RPDO_REQUIRED: Final = (p.CONTROLWORD, p.TARGET_VELOCITY)


def _u8(v: int) -> bytes:
    return struct.pack("<B", v)


def _u32(v: int) -> bytes:
    return struct.pack("<L", v)


def mapping_writes(layout: PdoLayout, node_id: int) -> list[SdoRequest]:
    """The SDO writes that give ``node_id``'s PDO this layout (CiA 301 7.5.2.35/36, in order)."""
    cob = layout.cob_id(node_id) | (p.PDO_RTR_NOT_ALLOWED if layout.rtr_not_allowed else 0)
    c, m, n = layout.comm_index, layout.map_index, layout.name
    out = [SdoRequest(c, 1, _u32(cob | p.PDO_NOT_VALID), f"{n} invalid while mapped"),
           SdoRequest(c, 2, _u8(layout.trans_type), f"{n} transmission type {layout.trans_type}"),
           SdoRequest(m, 0, _u8(0), f"{n} no entries")]
    for i, (index, sub, bits) in enumerate(layout.entries, start=1):
        out.append(SdoRequest(m, i, _u32(index << 16 | sub << 8 | bits), f"{n} entry {i}: 0x{index:04X}"))
    out.append(SdoRequest(m, 0, _u8(len(layout.entries)), f"{n} {len(layout.entries)} entries"))
    out.append(SdoRequest(c, 1, _u32(cob), f"{n} valid at COB-ID 0x{layout.cob_id(node_id):03X}"))
    return out


def apply_layout(pdo_map: PdoMap, layout: PdoLayout, node_id: int) -> None:
    """Give canopen's in-memory ``pdo_map`` the layout (what the drive holds once :func:`mapping_writes` ran)."""
    pdo_map.clear()
    for index, sub, bits in layout.entries:
        pdo_map.add_variable(index, sub, bits)
    pdo_map.cob_id = layout.cob_id(node_id)
    pdo_map.trans_type = layout.trans_type
    pdo_map.enabled = True
    pdo_map.rtr_allowed = not layout.rtr_not_allowed


@dataclass(frozen=True, slots=True)
class NodeMaps:
    """Where one node's objects are: the enabled TPDO maps (to decode) and the RPDO carrying the commands."""

    tpdos: tuple[PdoMap, ...]
    rpdo: PdoMap
    controlword: PdoVariable
    target_velocity: PdoVariable


def project_maps(node: RemoteNode) -> NodeMaps:
    """``node``'s canopen maps set to :data:`LAYOUTS` (``pdo_mapping = "sdo"``).

    Raises
    ------
    MappingError
        The node's object dictionary lacks a PDO of the layout or an object it maps.
    """
    od = node.object_dictionary
    lacking = [f"0x{i:04X}" for layout in LAYOUTS for i in (layout.comm_index, layout.map_index,
                                                             *(e[0] for e in layout.entries)) if i not in od]
    if lacking:
        raise MappingError(f"node {node.id}: the object dictionary has no {', '.join(dict.fromkeys(lacking))}")
    rpdo, tpdo1, tpdo2 = node.rpdo[1], node.tpdo[1], node.tpdo[2]
    for pdo_map, layout in zip((rpdo, tpdo1, tpdo2), LAYOUTS, strict=True):
        apply_layout(pdo_map, layout, int(node.id or 0))
    return NodeMaps((tpdo1, tpdo2), rpdo, rpdo[p.CONTROLWORD], rpdo[p.TARGET_VELOCITY])


def configured_maps(node: RemoteNode) -> NodeMaps:
    """``node``'s canopen maps as its EDS describes them (``pdo_mapping = "configured"``).

    Raises
    ------
    MappingError
        An object of :data:`TPDO_REQUIRED` is in no enabled TPDO, or no enabled RPDO carries both
        objects of :data:`RPDO_REQUIRED`.
    """
    node.tpdo.read(from_od=True)  # type: ignore[no-untyped-call]
    node.rpdo.read(from_od=True)  # type: ignore[no-untyped-call]
    tpdos = tuple(m for m in node.tpdo.map.values() if m.enabled) if node.tpdo.map else ()
    mapped = {var.index for m in tpdos for var in m}
    missing = [f"0x{i:04X}" for i in TPDO_REQUIRED if i not in mapped]
    if missing:
        raise MappingError(f"node {node.id}: the EDS maps {', '.join(missing)} in no enabled TPDO")
    rpdos = [m for m in node.rpdo.map.values() if m.enabled] if node.rpdo.map else []
    for m in rpdos:
        indices = {var.index for var in m}
        if all(i in indices for i in RPDO_REQUIRED):
            return NodeMaps(tpdos, m, m[p.CONTROLWORD], m[p.TARGET_VELOCITY])
    raise MappingError(f"node {node.id}: no enabled RPDO in the EDS maps both the controlword (0x6040) and the "
                       "target velocity (0x60FF)")


def find_objects(maps: NodeMaps) -> set[int]:
    """Every object index the TPDOs carry."""
    return {var.index for m in maps.tpdos for var in m}
