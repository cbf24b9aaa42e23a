"""``difftrack drives``: what is on a robot's bus, and the drive settings difftrack needs.

Sub-commands (every one takes ``--bus``/``--bitrate`` like ``difftrack
controller``, and ``--config``/``--set`` for the robot's ``[drives]``):

``scan``
    Listens, asks every node heard for Get_Version (0.6), and lists each:
    state, error word, firmware and hardware version, heartbeat and encoder
    periods measured. In the 0.6 profile it also asks every drive for its
    Address (discovery on the broadcast id, :mod:`link.odrive.address`):
    when the drives answer, each row gets its serial number, and the drives
    that answered but sent no heartbeat (an unaddressed drive, node id 0x3F,
    or one whose heartbeat is off) and node ids two serial numbers answered
    on are listed. Exit 1 when no drive is heard.
``status``
    A live table (every ``--interval`` s, for ``--duration`` s or until
    Ctrl-C): state, errors, position, velocity, bus voltage and current
    (asked for each time), stream periods measured.
``configure``
    By SDO (0.6): watchdog enable and timeout, encoder and heartbeat message
    rates, node id. The plan (current -> new) is printed first; ``--dry-run``
    stops there. Each write is read back; ``--save`` then calls
    ``save_configuration`` (the drive reboots) and reads back again once it is
    back. Without options it writes what the pre-flight wants: the watchdog on
    at ``[drives] watchdog_timeout_s``, heartbeats every
    ``heartbeat_period_s``, encoder estimates every 10 ms or every control
    period if shorter. Exit 1 if any write is not read back.
``clear-errors``
    Clear_Errors to the drives, then their error word from the next heartbeat.

With ``[drives] protocol = "cia402"`` the same sub-commands work on CANopen
nodes (:mod:`link.tools.drives_cia402`: scan by heartbeat, SDO probe and node
guarding, identity 0x1018, the 402 state; status; clear-errors by fault reset).

``python -m link.tools.drives_cli`` is the same without the bench installed.
Exit status: 0 done, 1 a drive missing or a setting not confirmed, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from link.drives_config import DrivesConfig
    from link.odrive.address import AddressReply
    from link.odrive.sdo import EndpointTable, SdoClient, Value
    from link.runtime.runtime_config import RuntimeConfig
    from link.tools.monitor import BusMonitor

#: Default encoder message period written by ``configure`` (ODrive's own default).
DEFAULT_ENCODER_MS = 10
#: How long ``scan`` waits for Address answers (an unaddressed drive answers after a random delay).
ADDRESS_WAIT_S = 0.3
TWO_PI = 6.283185307179586


def add_drives_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``difftrack drives`` (sub-commands and their options)."""
    from link.runtime.main import add_bus_args, add_config_args

    sub = p.add_subparsers(dest="drives_command", metavar="SUBCOMMAND", required=True)

    def common(sp: argparse.ArgumentParser) -> None:
        add_bus_args(sp)
        add_config_args(sp)

    scan = sub.add_parser("scan", help="list the drives on the bus: state, errors, versions, stream periods")
    scan.add_argument("--listen", type=float, default=1.0, metavar="S", help="listen this long (default 1 s)")
    common(scan)

    status = sub.add_parser("status", help="live table: state, errors, position, velocity, bus V/A, rates")
    status.add_argument("--interval", type=float, default=1.0, metavar="S", help="refresh period (default 1 s)")
    status.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: at Ctrl-C)")
    common(status)

    cfg = sub.add_parser("configure", help="watchdog, message rates, node id by SDO; read back; --save to keep")
    cfg.add_argument("--node", type=int, action="append", default=None, metavar="ID",
                     help="drive to configure (repeatable; default the [drives] left and right node ids)")
    wd = cfg.add_mutually_exclusive_group()
    wd.add_argument("--watchdog", type=float, default=None, metavar="S",
                    help="enable the watchdog with this timeout (default [drives] watchdog_timeout_s)")
    wd.add_argument("--no-watchdog", action="store_true", help="disable the drive's watchdog")
    cfg.add_argument("--encoder-ms", type=int, default=None, metavar="MS",
                     help=f"encoder estimates period (default {DEFAULT_ENCODER_MS} ms, or the control period "
                          "if shorter); 0 stops them")
    cfg.add_argument("--heartbeat-ms", type=int, default=None, metavar="MS",
                     help="heartbeat period (default [drives] heartbeat_period_s)")
    cfg.add_argument("--node-id", type=int, default=None, metavar="NEW", help="give the drive this node id "
                     "(with exactly one --node)")
    cfg.add_argument("--endpoints", type=Path, default=None, metavar="FILE",
                     help="ODrive's flat_endpoints.json for the drives' firmware (default [drives] "
                          "endpoints_path, or the shipped tables)")
    cfg.add_argument("--dry-run", action="store_true", help="print the plan, write nothing")
    cfg.add_argument("--save", action="store_true", help="save_configuration afterwards (the drive reboots)")
    common(cfg)

    clear = sub.add_parser("clear-errors", help="Clear_Errors to the drives; show their error word after")
    clear.add_argument("--node", type=int, action="append", default=None, metavar="ID",
                       help="drive (repeatable; default the [drives] left and right node ids)")
    common(clear)


