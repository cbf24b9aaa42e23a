"""The drive tools for CiA 402 drives: scan, status, clear-errors (``difftrack drives ...``).

Tools run in wall time with no loop, so they use canopen as its users do:
a :class:`canopen.Network` connected on the bus (its Notifier thread reads
it), canopen's blocking SDO client, its NMT master and its node scanner.
Each function opens the bus from a spec (:func:`link.bus.open_bus`) and
closes it before it returns.

- :func:`scan`: every CANopen node on the bus, found by its heartbeat or
  boot-up, by an SDO probe of 0x1000 on every id (canopen's
  ``NodeScanner.search``), and by node guarding; for each, its NMT state,
  identity (0x1018) and, for a CiA 402 device, its 402 state.
- :func:`status`: the configured drives in detail (NMT and 402 state, mode,
  error code, error register, position, velocity, DC link voltage).
- :func:`clear_errors`: the fault reset (controlword 0x0000 then 0x0080, bit
  7's rising edge, by SDO) on each configured drive, and the state after.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from link.bus import open_bus
from link.cia402 import profile as p
from link.cia402.config import Cia402Setup, default_eds

#: Errors of one SDO read or write that a tool reports instead of raising.
SDO_ERRORS = (SdoAbortedError, SdoCommunicationError, can.CanError, struct.error, ValueError, KeyError)


@dataclass(frozen=True, slots=True)
class NodeInfo:
    """One node as :func:`scan` and :func:`status` found it (``None``: not read)."""

    node_id: int
    nmt_state: str | None = None
    device_type: int | None = None
    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None
    serial: int | None = None
    state: str | None = None
    statusword: int | None = None
    mode: int | None = None
    error_code: int | None = None
    error_register: int | None = None
    position: int | None = None
    velocity: int | None = None
    dc_link_v: float | None = None
    detail: str = ""

    @property
    def is_402(self) -> bool:
        """The device type names profile 402."""
        return self.device_type is not None and self.device_type & 0xFFFF == 0x0192

    def line(self) -> str:
        """One line for a terminal."""
        ident = ("" if self.vendor_id is None else
                 f" vendor 0x{self.vendor_id:08X} product 0x{self.product_code or 0:08X} "
                 f"rev 0x{self.revision or 0:08X} serial {self.serial}")
        state = "" if self.state is None else f" 402 {self.state} (statusword 0x{self.statusword or 0:04X})"
        err = "" if not self.error_code else f" error 0x{self.error_code:04X}"
        live = [f"{name} {value}" for name, value in (("mode", self.mode), ("error register", self.error_register),
                                                      ("position", self.position), ("velocity", self.velocity))
                if value is not None]
        if self.dc_link_v is not None:
            live.append(f"DC link {self.dc_link_v:.2f} V")
        extra = f" | {', '.join(live)}" if live else ""
        return f"node {self.node_id:3d}: NMT {self.nmt_state or '?'}{ident}{state}{err}{extra}{self.detail}"


def _read(node: canopen.RemoteNode, index: int, sub: int = 0) -> int | None:
    try:
        data = node.sdo.upload(index, sub)
    except SDO_ERRORS:
        return None
    return int.from_bytes(data[:4], "little") if data else None


def _signed(value: int | None, bits: int) -> int | None:
    if value is None:
        return None
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def _guard(network: canopen.Network, node_id: int, timeout_s: float) -> str | None:
    """Node guarding: an RTR on 0x700 + id; the state it answers with, or ``None``."""
    node = network.nodes.get(node_id)
    if not isinstance(node, canopen.RemoteNode):
        return None
    node.nmt._state_received = None  # noqa: SLF001 - canopen's own flag of "a state arrived"
    network.send_message(p.HEARTBEAT_BASE + node_id, b"", remote=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if node.nmt._state_received is not None:  # noqa: SLF001
            return p.nmt_state_name(int(node.nmt._state_received))  # noqa: SLF001
        time.sleep(0.005)
    return None


def _info(network: canopen.Network, node: canopen.RemoteNode, *, guard_s: float) -> NodeInfo:
    nmt = p.nmt_state_name(int(node.nmt._state_received)) if node.nmt._state_received is not None else None  # noqa: SLF001
    if nmt is None:
        nmt = _guard(network, int(node.id or 0), guard_s)
    dt = _read(node, p.DEVICE_TYPE)
    vendor, product, revision, serial = (_read(node, p.IDENTITY, s) for s in (1, 2, 3, 4))
    sw = _read(node, p.STATUSWORD) if dt is not None and dt & 0xFFFF == 0x0192 else None
    state = p.state_of(sw) if sw is not None else None
    return NodeInfo(int(node.id or 0), nmt, dt, vendor, product, revision, serial,
                    state=None if state is None else state.value, statusword=sw)


def _open(bus_spec: str, bitrate: int | None) -> canopen.Network:
    network = canopen.Network(open_bus(bus_spec, bitrate=bitrate))
    network.connect()
    return network


def scan(bus_spec: str, *, listen_s: float = 1.0, probe: bool = True, bitrate: int | None = None,
         guard_s: float = 0.2, eds_path: str = "") -> list[NodeInfo]:
    """Every node on the bus (see the module docstring), sorted by id."""
    network = _open(bus_spec, bitrate)
    try:
        network.scanner.reset()  # type: ignore[no-untyped-call]
        if probe:
            network.scanner.search()
        time.sleep(listen_s)
        found = sorted(network.scanner.nodes)
        out = []
        for node_id in found:
            node = network.add_node(canopen.RemoteNode(node_id, canopen.import_od(eds_path or default_eds(),
                                                                                    node_id)))
            out.append(_info(network, node, guard_s=guard_s))
        return out
    finally:
        network.disconnect()


def _status_one(network: canopen.Network, node: canopen.RemoteNode, guard_s: float) -> NodeInfo:
    base = _info(network, node, guard_s=guard_s)
    mv = _read(node, p.DC_LINK_VOLTAGE)
    return NodeInfo(base.node_id, base.nmt_state, base.device_type, base.vendor_id, base.product_code, base.revision,
                    base.serial, base.state, base.statusword, mode=_signed(_read(node, p.MODES_DISPLAY), 8),
                    error_code=_read(node, p.ERROR_CODE), error_register=_read(node, p.ERROR_REGISTER),
                    position=_signed(_read(node, p.POSITION_ACTUAL), 32),
                    velocity=_signed(_read(node, p.VELOCITY_ACTUAL), 32),
                    dc_link_v=None if mv is None else mv / 1000.0)


def _configured(network: canopen.Network, cfg: Cia402Setup, listen_s: float) -> list[canopen.RemoteNode]:
    eds = cfg.eds
    nodes = [network.add_node(canopen.RemoteNode(nid, canopen.import_od(eds, nid))) for nid in cfg.node_ids]
    time.sleep(listen_s)  # a heartbeat period or so: their NMT state from the heartbeat
    return nodes


def status(bus_spec: str, cfg: Cia402Setup, *, listen_s: float | None = None, bitrate: int | None = None,
           guard_s: float = 0.2) -> list[NodeInfo]:
    """The configured (left, right) drives in detail (see the module docstring)."""
    network = _open(bus_spec, bitrate)
    try:
        nodes = _configured(network, cfg, 1.5 * cfg.drives.heartbeat_period_s if listen_s is None else listen_s)
        return [_status_one(network, n, guard_s) for n in nodes]
    finally:
        network.disconnect()


def clear_errors(bus_spec: str, cfg: Cia402Setup, *, bitrate: int | None = None,
                 settle_s: float = 0.05) -> list[NodeInfo]:
    """Fault reset on each configured drive (see the module docstring); each drive as it is after."""
    network = _open(bus_spec, bitrate)
    try:
        nodes = _configured(network, cfg, 0.0)
        out = []
        for node in nodes:
            detail = ""
            try:
                for cw in (p.CW_DISABLE_VOLTAGE, p.CW_FAULT_RESET, p.CW_DISABLE_VOLTAGE):
                    node.sdo.download(p.CONTROLWORD, 0, struct.pack("<H", cw))
                    time.sleep(settle_s)
            except SDO_ERRORS as exc:
                detail = f" (fault reset failed: {exc})"
            out.append(replace(_status_one(network, node, 0.2), detail=detail))
        return out
    finally:
        network.disconnect()


def lines(infos: Iterable[NodeInfo]) -> list[str]:
    """One line per node (what ``difftrack drives scan/status/clear-errors`` prints)."""
    return [i.line() for i in infos]
