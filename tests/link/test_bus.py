"""Bus layer: spec parsing and opening."""

from __future__ import annotations

import socket
import uuid

import can
import pytest

from link.bus import UDP_DEFAULT_PORT, UDP_GROUP, open_bus, parse_spec
from link.errors import BusSpecError

# The only multicast group the project may use (machine rule).
ALLOWED_GROUP = "ff11:7079:7468:6f6e:6465:6d6f:6d63:6173"


@pytest.mark.parametrize(("spec", "expected"), [
    ("virtual", ("virtual", "difftrack", None)),
    ("virtual:bench-7", ("virtual", "bench-7", None)),
    (" Virtual : x ", ("virtual", "x", None)),
    ("udp", ("udp_multicast", ALLOWED_GROUP, UDP_DEFAULT_PORT)),
    ("udp:47001", ("udp_multicast", ALLOWED_GROUP, 47001)),
    ("socketcan:vcan0", ("socketcan", "vcan0", None)),
    ("pcan:PCAN_USBBUS1", ("pcan", "PCAN_USBBUS1", None)),
    ("slcan:/dev/ttyACM0", ("slcan", "/dev/ttyACM0", None)),
    ("kvaser", ("kvaser", None, None)),
])
def test_parse_spec_accepts_documented_forms(spec, expected):
    assert parse_spec(spec) == expected


def test_udp_group_is_the_interface_local_group_only():
    assert UDP_GROUP == ALLOWED_GROUP


@pytest.mark.parametrize("spec", [
    "", "   ", "virtual:", "udp:", "udp:0", "udp:65536", "udp:port", "udp:-1",
    "udp_multicast", "udp_multicast:ff15:7079:7468:6f6e:6465:6d6f:6d63:6173",
    "udp_multicast:239.74.163.2", "socketcan", "socketcan:", "nosuchbus:1", "vcan0",
])
def test_parse_spec_rejects_bad_spec_with_bus_spec_error(spec):
    with pytest.raises(BusSpecError):
        parse_spec(spec)


def test_bus_spec_error_is_a_value_error():
    with pytest.raises(ValueError):
        open_bus("udp:notaport")


def test_open_virtual_gives_a_python_can_bus_that_sees_its_channel_peer():
    channel = f"virtual:{uuid.uuid4().hex}"
    with open_bus(channel) as a, open_bus(channel) as b:
        assert isinstance(a, can.BusABC)
        a.send(can.Message(arbitration_id=0x02D, data=b"\x01", is_extended_id=False))
        got = b.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 0x02D
        assert a.recv(timeout=0.0) is None  # virtual does not echo to the sender


def test_open_udp_joins_the_allowed_group_on_the_given_port(free_udp_port):
    with open_bus(f"udp:{free_udp_port}") as bus:
        assert isinstance(bus, can.BusABC)
        inner = bus._multicast  # noqa: SLF001 - check the group actually used
        assert (inner.group, inner.port) == (ALLOWED_GROUP, free_udp_port)


def _af_can_available() -> bool:
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    return True


def test_open_socketcan_vcan0_opens_or_skips():
    if not _af_can_available():
        pytest.skip("no SocketCAN here: the kernel refuses AF_CAN sockets (no vcan/can module)")
    try:
        bus = open_bus("socketcan:vcan0")
    except BusSpecError as exc:
        pytest.skip(f"AF_CAN works but vcan0 could not be opened: {exc.__cause__!r}")
    with bus:
        assert isinstance(bus, can.BusABC)


def test_open_socketcan_without_af_can_raises_bus_spec_error_with_cause():
    if _af_can_available():
        pytest.skip("AF_CAN is available here; the failure path cannot be provoked this way")
    with pytest.raises(BusSpecError) as info:
        open_bus("socketcan:vcan0")
    assert info.value.__cause__ is not None


def test_open_known_interface_without_its_driver_raises_bus_spec_error():
    # pcan needs the vendor's PCANBasic library, absent here
    with pytest.raises(BusSpecError) as info:
        open_bus("pcan:PCAN_USBBUS1")
    assert info.value.__cause__ is not None