@dataclass
class _Session:
    """An open bus with a monitor on it, and the robot's configuration."""

    config: RuntimeConfig
    monitor: BusMonitor
    spec: str

    @property
    def drives(self) -> DrivesConfig:
        return self.config.drives

    def close(self) -> None:
        self.monitor.bus.shutdown()


def _open(args: argparse.Namespace) -> _Session:
    from link.bus import open_bus, parse_spec, resolve_bus, rx_clock_for
    from link.runtime.runtime_config import load_config
    from link.tools.monitor import BusMonitor

    config = load_config(args.config, args.overrides)
    spec, bitrate = resolve_bus(args.bus, fallback="udp", bitrate=args.bitrate)
    bus = open_bus(spec, bitrate=bitrate)
    monitor = BusMonitor(bus, config.drives, bus_echoes=parse_spec(spec)[0] == "udp_multicast",
                         rx_clock=rx_clock_for(spec))
    return _Session(config, monitor, spec)


def _fmt(value: object) -> str:
    """An endpoint value as a user reads it (float32 to 6 digits)."""
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


def _ms(period_s: float | None) -> str:
    return "-" if period_s is None else f"{period_s * 1e3:.1f}"


def _version_text(monitor: BusMonitor, node: int) -> tuple[str, str]:
    from link.odrive import Cmd
    from link.odrive.sdo import version_string

    c = monitor.client(node)
    d = None if c is None else c.latest(Cmd.GET_VERSION)
    if d is None:
        return ("n/a (0.5.6)" if monitor.codec.profile == "odrive-0.5.6" else "no reply"), "-"
    v = {k: int(x) for k, x in d.values.items()}
    return (version_string(v["fw_version_major"], v["fw_version_minor"], v["fw_version_revision"]),
            version_string(v["hw_version_major"], v["hw_version_minor"], v["hw_version_variant"]))


def _state_name(state: int) -> str:
    from link.odrive import AxisState

    try:
        return AxisState(state).name
    except ValueError:
        return str(state)


def _discover(m: BusMonitor) -> list[AddressReply]:
    """Address discovery (0.6): the answers of every drive, after the unaddressed ones' random delay."""
    from link.odrive.address import discovery_frame, reply_of

    m.take_addresses()
    m.send_frame(discovery_frame(m.codec), time.monotonic())
    m.listen(ADDRESS_WAIT_S)
    replies = [r for r in (reply_of(d) for d in m.take_addresses()) if r is not None]
    return sorted(set(replies), key=lambda r: (r.node_id, r.serial_number))


def cmd_scan(args: argparse.Namespace) -> int:
    """``difftrack drives scan``."""
    from link.odrive import Cmd

    s = _open(args)
    try:
        m = s.monitor
        m.listen(args.listen)
        nodes = m.heard()
        is_06 = s.drives.profile == "odrive-0.6"
        if is_06 and nodes:
            m.request_all(Cmd.GET_VERSION, nodes, wait_s=0.3)
        replies = _discover(m) if is_06 else []
        serials: dict[int, list[str]] = {}
        for r in replies:
            serials.setdefault(r.node_id, []).append(r.serial_text)
        print(f"bus {s.spec}, profile {s.drives.profile}: {len(nodes)} drive(s) heard in {args.listen:g} s"
              + (f", {len(replies)} answered Address" if is_06 else ""))
        print(f"{'node':>4}  {'role':<6} {'state':<22} {'error':>10}  {'firmware':<12} {'hardware':<9} "
              f"{'heartbeat ms':>12} {'encoder ms':>10}  {'serial':<12}")
        roles = {s.drives.node_id_left: "left", s.drives.node_id_right: "right"}
        for n in nodes:
            _scan_row(m, n, roles.get(n, "-"), serials.get(n, []))
        _scan_notes(nodes, roles, replies)
        return 0 if nodes or replies else 1
    finally:
        s.close()


