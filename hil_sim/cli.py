"""The ``difftrack`` command line.

``difftrack run`` is the main job: the firmware loop against the emulated
robot (or the exact plant), with a report, a trace, a CAN log and a plot in
the run directory. ``difftrack config`` prints the effective configuration.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

from firmware_model.errors import ParameterError


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="TOML configuration file (default: the shipped defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one key; VALUE is parsed as TOML (repeatable), e.g. "
                        "--set 'controller.poles_full_1=[0.3,0.7]'")


def _default_out_dir() -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / stamp
    out, n = base, 1
    while out.exists():
        n += 1
        out = Path(f"{base}-{n}")
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = argparse.ArgumentParser(prog="difftrack", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run the firmware loop against the emulator or the exact plant")
    run.add_argument("--plant", choices=("realistic", "ideal"), default="realistic",
                     help="realistic: the emulated drives and robot on the bus (default); "
                          "ideal: the exact discrete model (6), no bus")
    run.add_argument("--clock", choices=("wall", "sim"), default="wall",
                     help="wall: real time at period T (default); sim: lockstep simulated time, repeatable")
    run.add_argument("--bus", default="virtual",
                     help="bus spec: virtual (default), udp, socketcan:CHANNEL or INTERFACE:CHANNEL")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="run directory (default: ./runs/<timestamp>/)")
    run.add_argument("--no-progress", action="store_true", help="no live progress line")
    run.add_argument("--no-plot", action="store_true", help="skip plot.png")
    _add_config_args(run)

    cfg = sub.add_parser("config", help="print the effective configuration as TOML")
    _add_config_args(cfg)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``difftrack`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run", *(argv or [])])
    from hil_sim.config import dump_toml, load_config

    try:
        config = load_config(args.config, args.overrides)
    except ParameterError as exc:
        print("difftrack: invalid configuration:", file=sys.stderr)
        for key, msg in exc.violations:
            print(f"  {key}: {msg}", file=sys.stderr)
        return 2
    if args.command == "config":
        sys.stdout.write(dump_toml(config))
        return 0
    if args.command == "run":
        from hil_sim.harness import RunOptions, run_and_report

        options = RunOptions(plant=args.plant, clock=args.clock, bus=args.bus,
                             out_dir=args.out or _default_out_dir(),
                             progress=not args.no_progress, plot=not args.no_plot)
        return run_and_report(config, options)
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
