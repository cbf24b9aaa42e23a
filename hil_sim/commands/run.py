"""``difftrack run``: the firmware loop against the emulated robot (or the exact plant), the main job."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from link.runtime.main import (
    add_config_args,
    add_console_args,
    add_gcs_args,
    default_out_dir,
    print_config_error,
    read_durations,
)
from link.runtime.recording.options import RecordingOptions, add_recording_args, recording_options

if TYPE_CHECKING:
    from hil_sim.harness import RunOptions


def build_parser() -> argparse.ArgumentParser:
    """The arguments of ``difftrack run``."""
    run = argparse.ArgumentParser(prog="difftrack run")
    run.add_argument("--plant", choices=("realistic", "ideal"), default="realistic",
                     help="realistic: the emulated drives and robot on the bus (default); "
                          "ideal: the exact discrete model (6), no bus")
    run.add_argument("--clock", choices=("wall", "sim"), default="wall",
                     help="wall: real time at period T (default); sim: lockstep simulated time, repeatable")
    run.add_argument("--bus", default="virtual",
                     help="bus spec: virtual (default), udp, socketcan:CHANNEL or INTERFACE:CHANNEL")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="run directory (default: ./runs/<timestamp>/)")
    add_console_args(run)
    run.add_argument("--no-plot", action="store_true", help="skip plot.png")
    run.add_argument("--arm-auto", action="store_true",
                     help="with --mavlink: still arm and follow the scenario at once (as without it)")
    add_recording_args(run)
    add_gcs_args(run)
    add_config_args(run)
    return run


def run_options(args: argparse.Namespace, recording: RecordingOptions | None = None) -> RunOptions:
    """The harness's options for parsed ``args``: without ``--mavlink`` (or with ``--arm-auto``) it arms at once.

    ``recording``: what :func:`~link.runtime.recording.options.recording_options` made of ``args``
    (default: ``run.mcap`` unless ``--no-mcap``, no live view).
    """
    from hil_sim.harness import START_REQUEST, RunOptions
    from link.runtime.console import console_level

    auto = args.mavlink is None or args.arm_auto
    return RunOptions(plant=args.plant, clock=args.clock, bus=args.bus, out_dir=args.out or default_out_dir(),
                      progress=not (args.no_progress or args.quiet), events=console_level(quiet=args.quiet),
                      plot=not args.no_plot,
                      operator_script=((0.0, START_REQUEST),) if auto else (),
                      max_duration_s=args.duration,
                      end_at_reference_end=args.mavlink is None and args.duration is None,
                      stop_on_disarm=args.mavlink is None,
                      mavlink=args.mavlink,
                      recording=recording if recording is not None else RecordingOptions(mcap=not args.no_mcap))


def main(argv: list[str] | None = None) -> int:
    """``difftrack run``: the run's exit code (README, "Exit codes"); 2 for bad input."""
    from firmware_model.errors import ParameterError
    from hil_sim.harness import run_and_report
    from hil_sim.run_config import load_config
    from link.errors import LinkError

    args = build_parser().parse_args(argv)
    problem = read_durations(args, "duration")
    if problem is not None:
        print(f"difftrack run: {problem}", file=sys.stderr)
        return 2
    try:
        config = load_config(args.config, args.overrides)
    except ParameterError as exc:
        print_config_error(exc)
        return 2
    if args.mavlink is not None and args.clock == "sim":
        print("difftrack run: --mavlink needs --clock wall (a ground station lives in real time)", file=sys.stderr)
        return 2
    if args.live is not None and args.clock == "sim":
        print("difftrack run: --live needs --clock wall (a lockstep run is over before a viewer connects; "
              "open its run.mcap instead)", file=sys.stderr)
        return 2
    try:
        recording = recording_options(args)
    except LinkError as exc:
        print(f"difftrack run: {exc}", file=sys.stderr)
        return 2
    return run_and_report(config, run_options(args, recording))
