"""Frames of the CiA 402 family built or recognised without canopen: what another node on the bus sends.

The bench's fault injection imitates nodes that are not ours (a second
master commanding our drives, a second drive answering on one of our node
ids, garbage off our ids) and needs the family's frames for it, as the ODrive
family's come from its codec. These follow the project's PDO mapping
(:mod:`link.cia402.pdo`): RPDO1 carries the controlword (16 bits) and the
target velocity (INTEGER32), little-endian, on 0x200 + node id.
"""

from __future__ import annotations

import struct

import can

from link.cia402 import profile as p
from link.cia402.units import DriveUnits

__all__ = ["is_drive_stream", "node_of", "rpdo1_frame", "rpdo1_setpoint"]

_RPDO1 = struct.Struct("<Hi")
#: What a drive sends without being asked each time: its heartbeat and its synchronous TPDOs.
_STREAMS = frozenset({p.HEARTBEAT_BASE, p.TPDO1_BASE, p.TPDO2_BASE})


def rpdo1_frame(node_id: int, controlword: int, target_velocity: int) -> can.Message:
    """RPDO1 to ``node_id`` in the project's mapping: ``controlword`` and ``target_velocity`` (drive units)."""
    return can.Message(arbitration_id=p.RPDO1_BASE + node_id, is_extended_id=False,
                       data=_RPDO1.pack(controlword & 0xFFFF, target_velocity))


def rpdo1_setpoint(units: DriveUnits, node_id: int, motor_turns_per_s: float) -> can.Message:
    """A second master's setpoint: RPDO1 enabling operation at ``motor_turns_per_s`` (in ``units``)."""
    return rpdo1_frame(node_id, p.CW_ENABLE_OPERATION, units.velocity_of_turns_per_s(motor_turns_per_s))


def is_drive_stream(msg: can.Message) -> bool:
    """A frame a drive sends every heartbeat period or SYNC: what a second drive on its id would send too."""
    return not msg.is_remote_frame and (msg.arbitration_id & 0x780) in _STREAMS


def node_of(arbitration_id: int) -> int:
    """The node id an identifier of the pre-defined connection set belongs to (0: NMT, SYNC, TIME)."""
    return arbitration_id & 0x7F
