"""The HIL harness: the robot's own runner against a bench plant, in simulated or wall time.

One run: build the bench's plant (:mod:`hil_sim.plants`: the exact model,
the emulator in this process, or the emulator in another process; fault
injection wraps its bus), the firmware loop and a scheduler, and hand them to
:class:`link.runtime.runner.Runner`, the code ``difftrack controller`` runs on
a robot. The clock is lockstep simulated time (``--clock sim``: no sleeping,
bit-for-bit repeatable) or the monotonic clock with absolute deadlines
(``--clock wall``). By default the operator's "arm, AUTO" arrives at cycle 0
and the run ends one cycle after the reference's last step. Outputs in the
run directory: ``report.json``, ``trace.csv``, ``can.log`` (bus runs),
``plot.png`` and, when ``RunOptions.recording`` asks (``difftrack run``
does), ``run.mcap`` (:mod:`link.runtime.recording`, an observer and the
logs' taps; ``--live`` serves it live). The plant's truth (where the robot really was) reaches the
trace and the report through the runner's observer hook
(:class:`hil_sim.truth.TruthRecorder`), never through the runner itself.

Every part can be handed in instead (``port``, ``scheduler``, ``loop``,
``operator``, ``gcs``): the fault campaign passes its witnessed plant, its
scheduler with injected overruns, its reactive operator and a ground station
on a simulated link.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from firmware_model.loop import FirmwareLoop
from firmware_model.reference import Pose
from firmware_model.supervisor_io import OperatorRequests
from hil_sim.calibration_observer import CalibrationCheck
from hil_sim.errors import SimError
from hil_sim.plants import EmulatedPlant, IdealPlant, ProcessEmulatedPlant
from hil_sim.pose_link import emulated_pose_sources
from hil_sim.run_config import RunConfig
from hil_sim.sensors import emulated_sensors
from hil_sim.study_figures import CommandFigures, GeometryError
from hil_sim.truth import TruthRecorder, TruthSource
from link.bus import parse_spec
from link.canlog import FrameTap
from link.runtime.console import ConsoleLevel
from link.runtime.gcs import GcsBridge
from link.runtime.main import run_in_dir
from link.runtime.observer import CycleObserver
from link.runtime.operator import START_REQUEST, Operator, ScriptedOperator
from link.runtime.parts import build_loop, load_reference, start_pose
from link.runtime.ports import DriveIO
from link.runtime.recording.options import NO_RECORDING, RecordingOptions, open_recorder
from link.runtime.report import write_report
from link.runtime.runner import Runner, RunnerOptions, RunResult
from link.runtime.scheduler import FixedRateScheduler, LockstepScheduler, Scheduler
from link.runtime.sensors import Sensors, open_sensors

if TYPE_CHECKING:
    from link.runtime.recording.recorder import Recorder

__all__ = ["START_REQUEST", "RunOptions", "RunResult", "load_reference", "make_plant", "run", "run_and_report"]


@dataclass(frozen=True, slots=True)
class RunOptions:
    """How to run: plant, clock, bus, where to write, what to show."""

    plant: str = "realistic"
    clock: str = "wall"
    bus: str = "virtual"
    out_dir: Path = field(default_factory=lambda: Path("runs") / "latest")
    progress: bool = True
    #: What the run's console prints as it happens (:data:`link.runtime.console.LEVELS`): nothing by
    #: default (a library call, a sweep's or a campaign's run); ``difftrack run`` says ``all``.
    events: ConsoleLevel = "none"
    plot: bool = True
    #: Operator requests by time: ``(t_s, requests)``, each delivered once, at the
    #: first cycle at or after ``t_s`` from the run's start. Default: arm, AUTO at 0.
    operator_script: tuple[tuple[float, OperatorRequests], ...] = ((0.0, START_REQUEST),)
    #: End the run when the supervisor is DISARMED or ESTOP after cycle 0
    #: (arming failed, or a failsafe disarmed). Campaigns set False to watch on.
    stop_on_disarm: bool = True
    #: Hard cap on the run's length after its start (default: the reference
    #: plus room for arming).
    max_duration_s: float | None = None
    #: End the run one cycle after the reference's last step (False: hold and
    #: go on until ``max_duration_s`` or Ctrl-C, as a deployed controller does).
    end_at_reference_end: bool = True
    #: MAVLink endpoint url (``udpout:127.0.0.1:14550``, ``tcpin:127.0.0.1:5760``),
    #: or None for no ground station.
    mavlink: str | None = None
    #: ``run.mcap`` and the live view (:mod:`link.runtime.recording`): ``difftrack run`` records by
    #: default; the library does not (sweeps, campaigns, benches, a robot's own HIL tests).
    recording: RecordingOptions = NO_RECORDING


def _say(line: str) -> None:
    print(f"difftrack: {line}", file=sys.stderr, flush=True)


def _check(options: RunOptions) -> None:
    if options.plant not in ("ideal", "realistic"):
        raise SimError(f"unknown plant {options.plant!r} (ideal, realistic)")
    if options.clock not in ("sim", "wall"):
        raise SimError(f"unknown clock {options.clock!r} (sim, wall)")


def make_scheduler(config: RunConfig, options: RunOptions) -> Scheduler:
    """Lockstep for ``--clock sim``, else the wall-clock scheduler with the ``[loop]`` options."""
    period = config.controller.period_s
    if options.clock == "sim":
        return LockstepScheduler(period, options=config.loop)
    return FixedRateScheduler(period, config.loop)


def make_plant(config: RunConfig, options: RunOptions, start: Pose, out_dir: Path, scheduler: Scheduler, *,
               frame_tap: FrameTap | None = None) -> IdealPlant | EmulatedPlant | ProcessEmulatedPlant:
    """The bench plant ``options`` ask for, its faults on the scheduler's clock; ``frame_tap``: ``can.log``'s.

    Raises
    ------
    SimError
        Simulated time on a bus that crosses processes.
    """
    if options.plant == "ideal":
        return IdealPlant(config.robot, start)
    bus = options.bus
    parse_spec(bus)  # a bad spec is refused before any process starts or file is written
    if bus == "virtual" or bus.startswith("virtual:"):
        return EmulatedPlant(config, bus, start, out_dir, lockstep=options.clock == "sim", clock=scheduler.now_s,
                             frame_tap=frame_tap)
    if options.clock == "sim":
        raise SimError(f"--clock sim needs the in-process bus (virtual); {bus!r} crosses "
                       "processes, whose clocks cannot be stepped together: use --clock wall")
    return ProcessEmulatedPlant(config, bus, out_dir, clock=scheduler.now_s, frame_tap=frame_tap)


def _context(config: RunConfig, options: RunOptions) -> dict[str, str]:
    """What ran, for a recording's ``difftrack.run`` metadata."""
    return {"command": "run", "plant": options.plant, "clock": options.clock,
            "bus": options.bus if options.plant != "ideal" else "", "seed": str(config.seed)}


