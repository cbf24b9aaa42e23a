"""``difftrack drives configure`` (ODrive 0.6, by SDO): the plan, its writes and read-backs, the save.

The door is :func:`link.tools.drives_cli.cmd_configure`; the sub-command's
behaviour is described there. Here: the endpoint table for each drive's
firmware and hardware (asked by Get_Version), the plan (current -> new),
the writes (the node id last) each read back, and ``save_configuration``
followed by a read-back once the drive is back from its reboot.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from link.tools.drives_session import Session, fmt, open_session, version_text

if TYPE_CHECKING:
    from link.odrive.sdo import EndpointTable, SdoClient, Value
    from link.tools.monitor import BusMonitor

__all__ = ["DEFAULT_ENCODER_MS", "configure"]

#: Default encoder message period written by ``configure`` (ODrive's own default).
DEFAULT_ENCODER_MS = 10


def _table(s: Session, node: int, path: Path | None) -> EndpointTable:
    """The endpoint table for ``node``'s firmware and hardware (asked by Get_Version)."""
    from link.odrive import Cmd
    from link.odrive.sdo import SdoError, find_table, load_endpoint_table

    if s.drives.profile != "odrive-0.6":
        raise SdoError("0.5.6 has no SDO over CAN: configure the drive over USB (odrivetool)")
    s.monitor.request_all(Cmd.GET_VERSION, [node], wait_s=0.3)
    fw, hw = version_text(s.monitor, node)
    if fw == "no reply":
        raise SdoError(f"node {node}: no Get_Version reply")
    extra = None
    chosen = path if path is not None else (Path(s.drives.endpoints_path) if s.drives.endpoints_path else None)
    if chosen is not None:
        extra = load_endpoint_table(chosen)
    table = find_table(fw, hw, extra=extra)
    if table is None:
        raise SdoError(f"node {node}: no endpoint table for firmware {fw} on hardware {hw}; give ODrive's "
                       "flat_endpoints.json for it with --endpoints")
    return table


def _plan(args: argparse.Namespace, s: Session) -> dict[str, Value]:
    """Endpoint path -> value to write, from the options and the robot's configuration."""
    from link.odrive import sdo

    plan: dict[str, Value] = {}
    if args.no_watchdog:
        plan[sdo.WATCHDOG_ENABLE] = False
    else:
        timeout = args.watchdog if args.watchdog is not None else s.drives.watchdog_timeout_s
        if timeout is not None:
            plan[sdo.WATCHDOG_TIMEOUT] = float(timeout)
            plan[sdo.WATCHDOG_ENABLE] = True
    period_ms = int(s.config.controller.period_s * 1000)
    plan[sdo.ENCODER_RATE_MS] = (args.encoder_ms if args.encoder_ms is not None
                                 else max(1, min(DEFAULT_ENCODER_MS, period_ms)))
    plan[sdo.HEARTBEAT_RATE_MS] = (args.heartbeat_ms if args.heartbeat_ms is not None
                                   else round(s.drives.heartbeat_period_s * 1000))
    if args.node_id is not None:
        plan[sdo.NODE_ID] = args.node_id
    return plan


def _wait_reboot(m: BusMonitor, node: int, timeout_s: float) -> bool:
    """After save_configuration: the heartbeat stops, then comes back; True once it is back."""
    c = m.client(node)
    period = m.config.heartbeat_period_s
    deadline = time.monotonic() + timeout_s
    silent_since = None
    while time.monotonic() < deadline:
        m.poll(time.monotonic())
        t = None if c is None else c.feedback().heartbeat_time_s
        now = time.monotonic()
        if t is not None and now - t > 2.0 * period:
            silent_since = silent_since or now
        elif silent_since is not None and t is not None and t > silent_since:
            m.listen(0.1)
            return True
        time.sleep(0.01)
        c = m.client(node)
    return False


def configure(args: argparse.Namespace) -> int:
    """``difftrack drives configure``: the plan per node, shown, written, read back, saved if asked."""
    from link.odrive import sdo

    s = open_session(args)
    try:
        nodes = args.node or [s.drives.node_id_left, s.drives.node_id_right]
        if args.node_id is not None and len(nodes) != 1:
            print("difftrack drives configure: --node-id needs exactly one --node", file=sys.stderr)
            return 2
        plan = _plan(args, s)
        s.monitor.listen(0.3)
        ok = True
        for node in nodes:
            ok = _configure_node(args, s, node, plan) and ok
        if args.dry_run:
            print("(dry run: nothing written)")
        return 0 if ok else 1
    except sdo.SdoError as exc:
        print(f"difftrack drives configure: {exc}", file=sys.stderr)
        return 1
    finally:
        s.close()


def _configure_node(args: argparse.Namespace, s: Session, node: int, plan: dict[str, Value]) -> bool:
    """The plan for one drive: shown, then (unless a dry run) written, read back, saved if asked."""
    from link.odrive import sdo

    if s.monitor.client(node) is None:
        print(f"node {node}: no heartbeat heard", file=sys.stderr)
        return False
    table = _table(s, node, args.endpoints)
    client = sdo.SdoClient(s.monitor, table)
    _show_plan(client, table, node, plan)
    if args.dry_run:
        return True
    target = _write_plan(s, client, node, plan)
    return _save_and_check(s, client, table, target, plan) if args.save else True


def _as_written(table: EndpointTable, path: str, value: Value) -> Value:
    """``value`` as the drive stores it (a float32 rounded, an int in its type)."""
    from link.odrive import sdo

    ep = table.get(path)
    return sdo.unpack_value(ep, sdo.pack_value(ep, value))


def _show_plan(client: SdoClient, table: EndpointTable, node: int, plan: dict[str, Value]) -> None:
    """Each endpoint of the plan: its current value and the new one (or ``unchanged``)."""
    current = {path: client.read(node, path) for path in plan}
    print(f"node {node} (endpoints of firmware {table.fw_version} on hardware {table.hw_version}):")
    for path, value in plan.items():
        if current[path] == _as_written(table, path, value):
            print(f"  {path}: {fmt(current[path])} (unchanged)")
        else:
            print(f"  {path}: {fmt(current[path])} -> {fmt(value)}")


def _write_plan(s: Session, client: SdoClient, node: int, plan: dict[str, Value]) -> int:
    """Write and read back every endpoint of the plan, the node id last; the drive's node id after."""
    from link.odrive import sdo

    target = node
    for path in sorted(plan, key=lambda p: p == sdo.NODE_ID):  # the node id last
        if path == sdo.NODE_ID:
            client.write(target, path, plan[path], verify=False)
            target = int(plan[path])
            s.monitor.listen(0.3)
            got = client.read(target, path)
        else:
            got = client.write(target, path, plan[path])
        print(f"  read back {path} = {fmt(got)}")
    return target


def _save_and_check(s: Session, client: SdoClient, table: EndpointTable, target: int,
                    plan: dict[str, Value]) -> bool:
    """save_configuration, wait for the reboot, read the plan back; True if every value was kept."""
    from link.odrive import sdo

    client.call(target, sdo.SAVE_CONFIGURATION)
    print(f"  save_configuration called on node {target}; waiting for it to reboot")
    if not _wait_reboot(s.monitor, target, 10.0):
        print(f"  node {target} did not come back within 10 s", file=sys.stderr)
        return False
    ok = True
    for path, value in plan.items():
        got = client.read(target, path)
        kept = got == _as_written(table, path, value)
        ok = ok and kept
        print(f"  after the reboot {path} = {fmt(got)}{'' if kept else '  NOT KEPT'}")
    return ok
