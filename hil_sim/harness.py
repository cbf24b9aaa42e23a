"""The HIL harness: the firmware loop against a plant, in simulated or wall time.

One run: build the reference, the loop (``firmware_model.loop``) and the
plant (:mod:`hil_sim.plants`), then call the loop once per period from a
scheduler (:mod:`hil_sim.scheduler`): lockstep simulated time (``--clock
sim``: no sleeping, bit-for-bit repeatable) or the monotonic clock with
absolute deadlines (``--clock wall``). The operator's "arm, AUTO" arrives at
cycle 0; the run ends one cycle after the reference's last step (or at a
hard cap if the robot never got going). Outputs in the run directory:
``report.json``, ``trace.csv``, ``can.log`` (bus runs) and ``plot.png``.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.reference import Reference, build_reference, initial_pose
from firmware_model.supervisor import NO_REQUESTS, Mode, OperatorRequests, State
from hil_sim.config import RunConfig
from hil_sim.errors import SimError
from hil_sim.metrics import tracking_section, wrap_angle
from hil_sim.plants import BusPlant, EmulatedPlant, IdealPlant, ProcessEmulatedPlant
from hil_sim.scheduler import FixedRateScheduler, LockstepScheduler
from hil_sim.timing import timing_section
from hil_sim.trace import TraceWriter

_NAN = math.nan
START_REQUEST = OperatorRequests(arm=True, mode=Mode.AUTO)


@dataclass(frozen=True, slots=True)
class RunOptions:
    """How to run: plant, clock, bus, where to write, what to show."""

    plant: str = "realistic"
    clock: str = "wall"
    bus: str = "virtual"
    out_dir: Path = field(default_factory=lambda: Path("runs") / "latest")
    progress: bool = True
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


@dataclass(slots=True)
class RunResult:
    """A finished run: its report (as written) and the run directory."""

    report: dict[str, Any]
    out_dir: Path


def load_reference(config: RunConfig) -> Reference:
    """The scenario's reference sampled at the controller period (reads a CSV file if asked)."""
    sc = config.scenario
    text = None
    if sc.kind == "csv":
        try:
            text = Path(sc.csv_path).read_text(encoding="utf-8")
        except OSError as exc:
            from firmware_model.errors import ParameterError

            raise ParameterError([("scenario.csv_path", f"cannot read {sc.csv_path!r}: {exc}")]) from exc
    return build_reference(sc, config.controller.period_s, csv_text=text)