def _observers(config: RunConfig, port: DriveIO, recorder: Recorder | None) -> tuple[CycleObserver, ...]:
    """The bench's truth, where the plant has one (handing each cycle's to the recorder), then the recorder."""
    truth: tuple[CycleObserver, ...] = ()
    if isinstance(port, TruthSource):
        truth = (TruthRecorder(port, config.controller.period_s,
                               on_truth=recorder.note_truth if recorder is not None else None),)
    return (*truth, *((recorder,) if recorder is not None else ()))


def make_sensors(config: RunConfig, port: DriveIO) -> Sensors:
    """The sensor doors of a bench run: the emulator's own in this process, the robot's readers otherwise.

    With the emulator in this process its receiver and gyro are attached to
    it (:func:`hil_sim.sensors.emulated_sensors`); with it in another process
    the robot's own readers are opened (gpsd, the board's MAVLink link), as
    ``difftrack controller`` opens them, and the emulator process sends
    them what ``[emulator_gnss] udp_port`` and ``[emulator_imu] url`` say.
    """
    if isinstance(port, EmulatedPlant):
        return emulated_sensors(config, port.emulator)
    if isinstance(port, ProcessEmulatedPlant):
        return open_sensors(config)
    return Sensors()


def run(config: RunConfig, options: RunOptions, *, port: DriveIO | None = None,
        scheduler: Scheduler | None = None, loop: FirmwareLoop | None = None,
        operator: Operator | None = None, gcs: GcsBridge | None = None,
        recorder: Recorder | None = None) -> RunResult:
    """Run the firmware loop against the chosen plant and write the outputs.

    Parameters
    ----------
    config, options
        What to run and how.
    port, scheduler, loop, operator, gcs, recorder
        Parts to use instead of the ones ``config`` and ``options`` describe;
        a ``port``, ``gcs`` or ``recorder`` handed in is owned (closed) by the
        run (a ``port`` handed in was given the recorder's frame tap, or the
        recording has no CAN channel).

    Raises
    ------
    ParameterError
        A bad configuration (reference cannot be built, bad poles ...).
    SimError
        A bad option combination.
    RunError
        The drives were not heard on the bus; the live view cannot start.
    """
    try:
        _check(options)
        out_dir = Path(options.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if loop is None:
            loop = build_loop(config, load_reference(config, notify=_say))
        if scheduler is None:
            scheduler = make_scheduler(config, options)
        # The recording first (a live view's address in use is refused before anything is up), then the
        # ground station before the plant: a bad url or signing key is refused before it is up.
        if recorder is None:
            recorder = open_recorder(config, out_dir, options.recording, wall=options.clock == "wall",
                                     context=_context(config, options))
        if gcs is None and options.mavlink is not None:
            gcs = GcsBridge.open(config, loop, url=options.mavlink, tlog_path=out_dir / "telemetry.tlog",
                                 background_planning=options.clock == "wall",
                                 packet_tap=recorder.mavlink_packet if recorder is not None else None)
        if port is None:
            port = make_plant(config, options, start_pose(config, loop.reference), out_dir, scheduler,
                              frame_tap=recorder)
        sensors = make_sensors(config, port)
        if gcs is not None and sensors.gps is not None:
            gcs.endpoint.set_gps(sensors.gps)
        # The external pose (with [localisation] on): the emulated source's, or a real companion's.
        poses, pose_observers = emulated_pose_sources(config, port, scheduler.now_s, gcs)
    except BaseException:
        for part in (port, gcs, recorder):
            if part is not None:
                part.close()
        raise
    observers = _observers(config, port, recorder)
    if config.calibration_fit:   # after the truth: it fits the trace the truth was filled into
        observers += (CalibrationCheck(config, loop.estimate),)
    # The bench's own figures of the run: its commands' roughness, the learnt geometry against the true.
    observers += (CommandFigures(), GeometryError(config, loop.estimate, emulated=options.plant != "ideal"))
    try:
        runner = Runner(
            config, port, loop=loop, scheduler=scheduler, gcs=gcs,
            operator=operator if operator is not None else ScriptedOperator(options.operator_script),
            observers=observers + pose_observers, pose_sources=(*sensors.pose_sources, *poses),
            yaw_rate_sources=sensors.yaw_rate_sources,
            # lockstep's writing between cycles (in wall time the recorder's thread writes in the sleep)
            idle=recorder.idle if recorder is not None and options.clock == "sim" else None,
            options=RunnerOptions(out_dir=out_dir, plant=options.plant,
                                  bus=options.bus if options.plant != "ideal" else None, seed=config.seed,
                                  progress=options.progress, events=options.events,
                                  stop_on_disarm=options.stop_on_disarm,
                                  max_duration_s=options.max_duration_s,
                                  end_at_reference_end=options.end_at_reference_end))
        result = runner.run()
    finally:
        if recorder is not None:
            recorder.close()  # already closed at the run's end; not when the run could not start
    if options.plot:
        from hil_sim.plot import plot_run, run_title
        from hil_sim.plot_marks import is_geographic

        plot_run(out_dir / "trace.csv", out_dir / "plot.png", result.reference, result.timing,
                 title=run_title(result.report), wheel_limit_radps=config.robot.max_wheel_speed_radps,
                 geographic=is_geographic(result.report))
        result.report["outputs"].append("plot.png")
        write_report(result.report, out_dir / "report.json")
    return result


def run_and_report(config: RunConfig, options: RunOptions) -> int:
    """Run as ``difftrack run`` does: the summary table, where the outputs are, the outcome's exit code.

    See :func:`link.runtime.main.run_in_dir` (one line per failure, exit 2
    for bad input, a failed run's directory marked).
    """
    return run_in_dir(Path(options.out_dir), lambda: run(config, options), command="difftrack",
                      user_errors=(SimError,))
