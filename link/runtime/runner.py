"""The runner: the firmware loop, once per period, against a drive port, with its outputs.

:class:`Runner` is what ``difftrack controller`` runs on a robot and what the
bench's harness runs against its emulated plants: the same class, handed
different parts. Each cycle (:meth:`Runner.cycle`), in one fixed order:

1. the newest drive feedback from the port (never waited for), and the truth
   when the bench has one;
2. the ground station serviced (:class:`~link.runtime.gcs.GcsBridge`) and the
   operator asked (:class:`~link.runtime.operator.Operator`);
3. one step of the firmware loop (:class:`~firmware_model.loop.FirmwareLoop`);
4. the ground station answered, the drive action and wheel commands sent;
5. one trace row (:class:`~link.runtime.trace.TraceRow`), the run's figures,
   the progress line.

The scheduler (:mod:`link.runtime.scheduler`) calls it on the wall clock's
absolute deadlines or in lockstep simulated time. The run ends one cycle after
the reference's last step (unless told to go on), at ``max_duration_s``, on
SIGINT/SIGTERM, or when the robot was disarmed; the drives are then left
idle, and ``report.json`` (:mod:`link.runtime.report`) and ``trace.csv`` are
written to the run directory.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.reference import Reference
from firmware_model.supervisor import NO_REQUESTS, DriveAction, State
from link.busload import bus_load_section
from link.runtime.config import RuntimeConfig
from link.runtime.errors import RunError
from link.runtime.gcs import GcsBridge
from link.runtime.metrics import tracking_section, wrap_angle
from link.runtime.operator import Operator, ScriptedOperator, merge_requests
from link.runtime.ports import DriveIO, TruthSample, TruthSource
from link.runtime.progress import Progress
from link.runtime.report import EventRecord, RunReport, write_report
from link.runtime.scheduler import FixedRateScheduler, Scheduler
from link.runtime.timing import (
    TimingLog,
    measured_delay,
    note_encoder_arrivals,
    timing_section,
    write_timing_csv,
)
from link.runtime.trace import TraceRow, TraceWriter

_NAN = math.nan
_NO_TRUTH = TruthSample(_NAN, _NAN, _NAN, _NAN, _NAN)

#: The paper controller's improvements, in the order the report lists them.
IMPROVEMENTS = ("local_origin", "rejoin", "time_scaling")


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
    stop_on_disarm
        End the run when the supervisor is DISARMED or ESTOP after cycle 0
        and the operator has nothing more to ask (arming failed, or a
        failsafe disarmed).
    max_duration_s
        Hard cap on the run's length (default: the reference plus room for
        arming).
    end_at_reference_end
        End one cycle after the reference's last step (False: hold and go on
        until ``max_duration_s`` or a signal, as a supervised robot does).
    ready_timeout_s
        Wall time: how long to wait for both drives' heartbeats.
    """

    out_dir: Path
    plant: str = "robot"
    bus: str | None = None
    seed: int | None = None
    progress: bool = True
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