class _Progress:
    """A live one-line progress display on stderr, at most a few updates a second."""

    def __init__(self, enabled: bool, total_cycles: int, label: str) -> None:
        self.enabled = enabled and total_cycles > 0
        self.total = total_cycles
        self.label = label
        self._next = 0.0

    def update(self, k: int, t_s: float, state: str, law: str, pos_err: float, xte: float) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + 0.25
        pct = min(100.0, 100.0 * k / self.total)
        sys.stderr.write(f"\r{self.label} [{pct:5.1f}%] t={t_s:7.2f}s {state:<8} {law:<13} "
                         f"pos_err={pos_err:8.4f} m  xte={xte:8.4f} m ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run(config: RunConfig, options: RunOptions) -> RunResult:
    """Run the firmware loop against the chosen plant and write the outputs.

    Raises
    ------
    ParameterError
        A bad configuration (reference cannot be built, bad poles ...).
    SimError
        A bad option combination.
    """
    if options.plant not in ("ideal", "realistic", "robot"):
        raise SimError(f"unknown plant {options.plant!r} (ideal, realistic, robot)")
    if options.plant == "robot" and options.clock != "wall":
        raise SimError("a robot on a bus runs in wall time only")
    if options.clock not in ("sim", "wall"):
        raise SimError(f"unknown clock {options.clock!r} (sim, wall)")
    out_dir = Path(options.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    period = config.controller.period_s
    reference = load_reference(config)
    start = initial_pose(config.scenario, reference)
    loop = FirmwareLoop(config.robot, config.controller, config.failsafe, reference, start,
                        estimator_cfg=config.estimator, scenario_cfg=config.scenario)

    scheduler: LockstepScheduler | FixedRateScheduler
    if options.clock == "sim":
        scheduler = LockstepScheduler(period)
    else:
        scheduler = FixedRateScheduler(period, config.loop)
    plant: IdealPlant | EmulatedPlant | BusPlant
    in_process = options.bus == "virtual" or options.bus.startswith("virtual:")
    if options.plant == "ideal":
        plant = IdealPlant(config.robot, start)
    elif options.plant == "robot":
        plant = BusPlant(config, options.bus, out_dir, clock=scheduler.now_s)
    elif in_process:
        plant = EmulatedPlant(config, options.bus, start, out_dir, lockstep=options.clock == "sim",
                              clock=scheduler.now_s)
    elif options.clock == "sim":
        raise SimError(f"--clock sim needs the in-process bus (virtual); {options.bus!r} crosses "
                       "processes, whose clocks cannot be stepped together: use --clock wall")
    else:
        plant = ProcessEmulatedPlant(config, options.bus, out_dir, clock=scheduler.now_s)
    remote = isinstance(plant, ProcessEmulatedPlant)
    truth_known = not isinstance(plant, BusPlant) or remote
    if options.clock == "wall" and not isinstance(plant, IdealPlant):
        plant.start(time.monotonic())
        if not plant.wait_ready(20.0):
            plant.close()
            raise SimError(f"no heartbeat from both drives on {options.bus!r} within 20 s "
                           "(is the emulator or the robot on that bus?)")
    # Cycles: the reference plus room for arming; a hard cap if AUTO never starts.
    arming_cycles = math.ceil((config.failsafe.arming_timeout_s + 0.5) / period)
    max_cycles = reference.n_steps + arming_cycles + 2
    if options.max_duration_s is not None:
        max_cycles = max(1, math.ceil(options.max_duration_s / period))
    bridge, endpoint = _open_gcs(config, options, loop, out_dir)
    stop = threading.Event()
    restore_signals = _stop_on_signals(stop)
    script = sorted(options.operator_script, key=lambda item: item[0])
    next_request = [0]
    t_first: list[float] = []
    progress = _Progress(options.progress, reference.n_steps,
                         f"difftrack {options.plant}/{options.clock}")

    pos_err: list[float] = []
    xte: list[float] = []
    head_err: list[float] = []
    est_pos_err: list[float] = []
    est_xte: list[float] = []
    est_head_err: list[float] = []
    events: list[dict[str, object]] = []
    peak_cmd = [0.0]
    peak_demand = [0.0]
    t_auto: list[float] = []
    trace = TraceWriter(out_dir / "trace.csv")
    buffered: list[list[object]] = []

    def cycle(now_s: float, k: int) -> bool:
        feedback = plant.sense(now_s)
        true_x1, true_x2, true_th = plant.true_pose
        actual_l, actual_r = plant.wheel_speeds_radps
        if not t_first:
            t_first.append(now_s)
        requests = NO_REQUESTS
        i = next_request[0]
        if i < len(script) and now_s - t_first[0] >= script[i][0] - 1e-9:
            requests = script[i][1]
            next_request[0] = i + 1
        if bridge is None:
            out = loop.step(LoopInputs(now_s, feedback, scheduler.consecutive_overruns, requests=requests))
        else:
            requests = _merge_requests(requests, bridge.before_step(now_s))
            out = loop.step(LoopInputs(now_s, feedback, scheduler.consecutive_overruns,
                                       bridge.gcs_heartbeat_time_s, bridge.guided_time_s, requests,
                                       bridge.guided))
            bridge.after_step(out, feedback)
        plant.act(now_s, out.drive_action, out.wheel_cmd_radps)
        st = out.status
        log = scheduler.timing
        if log is not None:
            log.note_sensor_age(st.sensor_age_s)
            if out.wheel_cmd_radps is not None:
                log.note_command_sent(scheduler.now_s() if options.clock == "wall" else now_s)
        for ev in out.events:
            record = ev.as_dict()
            record["time_s"] = float(record["time_s"]) - t_first[0]  # type: ignore[arg-type]
            events.append(record)
        if st.ref_k >= 0 and not truth_known:
            # No truth on a real robot: the estimated errors go to the report instead.
            est_pos_err.append(math.hypot(st.x1_est_m - st.x1d_m, st.x2_est_m - st.x2d_m))
            est_xte.append(loop.reference.cross_track_error(st.x1_est_m, st.x2_est_m, st.ref_k))
            est_head_err.append(wrap_angle(st.theta_est_rad - st.thetad_rad))
        if st.ref_k >= 0 and truth_known and not remote:
            pe = math.hypot(true_x1 - st.x1d_m, true_x2 - st.x2d_m)
            ct = loop.reference.cross_track_error(true_x1, true_x2, st.ref_k)
            pos_err.append(pe)
            xte.append(ct)
            head_err.append(wrap_angle(true_th - st.thetad_rad))
        else:
            pe = ct = _NAN
        if st.ref_k >= 0 and not t_auto:
            t_auto.append(now_s)
        if out.wheel_cmd_radps is not None:
            peak_cmd[0] = max(peak_cmd[0], abs(st.wheel_left_cmd_radps), abs(st.wheel_right_cmd_radps))
        peak_demand[0] = max(peak_demand[0], st.demanded_peak_radps)
        row = (st.k, now_s - t_first[0], st.law, true_x1, true_x2, true_th,
               st.x1_est_m, st.x2_est_m, st.theta_est_rad, st.x1d_m, st.x2d_m, st.thetad_rad,
               st.e1_full, st.e2_full, st.e1_comp, st.u1_mps, st.u2_radps,
               st.wheel_left_cmd_radps, st.wheel_right_cmd_radps, actual_l, actual_r,
               pe, ct, st.saturated, st.state.value, st.ref_k)
        if remote:
            buffered.append(list(row))  # the truth is filled in after the run
        else:
            trace.write(row)
        progress.update(max(st.ref_k, 0), now_s - t_first[0], st.state.value, st.law,
                        pe if pe == pe else 0.0, ct if ct == ct else 0.0)
        if stop.is_set() or (loop.reference_done and options.end_at_reference_end):
            return False
        # Stop early when arming failed, or the robot was disarmed or estopped.
        return not (options.stop_on_disarm and k > 0 and st.state in (State.DISARMED, State.ESTOP)
                    and next_request[0] >= len(script))

    wall_start = time.monotonic()
    try:
        timing_log = scheduler.run(cycle, max_cycles)
        # Leave the drives idle at the end (a real robot is not left armed).
        plant.act(scheduler.now_s(), _disarm_action(), None)
    finally:
        restore_signals()
        progress.done()
        plant.close()
        if endpoint is not None:
            endpoint.close()
        if remote:
            assert isinstance(plant, ProcessEmulatedPlant)
            for row in buffered:
                tx1, tx2, tth, twl, twr = plant.truth_at(float(row[1]) + t_first[0])  # type: ignore[arg-type]
                row[3:6] = [tx1, tx2, tth]
                row[19:21] = [twl, twr]
                ref_k = int(row[25])  # type: ignore[call-overload]
                if ref_k >= 0:  # this cycle was tracked
                    row[21] = math.hypot(tx1 - float(row[9]), tx2 - float(row[10]))  # type: ignore[arg-type]
                    row[22] = loop.reference.cross_track_error(tx1, tx2, ref_k)
                    pos_err.append(row[21])  # type: ignore[arg-type]
                    xte.append(row[22])  # type: ignore[arg-type]
                    head_err.append(wrap_angle(tth - float(row[11])))  # type: ignore[arg-type]
                trace.write(tuple(row))
        trace.close()
    wall_s = time.monotonic() - wall_start

    counters = loop.controller.counters()
    report: dict[str, Any] = {
        "scenario": config.scenario.kind,
        "controller": config.controller.law,
        "controller_improvements": [name for name in ("local_origin", "rejoin", "time_scaling")
                                    if config.controller.law == "paper"
                                    and getattr(config.controller, name)],
        "period_s": period,
        "steps": len(pos_err) if truth_known else len(est_pos_err),
        "plant": options.plant,
        "clock": options.clock,
        "bus": options.bus if options.plant != "ideal" else None,
        "seed": config.seed,
        "completed": loop.reference_done,
        "tracking": tracking_section(pos_err, xte, head_err, period) if truth_known else None,
        "estimated_tracking": (None if truth_known else
                               tracking_section(est_pos_err, est_xte, est_head_err, period)),
        "commutation": {"switches": counters.switches, "steps_full": counters.steps_full,
                        "steps_complementary": counters.steps_complementary,
                        "fallbacks": counters.fallbacks},
        "limits": {"saturated_steps": loop.saturated_steps, "peak_wheel_speed_radps": peak_cmd[0],
                   "peak_demanded_wheel_speed_radps": peak_demand[0],
                   "max_wheel_speed_radps": config.robot.max_wheel_speed_radps},
        "auto_start_s": t_auto[0] - t_first[0] if t_auto and t_first else None,
        "events": events,
        "trace_rows": trace.rows,
    }
    if not isinstance(plant, IdealPlant):
        report.update(plant.report())
        report["timing"] = timing_section(timing_log, command_intervals_s=plant.command_intervals_s(),
                                          watchdog_trips=plant.watchdog_trips())
    else:
        report["timing"] = timing_section(timing_log, command_intervals_s=None, watchdog_trips=None)
    report["timing"]["options"] = scheduler.options_report
    if options.clock == "wall":
        report["wall_time_s"] = wall_s
    if endpoint is not None and bridge is not None:
        report["mavlink"] = {"url": endpoint.cfg.url, "signing": endpoint.signing_enabled,
                             **endpoint.counters, "requests": bridge.requests_seen,
                             "param_changes": bridge.param_changes}
    report["config"] = config.as_dict()
    outputs = ["report.json", "trace.csv"]
    if not isinstance(plant, IdealPlant):
        outputs.append("can.log")
    if remote:
        outputs += ["emulator.log", "truth.csv", "emulator.json"]
    if endpoint is not None:
        outputs.append("telemetry.tlog")
    if options.plot:
        from hil_sim.plot import plot_run

        plot_run(out_dir / "trace.csv", out_dir / "plot.png", loop.reference, timing_log,
                 title=f"{config.scenario.kind}, T = {period} s, {options.plant} plant, {options.clock} clock")
        outputs.append("plot.png")
    report["outputs"] = outputs
    write_report(report, out_dir / "report.json")
    return RunResult(report, out_dir)


def _open_gcs(config: RunConfig, options: RunOptions, loop: FirmwareLoop,
              out_dir: Path) -> tuple[Any, Any]:
    """The MAVLink endpoint and its bridge to the loop, or (None, None) without ``--mavlink``."""
    if options.mavlink is None:
        return None, None
    from hil_sim.gcs import GcsBridge
    from link.mavlink import MavlinkEndpoint, ParameterTable, SectionStore

    cfg = replace(config.mavlink, url=options.mavlink)
    store = SectionStore({"controller": config.controller, "robot": config.robot,
                          "failsafe": config.failsafe})
    endpoint = MavlinkEndpoint(cfg, ParameterTable.from_sections(store.sections), apply_params=store.apply,
                               tlog_path=out_dir / "telemetry.tlog")
    return GcsBridge(endpoint, store, loop), endpoint


def _merge_requests(a: OperatorRequests, b: OperatorRequests) -> OperatorRequests:
    """One cycle's requests from the script and the ground station together."""
    if a is NO_REQUESTS:
        return b
    return OperatorRequests(arm=a.arm or b.arm, disarm=a.disarm or b.disarm,
                            mode=b.mode if b.mode is not None else a.mode,
                            estop=a.estop or b.estop, estop_reset=a.estop_reset or b.estop_reset)


def _stop_on_signals(stop: threading.Event) -> Any:
    """SIGINT/SIGTERM end the run at the next cycle (outputs still written); returns the undo."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}

    def undo() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return undo


def _disarm_action() -> Any:
    from firmware_model.supervisor import DriveAction

    return DriveAction.DISARM


def _json_clean(value: Any) -> Any:
    """Replace non-finite floats by ``None`` (JSON has no NaN) and tuples by lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    return value


def write_report(report: dict[str, Any], path: Path) -> None:
    """Write ``report.json`` (strict JSON: NaN and infinity become null)."""
    path.write_text(json.dumps(_json_clean(report), indent=2, allow_nan=False) + "\n", encoding="utf-8")


def summary_table(report: dict[str, Any]) -> str:
    """A short human summary of a report (printed at the end of a run)."""
    tr = report["tracking"] or report["estimated_tracking"]
    est = "" if report["tracking"] else " (estimated: odometry)"
    rows = [
        ("scenario / controller", f"{report['scenario']} / {report['controller']}"
                                  + (f" + {', '.join(report['controller_improvements'])}"
                                     if report.get("controller_improvements") else "")
                                  + f", T = {report['period_s']} s"),
        ("plant / clock", f"{report['plant']} / {report['clock']}" + (f" on {report['bus']}" if report.get("bus") else "")),
        ("steps tracked", f"{report['steps']}" + ("" if report["completed"] else "  (NOT completed)")),
        ("position error rms / max / final" + est, f"{tr['rms_position_error_m']:.4g} / {tr['max_position_error_m']:.4g} / "
                                             f"{tr['final_position_error_m']:.4g} m"),
        ("cross-track rms / max / final" + est, f"{tr['rms_cross_track_error_m']:.4g} / {tr['max_cross_track_error_m']:.4g} / "
                                          f"{tr['final_cross_track_error_m']:.4g} m"),
        ("heading error rms" + est, f"{tr['rms_heading_error_rad']:.4g} rad"),
        ("law switches (full / comp steps)", f"{report['commutation']['switches']} "
                                             f"({report['commutation']['steps_full']} / {report['commutation']['steps_complementary']})"),
        ("saturated steps / peak wheel", f"{report['limits']['saturated_steps']} / "
                                         f"{report['limits']['peak_wheel_speed_radps']:.3g} rad/s"),
    ]
    if "can" in report:
        c = report["can"]
        rows.append(("CAN tx / rx / rejected / unknown",
                     f"{c['frames_tx']} / {c['frames_rx']} / {c['frames_rejected']} / {c['frames_unknown']}"))
    t = report.get("timing", {})
    if report["clock"] == "wall" and t.get("lateness_p99_s") is not None:
        rows.append(("timing: overruns / lateness p50 / p99 / max",
                     f"{t['overruns']} / {1e3 * t['lateness_p50_s']:.3f} / {1e3 * t['lateness_p99_s']:.3f} / "
                     f"{1e3 * t['lateness_max_s']:.3f} ms"))
    if t.get("watchdog_trips") is not None:
        rows.append(("drive watchdog trips", str(t["watchdog_trips"])))
    failsafes = [e for e in report["events"] if e["to"] in ("FAILSAFE", "ESTOP")]
    rows.append(("events (failsafes)", f"{len(report['events'])} ({len(failsafes)})"))
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {name:<{width}}  {value}" for name, value in rows)


def run_and_report(config: RunConfig, options: RunOptions) -> int:
    """Run, print the summary table and where the outputs are; the exit code."""
    from firmware_model.errors import ParameterError

    try:
        result = run(config, options)
    except ParameterError as exc:
        print("difftrack: invalid configuration:", file=sys.stderr)
        for key, msg in exc.violations:
            print(f"  {key}: {msg}", file=sys.stderr)
        return 2
    except SimError as exc:
        print(f"difftrack: {exc}", file=sys.stderr)
        return 2
    print(summary_table(result.report))
    print(f"  outputs: {result.out_dir}/ ({', '.join(result.report['outputs'])})")
    return 0 if result.report["completed"] else 1
