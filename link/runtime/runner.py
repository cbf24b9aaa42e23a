"""The runner: the firmware loop, once per period, against a drive port, with its outputs.

:class:`Runner` is what ``difftrack controller`` runs on a robot and what the
bench's harness runs against its emulated plants: the same class, handed
different parts. Each cycle (:meth:`Runner.cycle`), in one fixed order:

1. the newest drive feedback from the port (never waited for);
2. the ground station serviced (:class:`~link.runtime.gcs.GcsBridge`) and the
   operator asked (:class:`~link.runtime.operator.Operator`);
3. one step of the firmware loop (:class:`~firmware_model.loop.FirmwareLoop`);
4. the ground station answered, the drive action and wheel commands sent;
5. the cycle recorded, frozen (:class:`~link.runtime.observer.CycleRecord`):
   the run's figures (:class:`~link.runtime.figures.RunFigures`), the
   observers (:class:`~link.runtime.observer.CycleObserver`: none on a robot;
   the bench's truth), one trace row (:class:`~link.runtime.trace.TraceRow`:
   the status record, and the truth an observer gave), the progress line.

The scheduler (:mod:`link.runtime.scheduler`) calls it on the wall clock's
absolute deadlines or in lockstep simulated time. The run ends one cycle after
the reference's end (unless told to go on), at ``max_duration_s``, on
SIGINT/SIGTERM, or when the robot was disarmed; the drives are then stopped
and left idle, the observers finish, and ``report.json``
(:func:`link.runtime.run_report.build_report`), with the run's status
(:func:`link.runtime.outcome.run_status`), is written first, under the
signal handlers, then the handlers are given back.

Control before logging: an exception anywhere in a cycle first stops the
drives (zero setpoints, then IDLE) and only then propagates; a trace row
that cannot be written (a full disk) is counted and the run goes on.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from firmware_model.loop import FirmwareLoop, LoopInputs, LoopOutputs
from firmware_model.reference import Reference
from firmware_model.supervisor_io import NO_REQUESTS, DriveAction, State
from link.runtime.console import Console, ConsoleLevel
from link.runtime.console_watch import CycleWatch, RunPlan, end_words
from link.runtime.errors import RunError, RunInterrupted
from link.runtime.figures import RunFigures
from link.runtime.gcs import GcsBridge
from link.runtime.localisation_report import write_run_calibration
from link.runtime.observer import CycleObserver, CycleRecord
from link.runtime.operator import Operator, ScriptedOperator, merge_requests
from link.runtime.ports import DriveIO, Feedback, PoseSource, Source, YawRateSource
from link.runtime.report import RunReport, write_report
from link.runtime.run_report import build_report
from link.runtime.runtime_config import RuntimeConfig, dump_toml
from link.runtime.scheduler import FixedRateScheduler, Idle, Scheduler
from link.runtime.timing import TimingLog, note_encoder_arrivals, write_timing_csv
from link.runtime.trace import NO_TRUTH, TraceRow, TraceWriter

_NAN = math.nan
log = logging.getLogger("difftrack.runtime")


@dataclass(frozen=True, slots=True)
class RunnerOptions:
    """How one run goes and what its report says it was.

    Attributes
    ----------
    out_dir
        The run directory (created).
    plant
        What the drives are, for the report: ``"robot"`` on a real bus; the
        bench says ``"ideal"`` or ``"realistic"``.
    bus
        The bus spec, for the report (``None``: no bus).
    seed
        The bench's seed, for the report (``None`` on a robot).
    progress
        Show the live progress line on stderr.
    events
        What the console prints as it happens (:data:`~link.runtime.console.LEVELS`):
        ``"all"`` (transitions, triggers, waits, drive states, ground-station
        commands), ``"warnings"`` or ``"none"``.
    stop_on_disarm
        End the run when the supervisor is DISARMED or ESTOP after cycle 0
        and the operator has nothing more to ask (arming failed, or a
        failsafe disarmed).
    max_duration_s
        Hard cap on the run's length (default: the reference plus room for
        arming; none in wall time when the run does not end at the
        reference's end: a supervised robot goes on until a signal).
    end_at_reference_end
        End one cycle after the reference's end (False: hold and go on
        until ``max_duration_s`` or a signal, as a supervised robot does).
    ready_timeout_s
        Wall time: how long to wait for both drives' heartbeats.
    """

    out_dir: Path
    plant: str = "robot"
    bus: str | None = None
    seed: int | None = None
    progress: bool = True
    events: ConsoleLevel = "all"
    stop_on_disarm: bool = True
    max_duration_s: float | None = None
    end_at_reference_end: bool = True
    ready_timeout_s: float = 20.0


@dataclass(slots=True)
class RunResult:
    """A finished run: its report (as written), the run directory and what plots need."""

    report: RunReport
    out_dir: Path
    timing: TimingLog
    reference: Reference

    @property
    def exit_code(self) -> int:
        """The process exit code of this run's outcome (:data:`~link.runtime.outcome.EXIT_CODES`)."""
        return self.report["status"]["exit_code"]


