"""``difftrack drives`` for CiA 402 drives (``[drives] protocol = "cia402"``): scan, status, clear-errors.

The same sub-commands and options as for ODrive drives
(:mod:`link.tools.drives_cli`), on CANopen through :mod:`link.cia402.tools`:

``scan``
    Every CANopen node on the bus, found by its heartbeat or boot-up, an SDO
    probe of every node id and node guarding: its NMT state, its identity
    (0x1018) and, for a 402 device, its state. Exit 1 when no node answers.
``status``
    The configured drives in detail every ``--interval`` s (NMT and 402
    state, mode, error code and register, position, velocity, DC link
    voltage), for ``--duration`` s or until Ctrl-C.
``clear-errors``
    The fault reset by SDO (controlword bit 7's rising edge) to each
    configured drive, and its state after. Exit 1 when one stays in FAULT.

``configure`` is the ODrive family's: the bring-up writes what a CiA 402
drive needs (mode, heartbeat, PDO mapping, RPDO deadline) at every start.
Exit status: 0 done, 1 a drive missing or still faulted, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from link.cia402.tools import NodeInfo
    from link.runtime.runtime_config import RuntimeConfig

__all__ = ["COMMANDS"]


def _bus(args: argparse.Namespace) -> tuple[str, int | None]:
    from link.bus import resolve_bus

    return resolve_bus(args.bus, fallback="udp", bitrate=args.bitrate)


def _roles(config: RuntimeConfig) -> dict[int, str]:
    c = config.cia402
    return {c.node_id_left: "left", c.node_id_right: "right"}


def _print(infos: list[NodeInfo], roles: dict[int, str]) -> None:
    for info in infos:
        role = roles.get(info.node_id)
        print(info.line() + (f"  ({role})" if role else ""))


def cmd_scan(args: argparse.Namespace, config: RuntimeConfig) -> int:
    """``difftrack drives scan`` on CANopen."""
    from link.cia402 import tools

    spec, bitrate = _bus(args)
    found = tools.scan(spec, listen_s=args.listen, bitrate=bitrate, eds_path=config.cia402.eds_path)
    print(f"bus {spec}, CANopen (CiA 402): {len(found)} node(s) in {args.listen:g} s")
    roles = _roles(config)
    _print(found, roles)
    ids = {n.node_id for n in found}
    for node, role in sorted(roles.items()):
        if node not in ids:
            print(f"missing: the {role} drive (node {node}) did not answer")
    return 0 if found else 1


def cmd_status(args: argparse.Namespace, config: RuntimeConfig) -> int:
    """``difftrack drives status`` on CANopen: the configured drives, every ``--interval`` s."""
    from link.cia402 import tools
    from link.cia402.config import Cia402Setup

    spec, bitrate = _bus(args)
    setup = Cia402Setup(config.drives, config.cia402)
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while True:
            started = time.monotonic()
            infos = tools.status(spec, setup, bitrate=bitrate)
            print(f"{time.strftime('%H:%M:%S')}  bus {spec}: CiA 402 drives")
            _print(infos, _roles(config))
            sys.stdout.flush()
            if end is not None and time.monotonic() >= end:
                return 0
            time.sleep(max(0.0, args.interval - (time.monotonic() - started)))
    except KeyboardInterrupt:
        return 0


def cmd_clear_errors(args: argparse.Namespace, config: RuntimeConfig) -> int:
    """``difftrack drives clear-errors`` on CANopen: the fault reset, then each drive's state."""
    from link.cia402 import tools
    from link.cia402.config import Cia402Setup

    spec, bitrate = _bus(args)
    infos = tools.clear_errors(spec, Cia402Setup(config.drives, config.cia402), bitrate=bitrate)
    _print(infos, _roles(config))
    still = [i for i in infos if i.state in (None, "FAULT", "FAULT REACTION ACTIVE") or i.detail]
    for info in still:
        print(f"node {info.node_id}: still {info.state or 'unreachable'} (the cause persists, or no answer)")
    return 1 if still else 0


def cmd_configure(args: argparse.Namespace, config: RuntimeConfig) -> int:
    """``difftrack drives configure``: the ODrive family's; a CiA 402 drive is configured at every bring-up."""
    print("difftrack drives configure: for ODrive drives; CiA 402 drives get what difftrack needs (mode, "
          "heartbeat, PDO mapping, RPDO deadline) from the bring-up at every start (docs/deploy.md)",
          file=sys.stderr)
    return 2


#: Sub-command -> what it does on CANopen.
COMMANDS: dict[str, Callable[[argparse.Namespace, RuntimeConfig], int]] = {
    "scan": cmd_scan, "status": cmd_status, "configure": cmd_configure, "clear-errors": cmd_clear_errors}
