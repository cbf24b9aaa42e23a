"""``report.json``: the typed record of a run, how it is written, and its summary table.

:class:`RunReport` and its sections are ``TypedDict`` records, so that what
crosses the file boundary has one declared shape: writers and readers (the
runner here, the bench's tables and campaign) are checked against it by
mypy. Keys marked ``NotRequired`` appear only when their part ran (a CAN
bus, an emulator, a ground station, a wall clock).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, NotRequired, TypedDict

from link.busload import BusLoadSection


class TrackingSection(TypedDict):
    """Tracking errors over the tracked steps (:func:`link.runtime.metrics.tracking_section`)."""

    rms_position_error_m: float
    max_position_error_m: float
    final_position_error_m: float
    rms_cross_track_error_m: float
    max_cross_track_error_m: float
    final_cross_track_error_m: float
    rms_heading_error_rad: float
    settling_time_s: float | None


class CommutationSection(TypedDict):
    """The controller's law counters (Eq. (17) for the paper's)."""

    switches: int
    steps_full: int
    steps_complementary: int
    fallbacks: int


class LimitsSection(TypedDict):
    """Wheel limits: how often and how hard they bit."""

    saturated_steps: int
    peak_wheel_speed_radps: float
    peak_demanded_wheel_speed_radps: float
    max_wheel_speed_radps: float | None
    #: Set when the limits clipped most steps in AUTO (the gains too fast for the period).
    warning: str | None


#: One supervisor transition (or refusal), its time from the run's first cycle
#: (the functional form: "from" is a Python keyword).
EventRecord = TypedDict("EventRecord", {
    "time_s": float, "from": str, "to": str, "reason": str, "triggers": list[str]})


class SampleSyncSummary(TypedDict):
    """The report's ``timing.sample_sync``: what the phase lock did in a run."""

    mode: str
    applied: bool
    detail: str
    stream_period_s: float | None
    modulus_s: float | None
    locked: bool
    locked_at_s: float | None
    cycles_locked: int
    observations: int
    shift_s: float
    target_phase_s: float | None
    expected_age_s: float | None
    slewed_s: float
    largest_step_s: float


class DelaySection(TypedDict):
    """Sample-to-actuation delay of a run, from both CAN logs (the bench's :mod:`hil_sim.latency_probe`).

    ``sensor_leg``: encoder sample -> the cycle that used it started;
    ``actuation_leg``: cycle start -> the drive applied its setpoint; ``total``:
    sample -> applied. Times on the drives' side are resolved to ``resolution_s``.
    """

    cycles_measured: int
    resolution_s: float
    sensor_leg_p50_s: float | None
    sensor_leg_p99_s: float | None
    sensor_leg_max_s: float | None
    actuation_leg_p50_s: float | None
    actuation_leg_p99_s: float | None
    actuation_leg_max_s: float | None
    total_p50_s: float | None
    total_p99_s: float | None
    total_max_s: float | None


class TimingSummary(TypedDict):
    """The loop's side of ``timing`` (:meth:`link.runtime.timing.TimingLog.summary`)."""

    clock: str
    period_s: float
    cycles: int
    overruns: int
    skipped_slots: int
    lateness_p50_s: float | None
    lateness_p99_s: float | None
    lateness_p999_s: float | None
    lateness_max_s: float | None
    compute_p50_s: float | None
    compute_p99_s: float | None
    sensor_age_p50_s: float | None
    sensor_age_p99_s: float | None
    sensor_age_max_s: float | None
    late_threshold_s: float
    late_cycles: int
    late_first_s: float | None
    late_last_s: float | None
    late_worst_s: float | None
    late_worst_at_s: float | None
    late_at_s: list[float]


class TimingSection(TimingSummary):
    """The report's ``timing``: the loop's figures, the drives' side where known, OS options, the bus."""

    command_interval_p50_s: float | None
    command_interval_p99_abs_error_s: float | None
    watchdog_trips: int | None
    sample_sync: NotRequired[SampleSyncSummary]
    sample_to_actuation: NotRequired[DelaySection]
    bus_load: NotRequired[BusLoadSection]
    options: NotRequired[dict[str, dict[str, object]]]


