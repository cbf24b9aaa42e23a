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
    on are listed. Exit 1 when no drive is heard, the left or the right drive
    of ``[drives]`` is missing, or two drives answer on one node id.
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

With ``[drives] protocol = "cia402"``: the same on CANopen nodes (:mod:`link.tools.drives_cia402`).

``python -m link.tools.drives_cli`` is the same without the bench installed.
Exit status: 0 done, 1 a drive missing or a setting not confirmed, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from link.tools.drives_session import DEFAULT_ENCODER_MS, open_session, version_text

if TYPE_CHECKING:
    from link.odrive.address import AddressReply
    from link.tools.monitor import BusMonitor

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


def _ms(period_s: float | None) -> str:
    return "-" if period_s is None else f"{period_s * 1e3:.1f}"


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

    s = open_session(args)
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
        problems = _scan_notes(m, nodes, roles, replies)
        return 0 if nodes and not problems else 1
    finally:
        s.close()


def _scan_row(m: BusMonitor, n: int, role: str, serials: list[str]) -> None:
    """One node's row of ``scan``."""
    from link.odrive import Cmd

    c = m.client(n)
    assert c is not None
    fb = c.feedback()
    fw, hw = version_text(m, n)
    dup = "  TWO DRIVES ON THIS ID" if fb.duplicate_node_time_s is not None or len(serials) > 1 else ""
    print(f"{n:>4}  {role:<6} {_state_name(fb.axis_state):<22} 0x{fb.axis_error:08X}  "
          f"{fw:<12} {hw:<9} {_ms(c.stream_period_s(Cmd.HEARTBEAT)):>12} "
          f"{_ms(c.stream_period_s(Cmd.GET_ENCODER_ESTIMATES)):>10}  {','.join(serials) or '-':<12}{dup}")


def _scan_notes(m: BusMonitor, nodes: list[int], roles: dict[int, str], replies: list[AddressReply]) -> int:
    """What ``scan`` says under the table; how many problems (a drive missing, two drives on one id).

    Drives that answered Address only are listed, not counted: the drives of ``[drives]`` missing are.
    """
    from link.odrive.address import duplicates

    for r in replies:
        if not r.addressed:
            print(f"unaddressed: the drive with serial {r.serial_text} has no node id (node 0x3F)")
        elif r.node_id not in nodes:
            print(f"node {r.node_id}: serial {r.serial_text} answered Address but sent no heartbeat")
    problems = 0
    for n, found in duplicates(replies).items():
        print(f"node {n}: TWO DRIVES ON THIS ID (serials {', '.join(f'{x:012X}' for x in found)})")
        problems += 1
    for n in nodes:
        c = m.client(n)
        if c is not None and c.feedback().duplicate_node_time_s is not None:
            print(f"node {n} answers as two drives (its heartbeats come at more than 1.5x their rate): "
                  "two drives share one node id")
            problems += 1
    for n, role in sorted(roles.items()):
        if n not in nodes:
            print(f"missing: the {role} drive (node {n}) sent no heartbeat")
            problems += 1
    return problems


def cmd_status(args: argparse.Namespace) -> int:
    """``difftrack drives status``."""
    from link.odrive import Cmd

    s = open_session(args)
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


def cmd_configure(args: argparse.Namespace) -> int:
    """``difftrack drives configure`` (:mod:`link.tools.drives_configure`)."""
    from link.tools.drives_configure import run_configure

    return run_configure(args)


def _error_word(m: BusMonitor, node: int) -> int | None:
    c = m.client(node)
    return None if c is None else c.feedback().axis_error


def cmd_clear_errors(args: argparse.Namespace) -> int:
    """``difftrack drives clear-errors``."""
    s = open_session(args)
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
            from link.tools.drives_cia402 import run_family  # no canopen import until it runs
            return run_family(args, config)
        return _COMMANDS[args.drives_command](args)
    except ParameterError as exc:
        print_config_error(exc)
        return 2
    except BusSpecError as exc:
        print(f"difftrack drives: {exc}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    """``python -m link.tools.drives_cli``."""
    parser = argparse.ArgumentParser(prog="difftrack drives", description="The drives on a robot's bus.")
    add_drives_arguments(parser)
    return run_drives(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
