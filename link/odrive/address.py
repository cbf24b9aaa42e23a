"""CANSimple 0.6 discovery and addressing: who is on the bus, by serial number (Address, 0x06).

ODrive's 0.6 DBC describes the message: a frame reaches a drive when it
carries the drive's node id or the broadcast id 0x3F; an RTR (or empty)
frame asks it for its node id and serial number, which it answers on its
own id (an unaddressed drive, node id 0x3F, after a random delay); a data
frame with its serial number (0: any) gives it the frame's node id, and a
drive already on that node id with another serial number goes unaddressed.
ODrive's ``can_enumerate.py`` discovers with the RTR on 0x3F and assigns
with a 7-byte frame (node id, serial number). Two drives on one node id
answer twice with two serial numbers: the surest sign of a duplicate.

For tools (``difftrack drives scan``), never the control loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import can

from link.odrive.codec import Codec
from link.odrive.protocol import BROADCAST_NODE_ID, Cmd, Decoded

__all__ = ["SERIAL_BITS", "AddressReply", "assign_frame", "discovery_frame", "duplicates", "reply_of"]

SERIAL_BITS: Final = 48


@dataclass(frozen=True, slots=True)
class AddressReply:
    """A drive's answer: its node id (0x3F: unaddressed) and 48-bit serial number."""

    node_id: int
    serial_number: int

    @property
    def addressed(self) -> bool:
        """The drive has a node id of its own."""
        return self.node_id != BROADCAST_NODE_ID

    @property
    def serial_text(self) -> str:
        """The serial number as ODrive's tools print it (12 hex digits)."""
        return f"{self.serial_number:012X}"


def discovery_frame(codec: Codec) -> can.Message:
    """The RTR on the broadcast id every 0.6 drive answers with its Address."""
    return codec.request(BROADCAST_NODE_ID, Cmd.ADDRESS)


def assign_frame(codec: Codec, serial_number: int, node_id: int) -> can.Message:
    """Give the drive with ``serial_number`` the node id ``node_id`` (on the broadcast id)."""
    return codec.encode(BROADCAST_NODE_ID, Cmd.ADDRESS, {"node_id": node_id, "serial_number": serial_number})


def reply_of(decoded: Decoded) -> AddressReply | None:
    """The answer a decoded Address data frame carries (``None`` for another frame or a request)."""
    if decoded.cmd is not Cmd.ADDRESS or decoded.is_request:
        return None
    return AddressReply(int(decoded.values["node_id"]), int(decoded.values["serial_number"]))


def duplicates(replies: list[AddressReply]) -> dict[int, list[int]]:
    """Node ids more than one serial number answered on, with their serial numbers (ascending)."""
    by_node: dict[int, set[int]] = {}
    for r in replies:
        if r.addressed:
            by_node.setdefault(r.node_id, set()).add(r.serial_number)
    return {n: sorted(s) for n, s in sorted(by_node.items()) if len(s) > 1}
