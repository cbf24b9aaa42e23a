"""Open a python-can bus from a short spec string.

This is the only place in the project that knows which bus it runs on; the
rest sees a :class:`can.BusABC`.

Spec grammar
------------
``virtual`` / ``virtual:CHANNEL``
    python-can's in-process virtual bus (default channel ``difftrack``). Only
    buses of the same process on the same channel see each other.
``udp`` / ``udp:PORT``
    python-can ``udp_multicast`` on the interface-local IPv6 group
    :data:`UDP_GROUP` (never any other group), for separate processes on one
    host; default port :data:`UDP_DEFAULT_PORT`. The kernel loops every frame
    back to its sender as well, so a node on this bus also receives its own
    frames (users must ignore them; :mod:`link.drives` does).
``socketcan:CHANNEL``
    Linux SocketCAN (``vcan0``, ``can0``); the bit rate is set with ``ip link``.
``INTERFACE:CHANNEL`` / ``INTERFACE``
    Any other python-can interface (``pcan:PCAN_USBBUS1``, ``slcan:/dev/ttyACM0``...).
    ``udp_multicast`` is refused here: use ``udp`` so the group stays fixed.

python-can's own configuration (``~/.canrc``, ``CAN_*`` environment
variables) still supplies extra settings such as the bit rate; the interface
and channel always come from the spec.
"""

from __future__ import annotations

from typing import Final

import can

from link.errors import BusSpecError

UDP_GROUP: Final = "ff11:7079:7468:6f6e:6465:6d6f:6d63:6173"
UDP_DEFAULT_PORT: Final = 43113
VIRTUAL_DEFAULT_CHANNEL: Final = "difftrack"
DEFAULT_SPEC: Final = "virtual"


def parse_spec(spec: str) -> tuple[str, str | None, int | None]:
    """Split a bus spec into ``(interface, channel, port)``.

    ``port`` is set for ``udp`` only; ``channel`` may be ``None`` for a bare
    third-party interface name.

    Raises
    ------
    BusSpecError
        Empty or malformed spec, unknown interface, bad port.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise BusSpecError(f"empty bus spec {spec!r} (try 'virtual', 'udp', 'socketcan:vcan0')")
    text = spec.strip()
    name, sep, arg = text.partition(":")
    name = name.strip().lower()
    arg = arg.strip()
    if sep and not arg:
        raise BusSpecError(f"bus spec {spec!r}: nothing after ':'")
    if name == "virtual":
        return "virtual", arg or VIRTUAL_DEFAULT_CHANNEL, None
    if name == "udp":
        if not arg:
            return "udp_multicast", UDP_GROUP, UDP_DEFAULT_PORT
        if not arg.isdigit() or not 1 <= int(arg) <= 65535:
            raise BusSpecError(f"bus spec {spec!r}: udp port must be an integer in 1..65535")
        return "udp_multicast", UDP_GROUP, int(arg)
    if name == "udp_multicast":
        raise BusSpecError(f"bus spec {spec!r}: use 'udp' or 'udp:PORT' (the multicast group "
                           f"is fixed to {UDP_GROUP})")
    if name == "socketcan" and not arg:
        raise BusSpecError(f"bus spec {spec!r}: socketcan needs a channel, e.g. socketcan:vcan0")
    if name not in can.VALID_INTERFACES:
        raise BusSpecError(f"bus spec {spec!r}: unknown interface {name!r} (python-can knows "
                           f"{', '.join(sorted(can.VALID_INTERFACES))}; or 'udp')")
    return name, arg or None, None


def open_bus(spec: str = DEFAULT_SPEC) -> can.BusABC:
    """Open the bus described by ``spec`` (see the module docstring).

    The caller owns the bus: call ``shutdown()`` (or use it as a context
    manager) when done.

    Raises
    ------
    BusSpecError
        Bad spec, or the interface could not be opened (the python-can or OS
        error is chained as ``__cause__``).
    """
    interface, channel, port = parse_spec(spec)
    try:
        if interface == "udp_multicast":
            return can.Bus(interface="udp_multicast", channel=channel, port=port,
                           receive_own_messages=False)
        if interface == "virtual":
            return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        if channel is None:
            return can.Bus(interface=interface)
        return can.Bus(interface=interface, channel=channel)
    except (can.CanError, OSError, ImportError, ValueError, TypeError) as exc:
        raise BusSpecError(f"could not open bus {spec!r}: {type(exc).__name__}: {exc}") from exc