class CanSection(TypedDict):
    """Frames through the drive client and its log."""

    frames_tx: int
    frames_rx: int
    frames_rejected: int
    frames_unknown: int
    frames_echo: int
    send_errors: int
    setpoints_invalid: int
    #: Receive calls that raised, error frames skipped, frames too old to refresh feedback.
    rx_errors: int
    error_frames: int
    frames_stale: int
    #: Setpoints for our drives that we did not send (another master), heartbeats of a second drive
    #: on one of our node ids.
    foreign_commands: int
    duplicate_heartbeats: int
    log_records: int
    log_write_errors: int
    data_bytes_tx: NotRequired[int]
    data_bytes_rx: NotRequired[int]
    wire_bits_tx: NotRequired[int]
    wire_bits_rx: NotRequired[int]
    traffic_span_s: NotRequired[float]


class RunStatus(TypedDict):
    """What happened (:func:`link.runtime.outcome.run_status`): one outcome, its reason, its exit code."""

    outcome: str
    reason: str
    #: The stable names of the failsafe triggers behind ``reason`` (``heartbeat_lost_right``), in the
    #: supervisor's order; empty when no trigger stopped the robot.
    triggers: list[str]
    exit_code: int
    #: Fraction of the reference's steps reached (the re-timed step with time scaling).
    progress: float
    tracked_steps: int
    reference_steps: int


class ReferenceSection(TypedDict):
    """What the loop followed: the scenario's reference, or an uploaded mission."""

    label: str
    steps: int
    mission: bool


class GeometrySection(TypedDict):
    """A geometry and its standard deviations (0 where not estimated)."""

    wheel_radius_left_m: float
    wheel_radius_right_m: float
    track_width_m: float
    sigma_left_m: float
    sigma_right_m: float
    sigma_track_m: float


class GyroSection(TypedDict):
    """``localisation.gyro``: the yaw-rate gyro's samples and heading increments, and the bias learnt."""

    samples: int
    fused: int
    rejected: int
    restarts: int
    nis_mean: float | None
    bias_radps: float
    bias_sigma_radps: float


class LocalisationSection(TypedDict):
    """``report.json``'s ``localisation``: what the fusion did (:mod:`link.runtime.localisation_report`)."""

    received: int
    fused: int
    rejected: int
    late: int
    too_old: int
    invalid: int
    frames_aligned: int
    nis_mean: float | None
    innovation_rms_m: float | None
    max_innovation_m: float
    last_fused_s: float | None
    position_sigma_m: float
    heading_sigma_rad: float
    geometry_start: GeometrySection
    geometry: GeometrySection
    gyro: NotRequired[GyroSection]
    sources: NotRequired[dict[str, dict[str, object]]]


class CalibrationSection(TypedDict):
    """``calibration``: the bench's check of a run's geometry estimates against the emulated robot's truth.

    Written by the bench (``calibration_fit = true``, :mod:`hil_sim.calibration_observer`):
    ``difftrack calibrate``'s fit of the run's CAN log and true pose, the
    fusion's own estimate when it learnt one, and each one's relative error
    against the true geometry (estimate / true - 1).
    """

    true: GeometrySection
    fit: GeometrySection
    fit_left_error: float
    fit_right_error: float
    fit_track_error: float
    online_left_error: float | None
    online_right_error: float | None
    online_track_error: float | None
class CommandsSection(TypedDict):
    """``report.json``'s ``commands`` (the bench's): the wheel commands' second difference while tracking."""

    second_difference_p50_radps: float | None
    second_difference_p99_radps: float | None
    second_difference_max_radps: float | None
    second_difference_p99_one_law_radps: float | None
    second_differences: int
    after_s: float


class GeometryErrorSection(TypedDict):
    """``report.json``'s ``geometry_error`` (the bench's, with fusion on): learnt over true geometry, less 1."""

    wheel_radius_left: float
    wheel_radius_right: float
    wheel_radius_worst: float
    track_width: float
    track_width_abs: float


