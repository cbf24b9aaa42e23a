"""``difftrack controller``: the firmware loop alone on a bus, as deployed on a robot.

What runs here is everything a robot runs and nothing else: the robot's
configuration (:mod:`link.runtime.runtime_config`; no emulator, no fault injection),
the CAN drive port of the family on the bus (``[drives] protocol``:
:func:`~link.runtime.drive_port.open_drive_port`), an optional
MAVLink ground station (:class:`~link.runtime.gcs.GcsBridge`), the wall-clock
scheduler and the :class:`~link.runtime.runner.Runner`. It imports nothing
of the bench and no plotting library; ``difftrack plot RUN_DIR`` draws a run
later, on a laptop. ``--plot`` draws it at once where the bench is installed:
the bench offers the drawing as the ``plot`` entry point of the
:data:`AFTER_RUN_HOOKS` group (``pyproject.toml``), looked up only when asked
for, so this module names no bench module.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, cast

import can

from firmware_model.errors import ParameterError
from link.errors import LinkError
from link.runtime.errors import RunInterrupted
from link.runtime.outcome import EXIT_CODES
from link.runtime.outputs import RunDirError, mark_failed, prepare_run_dir
from link.runtime.recording.options import add_recording_args, open_recorder, recording_options
from link.runtime.report import summary_table
from link.runtime.runner import RunResult

if TYPE_CHECKING:
    from link.runtime.recording.recorder import Recorder

DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"

#: The entry-point group in which an installed package offers what runs after a run (``plot``: ``--plot``).
AFTER_RUN_HOOKS = "difftrack.after_run"


def add_config_args(p: argparse.ArgumentParser) -> None:
    """``--config FILE`` and ``--set SECTION.KEY=VALUE``."""
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="TOML configuration file (default: the shipped defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one key; VALUE is parsed as TOML (repeatable), e.g. "
                        "--set 'controller.poles_full_1=[0.3,0.7]'")


def add_gcs_args(p: argparse.ArgumentParser) -> None:
    """``--mavlink [URL]`` and ``--duration S``."""
    p.add_argument("--mavlink", default=None, metavar="URL", nargs="?", const=DEFAULT_GCS_URL,
                   help="serve a MAVLink ground station: udpout:127.0.0.1:PORT (default port 14550) or "
                        "tcpin:127.0.0.1:PORT. The ground station then arms and picks modes; the run "
                        "goes on until Ctrl-C or --duration")
    # Read as text and checked by read_durations (one line, exit 2): argparse's own error is a usage block.
    p.add_argument("--duration", default=None, metavar="S",
                   help="end the run after S seconds, a number > 0 (default: at the reference's end, or with "
                        "--mavlink at Ctrl-C)")


def add_bus_args(p: argparse.ArgumentParser) -> None:
    """``--bus SPEC`` (default: python-can's own configuration, else udp) and ``--bitrate``."""
    p.add_argument("--bus", default=None,
                   help="bus spec: socketcan:can0 on a robot, INTERFACE:CHANNEL for any python-can interface, "
                        "udp against 'difftrack emulator'. Default: python-can's own configuration "
                        "(~/.canrc, CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE), else udp")
    p.add_argument("--bitrate", type=int, default=None, metavar="BIT/S",
                   help="bit rate for interfaces that set it (slcan, gs_usb, pcan ...); SocketCAN's is set with "
                        "ip link")


def add_console_args(p: argparse.ArgumentParser) -> None:
    """``--no-progress`` and ``--quiet``: what the run prints on stderr while it runs."""
    p.add_argument("--no-progress", action="store_true",
                   help="no live progress line (the event lines are still printed: under systemd, in the journal)")
    p.add_argument("--quiet", action="store_true",
                   help="no live line, and of the event lines only the warnings (a failsafe, an e-stop, a "
                        "refusal, a time-out, a drive or ground station gone silent, the run's end)")


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``difftrack controller``."""
    add_bus_args(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run directory (default: ./runs/<timestamp>/)")
    p.add_argument("--arm-auto", action="store_true",
                   help="arm the drives and follow the scenario at once (else the ground station arms)")
    p.add_argument("--ready-timeout", default=20.0, metavar="S",
                   help="how long to wait for both drives' heartbeats before giving up (default 20 s)")
    add_console_args(p)
    p.add_argument("--plot", action="store_true",
                   help="draw plot.png after the run (needs matplotlib; a robot has no use for it: "
                        "'difftrack plot RUN_DIR' draws it later)")
    p.add_argument("--no-plot", action="store_true", help=argparse.SUPPRESS)  # the default; kept for old scripts
    add_recording_args(p)
    add_gcs_args(p)
    add_config_args(p)


def read_durations(args: argparse.Namespace, *names: str) -> str | None:
    """Turn the duration options ``names`` of ``args`` (``"duration"``, ...) into seconds, in place.

    Each must be a finite number of seconds above zero, or absent (``None``).
    NaN, infinities, zero, negative numbers and text are bad input: the one
    line to print is returned (the caller exits 2 before anything is
    opened or written), else ``None``.
    """
    for name in names:
        value = getattr(args, name)
        if value is None:
            continue
        try:
            seconds = float(value)
        except (TypeError, ValueError):
            seconds = math.nan
        if not (math.isfinite(seconds) and seconds > 0.0):
            option = "--" + name.replace("_", "-")
            return f"{option} must be a number of seconds above 0, got {value!r}"
        setattr(args, name, seconds)
    return None


def default_out_dir() -> Path:
    """``./runs/<timestamp>`` (with a suffix when that exists already)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / stamp
    out, n = base, 1
    while out.exists():
        n += 1
        out = Path(f"{base}-{n}")
    return out


def print_config_error(exc: ParameterError) -> None:
    """Every violation of a configuration, one line each, on stderr."""
    print("difftrack: invalid configuration:", file=sys.stderr)
    for key, msg in exc.violations:
        print(f"  {key}: {msg}", file=sys.stderr)


def run_in_dir(out_dir: Path, go: Callable[[], RunResult], *, command: str = "difftrack",
               after: Callable[[RunResult], None] | None = None,
               user_errors: tuple[type[BaseException], ...] = ()) -> int:
    """Run ``go`` in ``out_dir`` as a command does: a clean directory, one line per failure, the exit code.

    The directory is prepared first (stale outputs of an earlier run
    removed). A failure the user can cause (a bus that cannot be opened, no
    drives on it, a bad configuration, and ``user_errors``) prints one line
    and exits 2; SIGINT/SIGTERM before the loop started exits 4; either way
    the directory is removed if it is empty and this run created it, else
    marked with ``incomplete.json``. Any other exception marks it too and
    propagates (``difftrack`` prints it in one line, or whole with
    ``--debug``). After a run, ``after`` (the bench's plot) runs, the summary
    is printed and the exit code is the run's outcome's.
    """
    try:
        created = prepare_run_dir(out_dir)
    except RunDirError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 2
    expected: tuple[type[BaseException], ...] = (LinkError, OSError, can.CanError, *user_errors)
    try:
        result = go()
    except RunInterrupted as exc:
        mark_failed(out_dir, str(exc), created=created)
        print(f"{command}: {exc}", file=sys.stderr)
        return EXIT_CODES["operator"]
    except ParameterError as exc:
        mark_failed(out_dir, str(exc), created=created)
        print_config_error(exc)
        return 2
    except expected as exc:
        mark_failed(out_dir, describe_error(exc), created=created)
        print(f"{command}: {describe_error(exc)}", file=sys.stderr)
        return 2
    except BaseException as exc:
        mark_failed(out_dir, describe_error(exc), created=created)
        raise
    if after is not None:
        after(result)
    print(summary_table(result.report))
    print(f"  outputs: {result.out_dir}/ ({', '.join(result.report['outputs'])})")
    return result.exit_code


def describe_error(exc: BaseException) -> str:
    """One line for an error: its message, with its type when the message alone says too little."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, (LinkError, ParameterError)) and text:
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def after_run_hook(name: str) -> Callable[[RunResult], None]:
    """The hook ``name`` of the :data:`AFTER_RUN_HOOKS` entry points (``plot``: the bench's drawing of a run).

    Raises
    ------
    LookupError
        With the one line to print, where no installed package offers it or
        what it needs (matplotlib for ``plot``) is not installed.
    """
    from importlib.metadata import entry_points

    found = list(entry_points(group=AFTER_RUN_HOOKS, name=name))
    try:
        if found:
            return cast(Callable[[RunResult], None], found[0].load())
        missing = f"no installed package offers the {name!r} hook"
    except ModuleNotFoundError as exc:  # the bench is there, its extra is not
        missing = f"{exc.name} is not installed"
    raise LookupError(f"--{name} needs the bench ({missing}): pip install 'difftrack[bench]', "
                      f"or draw it later with 'difftrack {name} RUN_DIR'")


def run_controller(args: argparse.Namespace, *, after: Callable[[RunResult], None] | None = None) -> int:
    """Run ``difftrack controller`` with parsed ``args``; the exit code (see :func:`run_in_dir`).

    ``after`` is called with the result before the summary is printed; with
    ``--plot`` and no ``after``, the bench's ``plot`` hook
    (:func:`after_run_hook`), found before anything opens.
    """
    from link.bus import resolve_bus
    from link.runtime.console import Console, console_level
    from link.runtime.drive_port import PortHooks, open_drive_port
    from link.runtime.gcs import GcsBridge
    from link.runtime.mavlink_pose import open_pose_sources
    from link.runtime.operator import START_REQUEST, ScriptedOperator
    from link.runtime.parts import build_loop, load_reference
    from link.runtime.ports import PoseSource
    from link.runtime.runner import Runner, RunnerOptions
    from link.runtime.runtime_config import load_config
    from link.runtime.scheduler import FixedRateScheduler
    from link.runtime.sensors import open_sensors

    problem = read_durations(args, "duration", "ready_timeout")
    if problem is not None:
        print(f"difftrack controller: {problem}", file=sys.stderr)
        return 2
    if not args.arm_auto and args.mavlink is None:
        print("difftrack controller: nothing would arm the robot; give --mavlink (a ground "
              "station arms it) or --arm-auto (arm at start and follow the scenario)", file=sys.stderr)
        return 2
    if args.plot and after is None:
        try:
            after = after_run_hook("plot")
        except LookupError as exc:
            print(f"difftrack controller: {exc}", file=sys.stderr)
            return 2
    try:
        recording = recording_options(args)
    except LinkError as exc:
        print(f"difftrack controller: {exc}", file=sys.stderr)
        return 2
    try:
        config = load_config(args.config, args.overrides)
        loop = build_loop(config, load_reference(config, notify=_say))
    except ParameterError as exc:
        print_config_error(exc)
        return 2
    try:
        bus_spec, bitrate = resolve_bus(args.bus, fallback="udp", bitrate=args.bitrate)
    except LinkError as exc:
        print(f"difftrack controller: {exc}", file=sys.stderr)
        return 2
    out_dir = args.out or default_out_dir()
    console = Console(level=console_level(quiet=args.quiet), live=not (args.no_progress or args.quiet),
                      label="difftrack robot/wall", total_steps=loop.reference.n_steps, estimated=True)

    def go() -> RunResult:
        # The recording first (its live view's address is refused before anything else opens), then the
        # ground station: a bad url or signing key is refused before the drives' bus opens.
        recorder = open_recorder(config, out_dir, recording, wall=True,
                                 context={"command": "controller", "plant": "robot", "clock": "wall", "bus": bus_spec})
        try:
            return run_with(recorder)
        finally:
            if recorder is not None:
                recorder.close()

    def run_with(recorder: Recorder | None) -> RunResult:
        gcs = (GcsBridge.open(config, loop, url=args.mavlink, tlog_path=out_dir / "telemetry.tlog",
                              packet_tap=recorder.mavlink_packet if recorder is not None else None)
               if args.mavlink is not None else None)
        sensors = open_sensors(config)
        if gcs is not None and sensors.gps is not None:
            gcs.endpoint.set_gps(sensors.gps)
        poses: tuple[PoseSource, ...] = ()
        try:
            poses = open_pose_sources(config, gcs)   # with [localisation] on: the ground station's, the companion's
            port = open_drive_port(config, bus_spec, out_dir / "can.log", bitrate=bitrate,
                                   preflight_period_s=config.controller.period_s if config.drives.preflight else None,
                                   notify=lambda line: console.say("PREFLIGHT", line,
                                                                   warning=not line.startswith("ok ")),
                                   hooks=PortHooks(frame_tap=recorder))
        except BaseException:
            sensors.close()
            for part in (*poses, gcs):
                if part is not None:
                    part.close()
            raise
        runner = Runner(config, port, loop=loop, gcs=gcs, console=console,
                        observers=(recorder,) if recorder is not None else (),
                        pose_sources=(*sensors.pose_sources, *poses),
                        yaw_rate_sources=sensors.yaw_rate_sources,
                        scheduler=FixedRateScheduler(config.controller.period_s, config.loop),
                        operator=ScriptedOperator([(0.0, START_REQUEST)] if args.arm_auto else []),
                        options=RunnerOptions(out_dir=out_dir, plant="robot", bus=bus_spec,
                                              progress=not args.no_progress, stop_on_disarm=args.mavlink is None,
                                              ready_timeout_s=args.ready_timeout,
                                              max_duration_s=args.duration,
                                              end_at_reference_end=args.mavlink is None and args.duration is None))
        return runner.run()

    return run_in_dir(out_dir, go, command="difftrack controller", after=after)


def _say(line: str) -> None:
    print(f"difftrack: {line}", file=sys.stderr, flush=True)


#: Libraries whose INFO records are chatter on a terminal (canopen logs every PDO map and NMT command).
QUIET_LOGGERS = ("canopen",)


def setup_logging() -> None:
    """The runtime's messages (waits, warnings) on stderr, one line each; the libraries' from warnings on."""
    logging.basicConfig(level=logging.INFO, format="difftrack: %(message)s", stream=sys.stderr)
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    """``difftrack controller`` (also ``python -m link.runtime.main``): its exit code."""
    parser = argparse.ArgumentParser(prog="difftrack controller",
                                     description="The firmware loop alone on a bus, as deployed on a robot.")
    add_controller_arguments(parser)
    setup_logging()
    return run_controller(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