class Runner:
    """The firmware loop driven at a fixed rate against a drive port.

    Parameters
    ----------
    config
        The robot's configuration (the bench's subclass carries its own
        sections too; the report records all of it).
    port
        The drives (:class:`~link.runtime.ports.DriveIO`). The runner owns it
        from here on and closes it at the end of :meth:`run`.
    options
        How the run goes; see :class:`RunnerOptions`.
    scheduler
        Lockstep or wall clock; default the wall-clock scheduler at the
        controller's period with the ``[loop]`` options.
    loop
        The firmware loop (its reference is the run's); see
        :func:`link.runtime.parts.build_loop`.
    operator
        Who arms and picks modes besides a ground station; default none.
    gcs
        The ground-station bridge, owned and closed by the runner; default none.
    observers
        Called each cycle with the cycle, frozen, and at the end for their
        report sections (:class:`~link.runtime.observer.CycleObserver`);
        default none (a robot: the report holds the firmware's estimated
        errors only). The bench's truth is one
        (:class:`hil_sim.truth.TruthRecorder`).
    pose_sources
        Where external poses come from (:class:`~link.runtime.ports.PoseSource`),
        drained once a cycle into the loop's inputs; owned and closed by the
        runner, their counters in ``report.json``'s ``localisation.sources``;
        default none.
    console
        Where the run says what happens as it happens, and the live line
        (:class:`~link.runtime.console.Console`); default one on stderr at
        ``options.events``, with the live line if ``options.progress``. The
        runner reads each cycle into it (:class:`~link.runtime.console_watch.CycleWatch`)
        and hands it the ground station's commands (the bridge's ``on_notice``).
    yaw_rate_sources
        Where a gyro's samples come from (:class:`~link.runtime.ports.YawRateSource`),
        drained like the pose sources into the loop's ``yaw_rates``; default none.
    idle
        Work for the time between two cycles, outside their compute
        (:data:`~link.runtime.scheduler.Idle`: the recorder's writing in
        lockstep, :meth:`~link.runtime.recording.recorder.Recorder.idle`);
        default none.
    """

    def __init__(self, config: RuntimeConfig, port: DriveIO, *, options: RunnerOptions, loop: FirmwareLoop,
                 scheduler: Scheduler | None = None, operator: Operator | None = None,
                 gcs: GcsBridge | None = None, observers: Sequence[CycleObserver] = (),
                 pose_sources: Sequence[PoseSource] = (), yaw_rate_sources: Sequence[YawRateSource] = (),
                 console: Console | None = None, idle: Idle | None = None) -> None:
        self.config = config
        self.port = port
        self.options = options
        self.loop = loop
        self.scheduler: Scheduler = (scheduler if scheduler is not None
                                     else FixedRateScheduler(config.controller.period_s, config.loop))
        self.operator: Operator = operator if operator is not None else ScriptedOperator()
        self.gcs = gcs
        self.observers = tuple(observers)
        self.pose_sources = tuple(pose_sources)
        self.yaw_rate_sources = tuple(yaw_rate_sources)
        self.idle = idle
        self._wall = self.scheduler.clock_name == "wall"
        self._stop = threading.Event()
        self._signal_name: str | None = None
        self._figures = RunFigures()
        self._trace: TraceWriter | None = None
        self._observed: dict[str, object] = {}
        self.console = console if console is not None else Console(
            level=options.events, live=options.progress, total_steps=loop.reference.n_steps,
            label=f"difftrack {options.plant}/{self.scheduler.clock_name}",
            estimated=not any(o.knows_truth for o in self.observers))
        self._watch = self._cycle_watch()
        #: A drive's newest encoder sample older than this is no report of its speed (the trace's NaN).
        self._stale_after_s = (config.failsafe.encoder_timeout_s if config.failsafe.encoder_timeout_s is not None
                               else config.estimator.reorigin_silence_s)
        if gcs is not None and gcs.on_notice is None:
            gcs.on_notice = self._gcs_notice

    # -- the run -----------------------------------------------------------------------

    def max_cycles(self) -> int | None:
        """Cycles the run may last: the reference plus room for arming, or ``max_duration_s``.

        A re-timed reference (time scaling) may take up to three times its
        nominal steps; the firmware loop ends it there at the latest. In wall
        time, a run that does not end at the reference's end and has no
        ``max_duration_s`` (a supervised robot, ``--mavlink``) has no cap
        (``None``): it goes on until a signal.
        """
        period = self.config.controller.period_s
        if self.options.max_duration_s is not None:
            return max(1, math.ceil(self.options.max_duration_s / period))
        if self._wall and not self.options.end_at_reference_end:
            return None
        arming_cycles = math.ceil((self.config.failsafe.arming_timeout_s + 0.5) / period)
        return 3 * self.loop.reference.n_steps + arming_cycles + 2

    def run(self) -> RunResult:
        """Run to the end and write ``trace.csv`` and ``report.json``; the port is closed after.

        Raises
        ------
        RunError
            Wall time: the drives were not heard within ``ready_timeout_s``.
        """
        out_dir = Path(self.options.out_dir)
        restore_signals = self._stop_on_signals()
        try:
            try:
                self._start(out_dir)
            except BaseException:
                self._close_parts()
                raise
            timing_log, wall_s = self._loop_and_stop()
            if self._wall:
                write_timing_csv(timing_log, out_dir / "timing.csv")
            calibration = write_run_calibration(self.loop.estimate, out_dir)
            report = self._report(timing_log, wall_s, () if calibration is None else (calibration,))
            write_report(report, out_dir / "report.json")
        finally:
            restore_signals()
        return RunResult(report, out_dir, timing_log, self.loop.reference)

    def _start(self, out_dir: Path) -> None:
        """Run directory, the configuration it runs with, the drives heard (wall time), the trace."""
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "run-config.toml").write_text(dump_toml(self.config), encoding="utf-8")
        if self._wall:
            self.port.start(time.monotonic())
            ids = self.config.cia402 if self.config.drives.protocol == "cia402" else self.config.drives
            left, right = ids.node_id_left, ids.node_id_right
            self.console.say("WAIT", f"up to {self.options.ready_timeout_s:g} s for drives {left} "
                                     f"(left) and {right} (right) on {self.options.bus} ...")
            t0 = time.monotonic()
            deadline = t0 + self.options.ready_timeout_s
            # In slices, so that SIGINT/SIGTERM end the wait at once.
            while not self.port.wait_ready(min(0.25, max(deadline - time.monotonic(), 0.0))):
                if self._stop.is_set():
                    raise RunInterrupted(f"stopped by {self._signal_name or 'stop'} while waiting for the drives")
                if time.monotonic() >= deadline:
                    raise RunError(f"no heartbeat from both drives on {self.options.bus!r} within "
                                   f"{self.options.ready_timeout_s:g} s (is the emulator or the robot on "
                                   "that bus?)")
            self.console.say("DRIVE", f"both drives heard after {time.monotonic() - t0:.2f} s")
        # Wall time: every row written through (a kill keeps it); lockstep: in batches.
        self._trace = TraceWriter(out_dir / "trace.csv", write_through=self._wall)

    def _loop_and_stop(self) -> tuple[TimingLog, float]:
        """The loop; then, whatever happened, the drives stopped and left idle, the outputs closed."""
        wall_start = time.monotonic()
        clean = False
        try:
            timing_log = self.scheduler.run(self.cycle, self.max_cycles(), self.idle)
            clean = True
        finally:
            if not clean:
                # Control before logging: stop the wheels before the error goes anywhere.
                self._emergency_stop()
            self._act_safely(DriveAction.DISARM, None)
            self._say_end(clean)
            self._close_parts()
            if self._trace is not None:
                self._trace.close()
                self._end_observers(self._trace.path)
        return timing_log, time.monotonic() - wall_start

    def _end_observers(self, trace_path: Path) -> None:
        """The observers' ends (after the port and the trace were closed): their report sections."""
        for observer in self.observers:
            self._observed.update(observer.on_end(trace_path))

    def _act_safely(self, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> bool:
        try:
            self.port.act(self.scheduler.now_s(), action, wheel_cmd)
        except Exception:  # noqa: BLE001 - stopping: try the next step anyway
            log.exception("could not send %s to the drives", action.name)
            return False
        return True

    def _emergency_stop(self) -> None:
        """Zero setpoints to both drives (the caller then disarms them)."""
        self._act_safely(DriveAction.NONE, (0.0, 0.0))

    def stop(self) -> None:
        """End the run at the next cycle (what SIGINT and SIGTERM do)."""
        self._stop.set()

    def _close_parts(self) -> None:
        try:
            self.port.close()
        finally:
            try:
                if self.gcs is not None:
                    self.gcs.close()
            finally:
                for source in (*self.pose_sources, *self.yaw_rate_sources):
                    source.close()

    def _stop_on_signals(self) -> Callable[[], None]:
        """SIGINT/SIGTERM end the run at the next cycle (outputs still written); returns the undo."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def handler(signum: int, _frame: object) -> None:
            if self._signal_name is None:
                self._signal_name = signal.Signals(signum).name
            self._stop.set()

        previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}

        def undo() -> None:
            for sig, old in previous.items():
                signal.signal(sig, old)

        return undo

    # -- the console -------------------------------------------------------------------

    def _cycle_watch(self) -> CycleWatch:
        """The console's reader of the cycles, with what it must know of this run's waits and ends."""
        opts, gcs = self.options, self.gcs
        plan = RunPlan.of(self.config, cap_cycles=self.max_cycles(), duration_capped=opts.max_duration_s is not None,
                          ends_at_reference_end=opts.end_at_reference_end, stops_on_disarm=opts.stop_on_disarm,
                          has_gcs=gcs is not None)
        return CycleWatch(self.console, plan, reference_done=lambda: self.loop.reference_done,
                          gcs_heard_s=(lambda: gcs.gcs_heartbeat_time_s) if gcs is not None else None,
                          gcs_timeout_s=self.config.failsafe.gcs_timeout_s)

    def _gcs_notice(self, t_s: float, text: str, warning: bool) -> None:
        """The ground station's commands and their answers, on the console (the bridge's ``on_notice``)."""
        self.console.say("GCS", text, t_run_s=t_s, warning=warning)

    def _say_end(self, clean: bool) -> None:
        """The run's end on the console (why it ends), and the live line ended."""
        fig = self._figures
        if fig.t_first is not None:
            self.console.say("RUN", f"ends: {end_words(fig.stopped_by, clean)}; the drives are sent IDLE",
                             warning=True, t_run_s=self.scheduler.now_s() - fig.t_first)
        self.console.done()

    # -- one cycle ---------------------------------------------------------------------

    def cycle(self, now_s: float, k: int) -> bool:
        """One control cycle at ``now_s`` (slot ``k``); False ends the run."""
        feedback = self.port.sense(now_s)
        t_run = self._figures.run_time(now_s)
        out = self.loop.step(self._inputs(now_s, t_run, feedback))
        self._act(now_s, out, feedback)
        self._record(CycleRecord(t_run, out, feedback, self.loop.reference))
        return self._go_on(k, out.status.state)

    def _inputs(self, now_s: float, t_run: float, feedback: Feedback) -> LoopInputs:
        """The cycle's inputs: the feedback, the ground station's (serviced first), the operator's requests."""
        overruns = self.scheduler.consecutive_overruns
        gcs = self.gcs
        if gcs is None:
            inputs = LoopInputs(now_s, feedback, overruns)
        else:
            gcs_requests = gcs.before_step(now_s)  # first: it services the endpoint
            inputs = LoopInputs(now_s, feedback, overruns, gcs.gcs_heartbeat_time_s, gcs.guided_time_s,
                                gcs_requests, gcs.guided)
        if self.pose_sources:
            poses = tuple(m for source in self.pose_sources for m in source.drain(now_s))
            if poses:
                inputs = replace(inputs, external_poses=poses)
        if self.yaw_rate_sources:
            rates = tuple(r for source in self.yaw_rate_sources for r in source.drain(now_s))
            if rates:
                inputs = replace(inputs, yaw_rates=rates)
        requests = self.operator.requests(t_run, self.loop, inputs)
        if requests is not NO_REQUESTS:
            inputs = replace(inputs, requests=merge_requests(requests, inputs.requests))
        return inputs

    def _act(self, now_s: float, out: LoopOutputs, feedback: Feedback) -> None:
        """The ground station answered, the drive action and wheel commands sent, the timing noted."""
        if self.gcs is not None:
            self.gcs.after_step(out, feedback)
        self.port.act(now_s, out.drive_action, out.wheel_cmd_radps)
        timing = self.scheduler.timing
        if timing is not None:
            timing.note_sensor_age(out.status.sensor_age_s)
            note_encoder_arrivals(timing, self.port, feedback)
            if out.wheel_cmd_radps is not None:
                timing.note_command_sent(self.scheduler.now_s() if self._wall else now_s)

    def _record(self, cycle: CycleRecord) -> None:
        """The cycle into the run's figures, its observers, one trace row and the progress line."""
        pe_est, ct_est = self._figures.add(cycle)
        if self.observers:  # they are handed the errors with the cycle (computed once, here)
            cycle = cycle._replace(position_error_est_m=pe_est, cross_track_error_est_m=ct_est)
        truth = NO_TRUTH
        live_truth = False
        for observer in self.observers:
            seen = observer.on_cycle(cycle)
            if seen is not None:
                truth, live_truth = seen, True
        left, right = cycle.feedback
        now, stale = cycle.status.t_s, self._stale_after_s
        self._write_row(TraceRow(cycle.status, cycle.t_run_s, truth, pe_est, ct_est,
                                 _reported(left.encoder_time_s, left.wheel_speed_radps, now, stale),
                                 _reported(right.encoder_time_s, right.wheel_speed_radps, now, stale)))
        if self.console.silent:
            return
        self._watch.cycle(cycle)
        st = cycle.status
        self.console.progress.update(self._figures.best_step, cycle.reference.n_steps, cycle.t_run_s,
                                     st.state.value, st.law, truth.position_error_m if live_truth else pe_est,
                                     truth.cross_track_error_m if live_truth else ct_est,
                                     in_state_s=self._watch.in_state_s(cycle.t_run_s),
                                     triggers=self._watch.triggers)

    def _go_on(self, k: int, state: State) -> bool:
        """Whether the run goes on after cycle ``k``; when not, why it ends (``stopped_by``)."""
        fig = self._figures
        if self._stop.is_set():
            fig.stopped_by = f"signal:{self._signal_name or 'stop'}"
            return False
        if self.loop.reference_done and self.options.end_at_reference_end:
            fig.stopped_by = "reference_end"
            return False
        # Stop early when arming failed, or the robot was disarmed or estopped.
        if (self.options.stop_on_disarm and k > 0 and state in (State.DISARMED, State.ESTOP)
                and not self.operator.pending):
            fig.stopped_by = "disarmed"
            return False
        return True

    def _write_row(self, row: TraceRow) -> None:
        """Stream one row; a row that cannot be written is counted, and control goes on."""
        assert self._trace is not None
        try:
            self._trace.write(row)
        except (OSError, ValueError) as exc:
            if self._figures.trace_write_errors == 0:
                log.error("trace.csv: cannot write (%s); counting, and the loop goes on", exc)
            self._figures.trace_write_errors += 1

    # -- the report ----------------------------------------------------------------------

    def _report(self, timing_log: TimingLog, wall_s: float, own_outputs: tuple[str, ...]) -> RunReport:
        opts = self.options
        return build_report(self.config, self.loop, self._figures, plant=opts.plant, bus=opts.bus, seed=opts.seed,
                            max_duration_s=opts.max_duration_s, scheduler=self.scheduler, port=self.port,
                            gcs=self.gcs, timing_log=timing_log, wall_s=wall_s if self._wall else None,
                            trace_rows=self._trace.rows if self._trace is not None else 0,
                            observed=self._observed,
                            observer_outputs=tuple(name for o in self.observers for name in o.outputs),
                            own_outputs=own_outputs + tuple(n for s in self.sources for n in s.outputs),
                            pose_sources=self.sources)

    @property
    def sources(self) -> tuple[Source, ...]:
        """Every sensor door: the pose sources, then the yaw-rate sources."""
        return (*self.pose_sources, *self.yaw_rate_sources)


def _reported(sample_time_s: float | None, speed_radps: float, now_s: float, stale_after_s: float) -> float:
    """A drive's reported wheel speed for the trace: NaN before its first encoder sample, and once the
    newest is older than ``stale_after_s`` (the drive stopped reporting: its last speed is not held)."""
    if sample_time_s is None or not now_s - sample_time_s <= stale_after_s:
        return _NAN
    return speed_radps