class RunReport(TypedDict):
    """Everything ``report.json`` holds, in the order it is written."""

    scenario: str
    controller: str
    controller_improvements: list[str]
    period_s: float
    steps: int
    plant: str
    clock: str
    bus: str | None
    seed: int | None
    completed: bool
    status: RunStatus
    reference: ReferenceSection
    tracking: TrackingSection | None
    estimated_tracking: TrackingSection
    commutation: CommutationSection
    limits: LimitsSection
    auto_start_s: float | None
    events: list[EventRecord]
    trace_rows: int
    trace_write_errors: int
    can: NotRequired[CanSection]
    preflight: NotRequired[dict[str, Any]]
    emulator: NotRequired[dict[str, Any]]
    faulty_bus: NotRequired[dict[str, Any]]
    emulator_exit_code: NotRequired[int | None]
    timing: TimingSection
    wall_time_s: NotRequired[float]
    mavlink: NotRequired[dict[str, Any]]
    localisation: NotRequired[LocalisationSection]
    recording: NotRequired[dict[str, Any]]
    calibration: NotRequired[CalibrationSection]
    commands: NotRequired[CommandsSection]
    geometry_error: NotRequired[GeometryErrorSection]
    config: dict[str, Any]
    outputs: list[str]


def _json_clean(value: Any) -> Any:
    """Replace non-finite floats by ``None`` (JSON has no NaN) and tuples by lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    return value


def write_json(doc: Any, path: Path) -> None:
    """Write strict JSON (NaN and infinity become null), atomically: a temporary file, then rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(_json_clean(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def write_report(report: RunReport, path: Path) -> None:
    """Write ``report.json`` (strict JSON, atomically)."""
    write_json(report, path)


def read_report(path: Path) -> RunReport:
    """Read a ``report.json`` back."""
    doc: RunReport = json.loads(Path(path).read_text(encoding="utf-8"))
    return doc


def _tracking_rows(tr: TrackingSection, tag: str) -> list[tuple[str, str]]:
    return [
        ("position error rms / max / final" + tag,
         f"{tr['rms_position_error_m']:.4g} / {tr['max_position_error_m']:.4g} / {tr['final_position_error_m']:.4g} m"),
        ("cross-track rms / max / final" + tag,
         f"{tr['rms_cross_track_error_m']:.4g} / {tr['max_cross_track_error_m']:.4g} / "
         f"{tr['final_cross_track_error_m']:.4g} m"),
        ("heading error rms" + tag, f"{tr['rms_heading_error_rad']:.4g} rad"),
    ]


_OUTCOME_WORDS = {"completed": "completed", "failsafe": "stopped by a failsafe",
                  "operator": "stopped by the operator", "duration": "stopped at the duration cap",
                  "time_cap": "stopped at the run's time cap"}


def status_line(status: RunStatus) -> str:
    """``completed: the reference's end was reached; 100.0 % of 400 steps (exit 0)``.

    A failsafe's triggers by their stable names first: ``stopped by a
    failsafe [heartbeat_lost_right]: right drive heartbeat ...``.
    """
    reason = status["reason"].removeprefix("failsafe: ")
    names = status.get("triggers") or []  # a report written before the names were kept has none
    return (f"{_OUTCOME_WORDS.get(status['outcome'], status['outcome'])}"
            + (f" [{', '.join(names)}]" if names else "") + f": {reason}; "
            f"{100.0 * status['progress']:.1f} % of {status['reference_steps']} steps (exit {status['exit_code']})")


def summary_table(report: RunReport) -> str:
    """A short human summary of a report (printed at the end of a run).

    With the truth (bench runs) both the true errors and the firmware's own
    estimate are shown; without (a robot), the estimate alone, labelled.
    """
    improvements = report["controller_improvements"]
    rows = [
        ("status", status_line(report["status"])),
        ("reference / controller", f"{report['reference']['label']} / {report['controller']}"
                                   + (f" + {', '.join(improvements)}" if improvements else "")
                                   + f", T = {report['period_s']} s"),
        ("plant / clock", f"{report['plant']} / {report['clock']}"
                          + (f" on {report['bus']}" if report.get("bus") else "")),
        ("steps tracked", f"{report['steps']}"),
    ]
    if report["steps"] == 0:
        rows.append(("tracking errors", "nothing was tracked"))
    else:
        if report["tracking"] is not None:
            rows += _tracking_rows(report["tracking"], "")
        loc = report.get("localisation")
        rows += _tracking_rows(report["estimated_tracking"], f" (estimated: {'fused' if loc else 'odometry'})")
        if loc:
            g = loc["geometry"]
            rows.append(("external poses fused / rejected / too late / received",
                         f"{loc['fused']} / {loc['rejected']} / {loc['too_old']} / {loc['received']}; geometry "
                         f"learnt r {g['wheel_radius_left_m']:.5g} / {g['wheel_radius_right_m']:.5g} m, "
                         f"b {g['track_width_m']:.5g} m"))
    com, lim = report["commutation"], report["limits"]
    rows += [
        ("law switches (full / comp steps)",
         f"{com['switches']} ({com['steps_full']} / {com['steps_complementary']})"),
        ("saturated steps / peak wheel",
         f"{lim['saturated_steps']} / {lim['peak_wheel_speed_radps']:.3g} rad/s"),
    ]
    if lim.get("warning"):
        rows.append(("WARNING: wheel limits", str(lim["warning"])))
    if "can" in report:
        c = report["can"]
        rows.append(("CAN tx / rx / rejected / unknown",
                     f"{c['frames_tx']} / {c['frames_rx']} / {c['frames_rejected']} / {c['frames_unknown']}"))
    t = report["timing"]
    if report["clock"] == "wall" and t["lateness_p99_s"] is not None:
        rows.append(("timing: overruns / lateness p50 / p99 / max",
                     f"{t['overruns']} / {1e3 * (t['lateness_p50_s'] or 0.0):.3f} / "
                     f"{1e3 * t['lateness_p99_s']:.3f} / {1e3 * (t['lateness_max_s'] or 0.0):.3f} ms"))
        rows.append(_late_row(t))
    rows += _delay_rows(t, wall=report["clock"] == "wall")
    if t["watchdog_trips"] is not None:
        rows.append(("drive watchdog trips", str(t["watchdog_trips"])))
    failsafes = [e for e in report["events"] if e["to"] in ("FAILSAFE", "ESTOP")]
    rows.append(("events (failsafes)", f"{len(report['events'])} ({len(failsafes)})"))
    if report["trace_write_errors"]:
        rows.append(("trace rows not written", str(report["trace_write_errors"])))
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {name:<{width}}  {value}" for name, value in rows)


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.3f}"


def _late_row(t: TimingSection) -> tuple[str, str]:
    """How many cycles started late, when, and the worst one."""
    name = f"late cycles (> {_ms(t['late_threshold_s'])} ms, {100 * t['late_threshold_s'] / t['period_s']:g} % of T)"
    n = t["late_cycles"]
    if n == 0 or t["late_worst_s"] is None:
        return name, "0"
    when = (f"at {t['late_first_s']:.2f} s" if n == 1
            else f"from {t['late_first_s']:.2f} to {t['late_last_s']:.2f} s")
    return name, (f"{n} of {t['cycles']}, {when}; worst {_ms(t['late_worst_s'])} ms late at "
                  f"{t['late_worst_at_s']:.2f} s")


def _delay_rows(t: TimingSection, *, wall: bool) -> list[tuple[str, str]]:
    """Sensor age, the phase lock, the sample-to-actuation delay and the bus load, where known."""
    rows: list[tuple[str, str]] = []
    if wall and t["sensor_age_p99_s"] is not None:
        rows.append(("sensor age at compute p50 / p99 / max",
                     f"{_ms(t['sensor_age_p50_s'])} / {_ms(t['sensor_age_p99_s'])} / "
                     f"{_ms(t['sensor_age_max_s'])} ms"))
    sync = t.get("sample_sync")
    if wall and sync is not None:
        state = (f"locked (grid shifted {_ms(sync['shift_s'])} ms, {sync['cycles_locked']} cycles locked)"
                 if sync["locked"] else sync["detail"])
        rows.append((f"sample sync ({sync['mode']})", state))
    delay = t.get("sample_to_actuation")
    if delay is not None and delay["total_p50_s"] is not None:
        rows.append(("sample-to-actuation p50 / p99 / max",
                     f"{_ms(delay['total_p50_s'])} / {_ms(delay['total_p99_s'])} / {_ms(delay['total_max_s'])} ms"
                     f" ({delay['cycles_measured']} cycles, {_ms(delay['resolution_s'])} ms resolution)"))
    load = t.get("bus_load")
    if load is not None and load["total_fraction"] is not None:
        text = (f"{100 * (load['tx_fraction'] or 0.0):.1f} / {100 * (load['rx_fraction'] or 0.0):.1f} / "
                f"{100 * load['total_fraction']:.1f} % of {load['bitrate_bps'] / 1e6:g} Mbit/s (worst-case stuffing)")
        if load["warning"] is not None:
            text += f"  WARNING: {load['warning']}"
        rows.append(("CAN bus load tx / rx / total", text))
    return rows
