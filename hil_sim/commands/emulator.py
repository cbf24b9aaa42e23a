"""``difftrack emulator``: the emulated drives and robot alone on a bus, in wall time."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from link.drives_config import PROTOCOLS
from link.runtime.main import add_config_args, describe_error, print_config_error


def build_parser() -> argparse.ArgumentParser:
    """The arguments of ``difftrack emulator``."""
    emu = argparse.ArgumentParser(prog="difftrack emulator")
    emu.add_argument("--bus", default="udp", help="bus spec (default udp; see 'run --help')")
    emu.add_argument("--drives", choices=PROTOCOLS, default=None,
                     help="the drive family to emulate: odrive (CANSimple) or cia402 (CiA 402 over CANopen); "
                          "the same as --set drives.protocol=... (default: the configuration's, odrive)")
    emu.add_argument("--duration", type=float, default=None, metavar="S",
                     help="stop after S seconds (default: until Ctrl-C / SIGTERM)")
    emu.add_argument("--log", type=Path, default=None, metavar="FILE", help="log every frame (candump .log)")
    emu.add_argument("--truth", type=Path, default=None, metavar="FILE", help="write the true pose (CSV)")
    emu.add_argument("--summary", type=Path, default=None, metavar="FILE", help="write counters (JSON)")
    emu.add_argument("--ready", type=Path, default=None, help=argparse.SUPPRESS)
    emu.add_argument("--exit-with-parent", action="store_true", help=argparse.SUPPRESS)
    add_config_args(emu)
    return emu


def main(argv: list[str] | None = None) -> int:
    """``difftrack emulator``: 0 once stopped; 2 for a bad configuration or a bus that cannot be opened."""
    from firmware_model.errors import ParameterError
    from hil_sim.emulator_process import run_emulator
    from hil_sim.run_config import load_config

    args = build_parser().parse_args(argv)
    overrides = [*args.overrides, *([f"drives.protocol={args.drives}"] if args.drives else [])]
    try:
        config = load_config(args.config, overrides)
    except ParameterError as exc:
        print_config_error(exc)
        return 2
    try:
        summary = run_emulator(config, args.bus, duration_s=args.duration, log_path=args.log,
                               truth_path=args.truth, summary_path=args.summary, ready_path=args.ready,
                               exit_with_parent=args.exit_with_parent,
                               on_ready=lambda text: print(f"difftrack emulator: {text}", file=sys.stderr,
                                                           flush=True))
    except Exception as exc:  # noqa: BLE001 - a bus that cannot be opened, said plainly
        print(f"difftrack emulator: {describe_error(exc)}", file=sys.stderr)
        return 2
    print(f"difftrack emulator: done; frames rx {summary['frames_rx']}, tx {summary['frames_tx']}, "
          f"watchdog trips {summary['watchdog_trips']}", file=sys.stderr)
    return 0
