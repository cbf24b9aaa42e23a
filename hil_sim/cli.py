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


def _add_gcs_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mavlink", default=None, metavar="URL", nargs="?", const="udpout:127.0.0.1:14550",
                   help="serve a MAVLink ground station: udpout:127.0.0.1:PORT (default port 14550) or "
                        "tcpin:127.0.0.1:PORT. The ground station then arms and picks modes; the run "
                        "goes on until Ctrl-C or --duration")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="end the run after S seconds (default: at the reference's end, or with "
                        "--mavlink at Ctrl-C)")


def _run_options(args: argparse.Namespace, *, plant: str, clock: str, auto: bool) -> object:
    from hil_sim.harness import START_REQUEST, RunOptions

    return RunOptions(plant=plant, clock=clock, bus=args.bus, out_dir=args.out or _default_out_dir(),
                      progress=not args.no_progress, plot=not args.no_plot,
                      operator_script=((0.0, START_REQUEST),) if auto else (),
                      max_duration_s=args.duration,
                      end_at_reference_end=args.mavlink is None and args.duration is None,
                      stop_on_disarm=args.mavlink is None,
                      mavlink=args.mavlink)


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
    parser = argparse.ArgumentParser(
        prog="difftrack",
        description="Discrete-time path tracking for differential-drive robots: the firmware loop against "
                    "an emulated robot on CAN (run), alone on a bus (controller), the emulator alone "
                    "(emulator), benchmarks (bench).")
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
    run.add_argument("--arm-auto", action="store_true",
                     help="with --mavlink: still arm and follow the scenario at once (as without it)")
    _add_gcs_args(run)
    _add_config_args(run)

    emu = sub.add_parser("emulator", help="run the emulated drives and robot alone on a bus, in wall time")
    emu.add_argument("--bus", default="udp", help="bus spec (default udp; see 'run --help')")
    emu.add_argument("--duration", type=float, default=None, metavar="S",
                     help="stop after S seconds (default: until Ctrl-C / SIGTERM)")
    emu.add_argument("--log", type=Path, default=None, metavar="FILE", help="log every frame (candump .log)")
    emu.add_argument("--truth", type=Path, default=None, metavar="FILE", help="write the true pose (CSV)")
    emu.add_argument("--summary", type=Path, default=None, metavar="FILE", help="write counters (JSON)")
    emu.add_argument("--ready", type=Path, default=None, help=argparse.SUPPRESS)
    _add_config_args(emu)

    ctl = sub.add_parser("controller", help="run the firmware loop alone on a bus, as deployed on a robot")
    ctl.add_argument("--bus", default="udp",
                     help="bus spec: socketcan:can0 on a robot; udp (default) against 'difftrack emulator'")
    ctl.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="run directory (default: ./runs/<timestamp>/)")
    ctl.add_argument("--arm-auto", action="store_true",
                     help="arm the drives and follow the scenario at once (else the ground station arms)")
    ctl.add_argument("--no-progress", action="store_true", help="no live progress line")
    ctl.add_argument("--no-plot", action="store_true", help="skip plot.png")
    _add_gcs_args(ctl)
    _add_config_args(ctl)

    cfg = sub.add_parser("config", help="print the effective configuration as TOML")
    _add_config_args(cfg)

    from hil_sim.bench import register

    register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``difftrack`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run", *(argv or [])])
    if args.command == "bench":
        if getattr(args, "bench_run", None) is None:
            parser.parse_args(["bench", "--help"])
        return int(args.bench_run(args))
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
    if args.command == "emulator":
        from hil_sim.emulator_process import run_emulator

        try:
            summary = run_emulator(config, args.bus, duration_s=args.duration, log_path=args.log,
                                   truth_path=args.truth, summary_path=args.summary, ready_path=args.ready)
        except Exception as exc:  # noqa: BLE001 - a bus that cannot be opened, said plainly
            print(f"difftrack emulator: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        print(f"difftrack emulator: done; frames rx {summary['frames_rx']}, tx {summary['frames_tx']}, "
              f"watchdog trips {summary['watchdog_trips']}", file=sys.stderr)
        return 0
    if args.command == "controller":
        from hil_sim.harness import run_and_report

        if not args.arm_auto and args.mavlink is None:
            print("difftrack controller: nothing would arm the robot; give --mavlink (a ground "
                  "station arms it) or --arm-auto (arm at start and follow the scenario)", file=sys.stderr)
            return 2
        return run_and_report(config, _run_options(args, plant="robot", clock="wall",  # type: ignore[arg-type]
                                                   auto=args.arm_auto))
    if args.command == "run":
        from hil_sim.harness import run_and_report

        if args.mavlink is not None and args.clock == "sim":
            print("difftrack run: --mavlink needs --clock wall (a ground station lives in real time)",
                  file=sys.stderr)
            return 2
        return run_and_report(config, _run_options(args, plant=args.plant, clock=args.clock,  # type: ignore[arg-type]
                                                   auto=args.mavlink is None or args.arm_auto))
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