def _scan_row(m: BusMonitor, n: int, role: str, serials: list[str]) -> None:
    """One node's row of ``scan``."""
    from link.odrive import Cmd

    c = m.client(n)
    assert c is not None
    fb = c.feedback()
    fw, hw = _version_text(m, n)
    dup = "  TWO DRIVES ON THIS ID" if fb.duplicate_node_time_s is not None or len(serials) > 1 else ""
    print(f"{n:>4}  {role:<6} {_state_name(fb.axis_state):<22} 0x{fb.axis_error:08X}  "
          f"{fw:<12} {hw:<9} {_ms(c.stream_period_s(Cmd.HEARTBEAT)):>12} "
          f"{_ms(c.stream_period_s(Cmd.GET_ENCODER_ESTIMATES)):>10}  {','.join(serials) or '-':<12}{dup}")


def _scan_notes(nodes: list[int], roles: dict[int, str], replies: list[AddressReply]) -> None:
    """What ``scan`` says under the table: drives that answered Address only, duplicates, missing drives."""
    from link.odrive.address import duplicates

    for r in replies:
        if not r.addressed:
            print(f"unaddressed: the drive with serial {r.serial_text} has no node id (node 0x3F)")
        elif r.node_id not in nodes:
            print(f"node {r.node_id}: serial {r.serial_text} answered Address but sent no heartbeat")
    for n, found in duplicates(replies).items():
        print(f"node {n}: TWO DRIVES ON THIS ID (serials {', '.join(f'{x:012X}' for x in found)})")
    for n, role in sorted(roles.items()):
        if n not in nodes:
            print(f"missing: the {role} drive (node {n}) sent no heartbeat")


def cmd_status(args: argparse.Namespace) -> int:
    """``difftrack drives status``."""
    from link.odrive import Cmd

    s = _open(args)
    m = s.monitor
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        m.listen(min(args.interval, 0.5))
        while end is None or time.monotonic() < end:
            nodes = m.heard()
            for each in m.nodes.values():
                each.clear_streams()
            m.request_all(Cmd.GET_BUS_VOLTAGE_CURRENT, nodes, wait_s=args.interval)
            print(f"{time.strftime('%H:%M:%S')}  bus {s.spec}: {len(nodes)} drive(s)")
            print(f"{'node':>4}  {'state':<22} {'error':>10} {'pos turns':>11} {'vel turns/s':>11} "
                  f"{'bus V':>7} {'bus A':>7} {'hb ms':>7} {'enc ms':>7}")
            for n in m.heard():
                c = m.client(n)
                assert c is not None
                fb = c.feedback()
                v = "-" if fb.bus_voltage_v is None else f"{fb.bus_voltage_v:.2f}"
                a = "-" if fb.bus_current_a is None else f"{fb.bus_current_a:.2f}"
                # the monitor's clients run at gear 1, sign +1: rad at the "wheel" = motor rad
                pos, vel = fb.wheel_angle_rad / TWO_PI, fb.wheel_speed_radps / TWO_PI
                print(f"{n:>4}  {_state_name(fb.axis_state):<22} 0x{fb.axis_error:08X} {pos:>11.4f} {vel:>11.4f} "
                      f"{v:>7} {a:>7} {_ms(c.stream_period_s(Cmd.HEARTBEAT)):>7} "
                      f"{_ms(c.stream_period_s(Cmd.GET_ENCODER_ESTIMATES)):>7}")
            sys.stdout.flush()
    except KeyboardInterrupt:
        pass
    finally:
        s.close()
    return 0