@dataclass(slots=True)
class _Figures:
    """What the run accumulates for its report, cycle by cycle."""

    pos_err: list[float] = field(default_factory=list)
    xte: list[float] = field(default_factory=list)
    head_err: list[float] = field(default_factory=list)
    est_pos_err: list[float] = field(default_factory=list)
    est_xte: list[float] = field(default_factory=list)
    est_head_err: list[float] = field(default_factory=list)
    events: list[EventRecord] = field(default_factory=list)
    peak_cmd: float = 0.0
    peak_demand: float = 0.0
    t_first: float | None = None
    t_auto: float | None = None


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
    truth
        Where the robot really is (the bench's plants); default none: the
        report then holds the firmware's estimated errors.
    """

    def __init__(self, config: RuntimeConfig, port: DriveIO, *, options: RunnerOptions, loop: FirmwareLoop,
                 scheduler: Scheduler | None = None, operator: Operator | None = None,
                 gcs: GcsBridge | None = None, truth: TruthSource | None = None) -> None:
        self.config = config
        self.port = port
        self.options = options
        self.loop = loop
        self.scheduler: Scheduler = (scheduler if scheduler is not None
                                     else FixedRateScheduler(config.controller.period_s, config.loop))
        self.operator: Operator = operator if operator is not None else ScriptedOperator()
        self.gcs = gcs
        self.truth = truth
        self._live_truth = truth is not None and not truth.deferred
        self._deferred: list[TraceRow] = []
        self._wall = self.scheduler.clock_name == "wall"
        self._stop = threading.Event()
        self._figures = _Figures()
        self._trace: TraceWriter | None = None
        self._progress = Progress(options.progress, loop.reference.n_steps,
                                  f"difftrack {options.plant}/{self.scheduler.clock_name}")

    # -- the run -----------------------------------------------------------------------

    def max_cycles(self) -> int:
        """Cycles the run may last: the reference plus room for arming, or ``max_duration_s``."""
        period = self.config.controller.period_s
        if self.options.max_duration_s is not None:
            return max(1, math.ceil(self.options.max_duration_s / period))
        arming_cycles = math.ceil((self.config.failsafe.arming_timeout_s + 0.5) / period)
        return self.loop.reference.n_steps + arming_cycles + 2

    def run(self) -> RunResult:
        """Run to the end and write ``trace.csv`` and ``report.json``; the port is closed after.

        Raises
        ------
        RunError
            Wall time: the drives were not heard within ``ready_timeout_s``.
        """
        out_dir = Path(self.options.out_dir)
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            if self._wall:
                self.port.start(time.monotonic())
                if not self.port.wait_ready(self.options.ready_timeout_s):
                    raise RunError(f"no heartbeat from both drives on {self.options.bus!r} within "
                                   f"{self.options.ready_timeout_s:g} s (is the emulator or the robot on "
                                   "that bus?)")
            self._trace = TraceWriter(out_dir / "trace.csv")
        except BaseException:
            self._close_parts()
            raise
        restore_signals = self._stop_on_signals()
        wall_start = time.monotonic()
        try:
            timing_log = self.scheduler.run(self.cycle, self.max_cycles())
            # Leave the drives idle at the end (a real robot is not left armed).
            self.port.act(self.scheduler.now_s(), DriveAction.DISARM, None)
        finally:
            restore_signals()
            self._progress.done()
            self._close_parts()
            self._fill_deferred_truth()
            self._trace.close()
        wall_s = time.monotonic() - wall_start
        if self._wall:
            write_timing_csv(timing_log, out_dir / "timing.csv")
        report = self._report(timing_log, wall_s)
        write_report(report, out_dir / "report.json")
        return RunResult(report, out_dir, timing_log, self.loop.reference)

    def stop(self) -> None:
        """End the run at the next cycle (what SIGINT and SIGTERM do)."""
        self._stop.set()

    def _close_parts(self) -> None:
        self.port.close()
        if self.gcs is not None:
            self.gcs.close()

    def _stop_on_signals(self) -> Callable[[], None]:
        """SIGINT/SIGTERM end the run at the next cycle (outputs still written); returns the undo."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None
        previous = {sig: signal.signal(sig, lambda *_: self._stop.set())
                    for sig in (signal.SIGINT, signal.SIGTERM)}

        def undo() -> None:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

        return undo

    # -- one cycle ---------------------------------------------------------------------

    def cycle(self, now_s: float, k: int) -> bool:
        """One control cycle at ``now_s`` (slot ``k``); False ends the run."""
        loop, fig, gcs = self.loop, self._figures, self.gcs
        feedback = self.port.sense(now_s)
        truth = self.truth.truth_now() if self._live_truth else _NO_TRUTH  # type: ignore[union-attr]
        if fig.t_first is None:
            fig.t_first = now_s
        t_run = now_s - fig.t_first
        overruns = self.scheduler.consecutive_overruns
        if gcs is None:
            inputs = LoopInputs(now_s, feedback, overruns)
        else:
            gcs_requests = gcs.before_step(now_s)  # first: it services the endpoint
            inputs = LoopInputs(now_s, feedback, overruns, gcs.gcs_heartbeat_time_s, gcs.guided_time_s,
                                gcs_requests, gcs.guided)
        requests = self.operator.requests(t_run, loop, inputs)
        if requests is not NO_REQUESTS:
            inputs = replace(inputs, requests=merge_requests(requests, inputs.requests))
        out = loop.step(inputs)
        if gcs is not None:
            gcs.after_step(out, feedback)
        self.port.act(now_s, out.drive_action, out.wheel_cmd_radps)
        st = out.status
        log = self.scheduler.timing
        if log is not None:
            log.note_sensor_age(st.sensor_age_s)
            note_encoder_arrivals(log, self.port, feedback)
            if out.wheel_cmd_radps is not None:
                log.note_command_sent(self.scheduler.now_s() if self._wall else now_s)
        for ev in out.events:
            record = ev.as_dict()
            record["time_s"] = ev.time_s - fig.t_first
            fig.events.append(cast(EventRecord, record))
        tracking = st.ref_k >= 0
        if tracking and self.truth is None:
            # No truth on a real robot: the estimated errors go to the report instead.
            fig.est_pos_err.append(math.hypot(st.x1_est_m - st.x1d_m, st.x2_est_m - st.x2d_m))
            fig.est_xte.append(loop.reference.cross_track_error(st.x1_est_m, st.x2_est_m, st.ref_k))
            fig.est_head_err.append(wrap_angle(st.theta_est_rad - st.thetad_rad))
        if tracking and self._live_truth:
            pe = math.hypot(truth.x1_m - st.x1d_m, truth.x2_m - st.x2d_m)
            ct = loop.reference.cross_track_error(truth.x1_m, truth.x2_m, st.ref_k)
            fig.pos_err.append(pe)
            fig.xte.append(ct)
            fig.head_err.append(wrap_angle(truth.theta_rad - st.thetad_rad))
        else:
            pe = ct = _NAN
        if tracking and fig.t_auto is None:
            fig.t_auto = now_s
        if out.wheel_cmd_radps is not None:
            fig.peak_cmd = max(fig.peak_cmd, abs(st.wheel_left_cmd_radps), abs(st.wheel_right_cmd_radps))
        fig.peak_demand = max(fig.peak_demand, st.demanded_peak_radps)
        row = TraceRow(
            k=st.k, t_s=t_run, law=st.law, x1_m=truth.x1_m, x2_m=truth.x2_m, theta_rad=truth.theta_rad,
            x1_est_m=st.x1_est_m, x2_est_m=st.x2_est_m, theta_est_rad=st.theta_est_rad,
            x1d_m=st.x1d_m, x2d_m=st.x2d_m, thetad_rad=st.thetad_rad,
            e1_full=st.e1_full, e2_full=st.e2_full, e1_comp=st.e1_comp, u1_mps=st.u1_mps, u2_radps=st.u2_radps,
            wheel_left_cmd_radps=st.wheel_left_cmd_radps, wheel_right_cmd_radps=st.wheel_right_cmd_radps,
            wheel_left_actual_radps=truth.wheel_left_radps, wheel_right_actual_radps=truth.wheel_right_radps,
            position_error_m=pe, cross_track_error_m=ct, saturated=st.saturated, state=st.state.value,
            ref_k=st.ref_k)
        if self.truth is not None and self.truth.deferred:
            self._deferred.append(row)  # the truth is filled in after the run
        else:
            self._trace.write(row)  # type: ignore[union-attr]
        self._progress.update(max(st.ref_k, 0), t_run, st.state.value, st.law,
                              pe if pe == pe else 0.0, ct if ct == ct else 0.0)
        if self._stop.is_set() or (loop.reference_done and self.options.end_at_reference_end):
            return False
        # Stop early when arming failed, or the robot was disarmed or estopped.
        return not (self.options.stop_on_disarm and k > 0 and st.state in (State.DISARMED, State.ESTOP)
                    and not self.operator.pending)

    def _fill_deferred_truth(self) -> None:
        """Deferred truth (an emulator in another process): fill the kept rows in and write them."""
        if not self._deferred or self.truth is None or self._trace is None:
            return
        fig, reference = self._figures, self.loop.reference
        t_first = fig.t_first or 0.0
        for row in self._deferred:
            truth = self.truth.truth_at(row.t_s + t_first)
            pe = ct = row.position_error_m
            if row.ref_k >= 0:  # this cycle was tracked
                pe = math.hypot(truth.x1_m - row.x1d_m, truth.x2_m - row.x2d_m)
                ct = reference.cross_track_error(truth.x1_m, truth.x2_m, row.ref_k)
                fig.pos_err.append(pe)
                fig.xte.append(ct)
                fig.head_err.append(wrap_angle(truth.theta_rad - row.thetad_rad))
            self._trace.write(replace(row, x1_m=truth.x1_m, x2_m=truth.x2_m, theta_rad=truth.theta_rad,
                                      wheel_left_actual_radps=truth.wheel_left_radps,
                                      wheel_right_actual_radps=truth.wheel_right_radps,
                                      position_error_m=pe, cross_track_error_m=ct))
        self._deferred.clear()

    # -- the report ----------------------------------------------------------------------

    def _report(self, timing_log: TimingLog, wall_s: float) -> RunReport:
        cfg, loop, fig, opts = self.config, self.loop, self._figures, self.options
        period = cfg.controller.period_s
        counters = loop.controller.counters()
        truth_known = self.truth is not None
        doc: dict[str, Any] = {
            "scenario": cfg.scenario.kind,
            "controller": cfg.controller.law,
            "controller_improvements": [name for name in IMPROVEMENTS
                                        if cfg.controller.law == "paper" and getattr(cfg.controller, name)],
            "period_s": period,
            "steps": len(fig.pos_err) if truth_known else len(fig.est_pos_err),
            "plant": opts.plant,
            "clock": self.scheduler.clock_name,
            "bus": opts.bus,
            "seed": opts.seed,
            "completed": loop.reference_done,
            "tracking": tracking_section(fig.pos_err, fig.xte, fig.head_err, period) if truth_known else None,
            "estimated_tracking": (None if truth_known else
                                   tracking_section(fig.est_pos_err, fig.est_xte, fig.est_head_err, period)),
            "commutation": {"switches": counters.switches, "steps_full": counters.steps_full,
                            "steps_complementary": counters.steps_complementary,
                            "fallbacks": counters.fallbacks},
            "limits": {"saturated_steps": loop.saturated_steps, "peak_wheel_speed_radps": fig.peak_cmd,
                       "peak_demanded_wheel_speed_radps": fig.peak_demand,
                       "max_wheel_speed_radps": cfg.robot.max_wheel_speed_radps},
            "auto_start_s": (fig.t_auto - fig.t_first if fig.t_auto is not None and fig.t_first is not None
                             else None),
            "events": fig.events,
            "trace_rows": self._trace.rows if self._trace is not None else 0,
            **self.port.report(),
        }
        timing = timing_section(timing_log, command_intervals_s=self.port.command_intervals_s(),
                                watchdog_trips=self.port.watchdog_trips(),
                                sample_to_actuation=measured_delay(self.port),
                                bus_load=bus_load_section(doc.get("can"), cfg.drives))
        timing["options"] = self.scheduler.options_report
        doc["timing"] = timing
        if self._wall:
            doc["wall_time_s"] = wall_s
        if self.gcs is not None:
            doc["mavlink"] = self.gcs.report()
        doc["config"] = cfg.as_dict()
        doc["outputs"] = ["report.json", "trace.csv", *(["timing.csv"] if self._wall else []), *self.port.outputs,
                          *(self.gcs.outputs if self.gcs is not None else ())]
        return cast(RunReport, doc)
