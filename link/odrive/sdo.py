"""CANSimple 0.6 parameter access: RxSdo / TxSdo by endpoint id.

An ODrive 0.6 exposes every property of its object tree as an *endpoint*
with a numeric id; the ids depend on the firmware and the hardware version
and ODrive publishes them per release as ``flat_endpoints.json``. A host
reads an endpoint with RxSdo (opcode 0) and gets TxSdo back with the value in
bytes 4..7; it writes with RxSdo (opcode 1) and the value in bytes 4..; a
function endpoint is called by a write with its arguments as the value
(reference section 1.4; ODrive's ``can_param_access.py`` example).

Shipped tables
--------------
``link/endpoints/*.json`` holds, in ODrive's own ``flat_endpoints.json``
layout, only the endpoints difftrack uses (watchdog enable and timeout, node
id, heartbeat and encoder message rates, ``save_configuration``), for the
firmware and hardware named in each file, with the file's source and licence
written in it. For another drive give the full ``flat_endpoints.json`` of
its firmware and hardware (``[drives] endpoints_path``, ``difftrack drives
--endpoints``): :func:`load_endpoint_table` reads either.

API summary
-----------
:func:`find_table` picks the table that matches a drive's Get_Version;
:func:`read_frame`, :func:`write_frame`, :func:`call_frame` build the RxSdo
frames; :func:`reply_value` types a TxSdo reply; :class:`SdoClient` does a
blocking read / write / read-back over anything that polls and sends frames
(:class:`~link.odrive.pair.DrivePair` and the ``difftrack drives`` monitor): for
tools and the pre-flight before arming, never inside the control loop.

Notes
-----
Firmware 0.6.11 and newer confirm a write with a TxSdo; 0.6.10 does not. A
write is therefore checked by reading the endpoint back, as ODrive's own
``can_restore_config.py`` does.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Final, Protocol

import can

from link.errors import LinkError
from link.odrive.codec import Codec
from link.odrive.protocol import Cmd, Decoded

OPCODE_READ: Final = 0
OPCODE_WRITE: Final = 1

#: ``struct`` codes of the endpoint types that fit the 4-byte value field.
FORMATS: Final[Mapping[str, str]] = MappingProxyType({
    "bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h",
    "uint32": "I", "int32": "i", "float": "f",
})

# The endpoints difftrack reads and writes (names as in ODrive's object tree).
WATCHDOG_ENABLE: Final = "axis0.config.enable_watchdog"
WATCHDOG_TIMEOUT: Final = "axis0.config.watchdog_timeout"
NODE_ID: Final = "axis0.config.can.node_id"
HEARTBEAT_RATE_MS: Final = "axis0.config.can.heartbeat_msg_rate_ms"
ENCODER_RATE_MS: Final = "axis0.config.can.encoder_msg_rate_ms"
SAVE_CONFIGURATION: Final = "save_configuration"


class SdoError(LinkError):
    """An endpoint is unknown, its type unsupported, or the drive did not answer."""


Value = bool | int | float


@dataclass(frozen=True, slots=True)
class Endpoint:
    """One endpoint of a drive's object tree: its path, numeric id and type; a function's
    argument and return value types (in order)."""

    path: str
    endpoint_id: int
    type: str
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()

    @property
    def is_function(self) -> bool:
        """A callable endpoint (``save_configuration`` ...)."""
        return self.type == "function"


@dataclass(frozen=True, slots=True)
class EndpointTable:
    """The endpoint ids of one firmware on one hardware version.

    Attributes
    ----------
    fw_version, hw_version
        ``"0.6.10"``, ``"6.2.0"`` (Get_Version's fields joined by dots).
    endpoints
        Path -> endpoint.
    source
        Where the table came from (a shipped file or the user's path).
    """

    fw_version: str
    hw_version: str
    endpoints: Mapping[str, Endpoint]
    source: str

    def get(self, path: str) -> Endpoint:
        """The endpoint at ``path``.

        Raises
        ------
        SdoError
            The table has no such endpoint.
        """
        ep = self.endpoints.get(path)
        if ep is None:
            raise SdoError(f"endpoint {path!r} is not in the table of firmware {self.fw_version} on "
                           f"hardware {self.hw_version} ({self.source})")
        return ep

    def matches(self, fw_version: str, hw_version: str) -> bool:
        """This table describes that firmware on that hardware."""
        return self.fw_version.partition("-")[0] == fw_version and self.hw_version == hw_version


def load_endpoint_table(path: Path | str) -> EndpointTable:
    """Read a ``flat_endpoints.json`` (ODrive's, or a shipped subset).

    Raises
    ------
    SdoError
        The file cannot be read or is not in that layout (the cause chained).
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        eps = {name: Endpoint(name, int(e["id"]), str(e["type"]), _arg_types(e, "inputs"),
                              _arg_types(e, "outputs"))
               for name, e in data["endpoints"].items() if isinstance(e, Mapping) and "id" in e and "type" in e}
        return EndpointTable(str(data["fw_version"]), str(data["hw_version"]), MappingProxyType(eps),
                             str(path))
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise SdoError(f"cannot read an endpoint table from {path}: {type(exc).__name__}: {exc}") from exc


def _arg_types(entry: Mapping[str, object], key: str) -> tuple[str, ...]:
    """The types of a function endpoint's ``inputs`` or ``outputs`` (none for a property)."""
    args = entry.get(key, ())
    if not isinstance(args, list | tuple):
        raise TypeError(f"{key} is not a list")
    return tuple(str(a["type"]) for a in args)


def shipped_tables() -> tuple[EndpointTable, ...]:
    """Every table in ``link/endpoints/`` (subsets of ODrive's files)."""
    folder = resources.files("link") / "endpoints"
    return tuple(load_endpoint_table(Path(str(f))) for f in sorted(folder.iterdir(), key=lambda f: f.name)
                 if f.name.endswith(".json"))


def version_string(major: int, minor: int, third: int) -> str:
    """``"0.6.10"`` from (0, 6, 10)."""
    return f"{major}.{minor}.{third}"


def find_table(fw_version: str, hw_version: str, *,
               extra: EndpointTable | None = None) -> EndpointTable | None:
    """The table for that firmware on that hardware: ``extra`` first, then the shipped ones."""
    tables: list[EndpointTable] = [] if extra is None else [extra]
    tables.extend(shipped_tables())
    for table in tables:
        if table.matches(fw_version, hw_version):
            return table
    return None


def _format(ep: Endpoint) -> str:
    fmt = FORMATS.get(ep.type)
    if fmt is None:
        raise SdoError(f"endpoint {ep.path!r} has type {ep.type!r}, which does not fit an SDO value "
                       f"(supported: {', '.join(FORMATS)})")
    return fmt


def _rx_sdo(codec: Codec, node_id: int, opcode: int, ep: Endpoint, value_u32: int) -> can.Message:
    return codec.encode(node_id, Cmd.RX_SDO, {"opcode": opcode, "endpoint_id": ep.endpoint_id,
                                              "reserved": 0, "value": value_u32})


def read_frame(codec: Codec, node_id: int, ep: Endpoint) -> can.Message:
    """RxSdo read of ``ep`` (8 bytes, value 0)."""
    _format(ep)
    return _rx_sdo(codec, node_id, OPCODE_READ, ep, 0)


def pack_value(ep: Endpoint, value: Value) -> int:
    """``value`` as the u32 of the value field (little-endian bytes 4..7).

    Raises
    ------
    SdoError
        Not representable in the endpoint's type (range, NaN for an integer).
    """
    fmt = _format(ep)
    try:
        if fmt == "?":
            raw = struct.pack("<?", bool(value))
        elif fmt == "f":
            if not math.isfinite(float(value)):
                raise SdoError(f"{ep.path} = {value!r}: not finite")
            raw = struct.pack("<f", float(value))
        else:
            if isinstance(value, float) and not value.is_integer():
                raise SdoError(f"{ep.path} is {ep.type}, got {value!r}")
            raw = struct.pack("<" + fmt, int(value))
    except (struct.error, OverflowError, ValueError) as exc:
        raise SdoError(f"{ep.path} = {value!r} does not fit {ep.type}: {exc}") from exc
    return int.from_bytes(raw.ljust(4, b"\0"), "little")


def unpack_value(ep: Endpoint, value_u32: int) -> Value:
    """The typed value of a value field (the inverse of :func:`pack_value`)."""
    fmt = _format(ep)
    raw = int(value_u32).to_bytes(4, "little")
    out: Value = struct.unpack_from("<" + fmt, raw)[0]
    return out


def write_frame(codec: Codec, node_id: int, ep: Endpoint, value: Value) -> can.Message:
    """RxSdo write of ``value`` to ``ep``."""
    return _rx_sdo(codec, node_id, OPCODE_WRITE, ep, pack_value(ep, value))


def call_frame(codec: Codec, node_id: int, ep: Endpoint) -> can.Message:
    """RxSdo call of a function endpoint without arguments (``save_configuration``)."""
    if not ep.is_function:
        raise SdoError(f"endpoint {ep.path!r} is not a function")
    return _rx_sdo(codec, node_id, OPCODE_WRITE, ep, 0)


def reply_value(ep: Endpoint, reply: Decoded) -> Value:
    """The value a TxSdo reply carries for ``ep``.

    Raises
    ------
    SdoError
        The reply is not a TxSdo of that endpoint.
    """
    if reply.cmd is not Cmd.TX_SDO or int(reply.values["endpoint_id"]) != ep.endpoint_id:
        raise SdoError(f"not a TxSdo of {ep.path} (endpoint {ep.endpoint_id}): {reply}")
    return unpack_value(ep, int(reply.values["value"]))


class SdoBus(Protocol):
    """What :class:`SdoClient` needs: send a frame, poll the bus, take the SDO replies of a node."""

    @property
    def codec(self) -> Codec:
        """The codec of the drives' profile."""
        ...

    def send_frame(self, msg: can.Message, now_s: float) -> bool:
        """Send one frame (logged like any other); False if the bus refused it."""
        ...

    def poll(self, now_s: float) -> int:
        """Drain what was received, without blocking."""
        ...

    def take_sdo_replies(self, node_id: int) -> list[Decoded]:
        """The TxSdo frames received from ``node_id`` since the last call, oldest first."""
        ...


class SdoClient:
    """Blocking endpoint access through an :class:`SdoBus`, one request at a time.

    Parameters
    ----------
    bus
        A drive client (:class:`~link.odrive.pair.DrivePair`) or the drives tool's monitor.
    table
        The endpoint table of the drives' firmware and hardware.
    timeout_s
        How long one reply may take.
    clock, sleep
        The monotonic clock and the sleep between polls (tests may fake them).
    """

    def __init__(self, bus: SdoBus, table: EndpointTable, *, timeout_s: float = 0.25,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.bus = bus
        self.table = table
        self.timeout_s = timeout_s
        self.clock = clock
        self.sleep = sleep

    def _send(self, msg: can.Message) -> None:
        if not self.bus.send_frame(msg, self.clock()):
            raise SdoError(f"the bus refused the RxSdo frame {msg}")

    def read(self, node_id: int, path: str) -> Value:
        """Read ``path`` on ``node_id``.

        Raises
        ------
        SdoError
            Unknown endpoint, or no TxSdo for it within ``timeout_s``.
        """
        ep = self.table.get(path)
        self.bus.poll(self.clock())
        self.bus.take_sdo_replies(node_id)  # replies to earlier requests are not this one's
        self._send(read_frame(self.bus.codec, node_id, ep))
        deadline = self.clock() + self.timeout_s
        while True:
            self.bus.poll(self.clock())
            for reply in self.bus.take_sdo_replies(node_id):
                if int(reply.values["endpoint_id"]) == ep.endpoint_id:
                    return reply_value(ep, reply)
            if self.clock() > deadline:
                raise SdoError(f"node {node_id}: no TxSdo for {path} (endpoint {ep.endpoint_id}) within "
                               f"{self.timeout_s:g} s")
            self.sleep(0.002)

    def write(self, node_id: int, path: str, value: Value, *, verify: bool = True) -> Value:
        """Write ``value`` to ``path``; with ``verify``, read it back and return what the drive holds.

        Raises
        ------
        SdoError
            Unknown endpoint, a value the type cannot hold, no read-back reply,
            or a read-back that differs from what was written.
        """
        ep = self.table.get(path)
        self._send(write_frame(self.bus.codec, node_id, ep, value))
        if not verify:
            return value
        got = self.read(node_id, path)
        expected = unpack_value(ep, pack_value(ep, value))  # float32 rounding, bool(1) ...
        if got != expected:
            raise SdoError(f"node {node_id}: wrote {path} = {value!r}, read back {got!r}")
        return got

    def call(self, node_id: int, path: str) -> None:
        """Call the function endpoint ``path`` (no arguments, no reply awaited)."""
        self._send(call_frame(self.bus.codec, node_id, self.table.get(path)))