def _table(s: _Session, node: int, path: Path | None) -> EndpointTable:
    """The endpoint table for ``node``'s firmware and hardware (asked by Get_Version)."""
    from link.odrive import Cmd
    from link.odrive.sdo import SdoError, find_table, load_endpoint_table

    if s.drives.profile != "odrive-0.6":
        raise SdoError("0.5.6 has no SDO over CAN: configure the drive over USB (odrivetool)")
    s.monitor.request_all(Cmd.GET_VERSION, [node], wait_s=0.3)
    fw, hw = _version_text(s.monitor, node)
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


def _plan(args: argparse.Namespace, s: _Session) -> dict[str, Value]:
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


def cmd_configure(args: argparse.Namespace) -> int:
    """``difftrack drives configure``."""
    from link.odrive import sdo

    s = _open(args)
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


def _configure_node(args: argparse.Namespace, s: _Session, node: int, plan: dict[str, Value]) -> bool:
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
            print(f"  {path}: {_fmt(current[path])} (unchanged)")
        else:
            print(f"  {path}: {_fmt(current[path])} -> {_fmt(value)}")


def _write_plan(s: _Session, client: SdoClient, node: int, plan: dict[str, Value]) -> int:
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
        print(f"  read back {path} = {_fmt(got)}")
    return target


def _save_and_check(s: _Session, client: SdoClient, table: EndpointTable, target: int,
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
        print(f"  after the reboot {path} = {_fmt(got)}{'' if kept else '  NOT KEPT'}")
    return ok


def _error_word(m: BusMonitor, node: int) -> int | None:
    c = m.client(node)
    return None if c is None else c.feedback().axis_error


def cmd_clear_errors(args: argparse.Namespace) -> int:
    """``difftrack drives clear-errors``."""
    s = _open(args)
    try:
        m = s.monitor
        nodes = args.node or [s.drives.node_id_left, s.drives.node_id_right]
        m.listen(0.3)
        before = {n: _error_word(m, n) for n in nodes}
        sent_at = time.monotonic()
        for n in nodes:
            m.send_frame(m.codec.clear_errors(n), sent_at)
        m.listen(3.0 * s.drives.heartbeat_period_s + 0.1)
        ok = True
        for n in nodes:
            c = m.client(n)
            fb = None if c is None else c.feedback()
            if fb is None or fb.heartbeat_time_s is None or fb.heartbeat_time_s < sent_at:
                print(f"node {n}: no heartbeat after Clear_Errors")
                ok = False
                continue
            was = before[n]
            print(f"node {n}: error 0x{(was or 0):08X} -> 0x{fb.axis_error:08X}"
                  f"{'' if fb.axis_error == 0 else '  (still set: the cause persists)'}")
            ok = ok and fb.axis_error == 0
        return 0 if ok else 1
    finally:
        s.close()


_COMMANDS = {"scan": cmd_scan, "status": cmd_status, "configure": cmd_configure, "clear-errors": cmd_clear_errors}


def run_drives(args: argparse.Namespace) -> int:
    """Dispatch ``difftrack drives SUBCOMMAND``; bad input (configuration, bus) exits 2."""
    from firmware_model.errors import ParameterError
    from link.errors import BusSpecError
    from link.runtime.main import print_config_error
    from link.runtime.runtime_config import load_config

    try:
        config = load_config(args.config, args.overrides)
        if config.drives.protocol != "odrive":
            return _other_family(args, config)
        return _COMMANDS[args.drives_command](args)
    except ParameterError as exc:
        print_config_error(exc)
        return 2
    except BusSpecError as exc:
        print(f"difftrack drives: {exc}", file=sys.stderr)
        return 2


def _other_family(args: argparse.Namespace, config: RuntimeConfig) -> int:
    """The sub-command for the CiA 402 family (its tools need canopen: said in one line when it is missing)."""
    try:
        import canopen  # noqa: F401 - the family's client, imported here to name the extra if it is missing

        from link.tools.drives_cia402 import COMMANDS
    except ModuleNotFoundError as exc:
        print(f"difftrack drives: [drives] protocol = {config.drives.protocol!r} needs {exc.name}: "
              f"pip install 'difftrack[{config.drives.protocol}]'", file=sys.stderr)
        return 2
    return COMMANDS[args.drives_command](args, config)


def main(argv: list[str] | None = None) -> int:
    """``python -m link.tools.drives_cli``."""
    parser = argparse.ArgumentParser(prog="difftrack drives", description="The drives on a robot's bus.")
    add_drives_arguments(parser)
    return run_drives(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
