"""The figures of one case, from its outputs: failsafe, stop, resume, tracking, checks.

Definitions (also in ``bench/faults.md``)
-----------------------------------------
fault instant ``t_f``
    The configured start of the fault window (run time); for a fault at a
    rate, the first failsafe event (the moment the fault became a stop).
failsafe
    The first supervisor transition from HOLD/AUTO/GUIDED to FAILSAFE,
    DISARMED or ESTOP whose reason is a failsafe, at or after ``t_f``;
    ``detection_s`` = its time - ``t_f``.
zero wheel speed
    Both emulated wheels below :data:`~hil_sim.campaign.cases.ZERO_RADPS`
    (true speeds, sampled at every encoder frame, 10 ms), from the first
    such sample after which they stay below until the operator next asks
    for motion; ``latency_s`` = that time - ``t_f``.
bounds
    ``issue``: the timeout of the stopping mechanism + 2T (issue 8's
    acceptance). ``physical``: the same plus ``w_max / a``, where ``w_max``
    is the fastest wheel speed between ``t_f`` and the stop and ``a`` the
    slower of the controller's stop ramp (``robot.max_wheel_accel_radps2``)
    and the drive's coast-down (``emulator.idle_decel_turns_per_s2``): no
    stop, however early, takes less than ``w_max / a``; plus, where the
    fault delays frames, the longest delay of the frames carrying the stop.
resumed
    The first entry into AUTO after the stop, and whether tracking then
    ran for at least 1 s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from hil_sim.campaign.cases import LANE_HALF_WIDTH_M, ZERO_RADPS, Case, resolve_timeout
from hil_sim.config import RunConfig

_MOVING_STATES = ("HOLD", "AUTO", "GUIDED")
_STOPPED_STATES = ("FAILSAFE", "DISARMED", "ESTOP")
_MOTION_ENTRIES = ("ARMING", "AUTO", "GUIDED")
_TRACKING_KEYS = ("rms_position_error_m", "max_position_error_m", "rms_cross_track_error_m",
                  "max_cross_track_error_m")

Truth = Sequence[tuple[float, ...]]  # (t_s, x1, x2, theta, wheel_left, wheel_right)


def failsafe_events(events: Sequence[dict[str, Any]], after_s: float = -math.inf) -> list[dict[str, Any]]:
    """Supervisor failsafes (from a moving state, reason ``failsafe...``) at or after ``after_s``."""
    return [e for e in events if e["from"] in _MOVING_STATES and e["to"] in _STOPPED_STATES
            and str(e["reason"]).startswith("failsafe") and e["time_s"] >= after_s - 1e-9]


def self_resumes(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Transitions into motion (ARMING, AUTO, GUIDED) that no operator request started."""
    return [e for e in events if e["to"] in _MOTION_ENTRIES and e["from"] != e["to"]
            and not str(e["reason"]).startswith(("operator", "armed:"))]


def motion_requests(actions: Sequence[dict[str, Any]], after_s: float) -> list[float]:
    """Times of operator requests that can start motion (arm, AUTO) after ``after_s``."""
    return [float(a["time_s"]) for a in actions if a["time_s"] > after_s + 1e-9
            and str(a["request"]).startswith(("arm", "mode AUTO"))]


def stop_time(truth: Truth, t_ref: float, t_until: float) -> tuple[float | None, float]:
    """``(t_zero, w_max)``: when the wheels reached zero for good before ``t_until``, and the peak on the way.

    ``t_zero`` is ``None`` when they were still turning at the last sample before ``t_until``.
    """
    window = [row for row in truth if t_ref - 1e-9 <= row[0] < t_until]
    if not window:
        return None, math.nan
    last_moving = None
    for i, row in enumerate(window):
        if abs(row[4]) >= ZERO_RADPS or abs(row[5]) >= ZERO_RADPS:
            last_moving = i
    if last_moving is None:
        return window[0][0], max(abs(window[0][4]), abs(window[0][5]))
    if last_moving == len(window) - 1:
        return None, max(max(abs(r[4]), abs(r[5])) for r in window)
    w_max = max(max(abs(r[4]), abs(r[5])) for r in window[:last_moving + 1])
    return window[last_moving + 1][0], w_max


def stop_decel_radps2(config: RunConfig) -> float:
    """The slower of the controller's stop ramp and the drive's coast-down, rad/s^2 at the wheel."""
    ramp = config.robot.max_wheel_accel_radps2
    coast = config.emulator.idle_decel_turns_per_s2
    rates = [r for r in (ramp, None if coast is None else coast * 2.0 * math.pi / config.drives.gear_ratio)
             if r is not None]
    return min(rates) if rates else math.inf


def _baseline_title(overrides: Sequence[str]) -> str:
    setup = [o for o in overrides if not o.startswith("scenario.")]
    return "baseline (no fault)" + (f", with {', '.join(f'`{o}`' for o in setup)}" if setup else "")


def fault_count(name: str, counts: dict[str, Any]) -> int:
    """How many times the report counted the injected fault ``name`` (see ``Case.counted``)."""
    if name == "gcs_suppressed":
        return int((counts.get("gcs") or {}).get("heartbeats_suppressed", 0))
    if name == "injected_overruns":
        return int(counts.get("injected_overruns") or 0)
    emu = counts.get("emulator_faults") or {}
    if name in emu:
        return int(emu[name])
    bus = counts.get("faulty_bus") or {}
    return int(bus.get(f"tx_{name}", 0)) + int(bus.get(f"rx_{name}", 0))


def _tracking(report: dict[str, Any] | None) -> dict[str, float | None]:
    tr = (report or {}).get("tracking") or {}
    return {k: tr.get(k) for k in _TRACKING_KEYS}


def _rows_equal(a: Sequence[dict[str, str]], b: Sequence[dict[str, str]]) -> bool:
    return len(a) == len(b) and all(x == y for x, y in zip(a, b))


def analyse(case: Case | None, config: RunConfig, result: dict[str, Any], report: dict[str, Any] | None,
            trace: Sequence[dict[str, str]], truth: Truth, baseline: dict[str, Any] | None) -> dict[str, Any]:
    """One row of the campaign table (plain data); ``pass`` is the verdict on the case's expectation.

    ``baseline`` holds the baseline's ``report`` and ``trace`` (``None`` for a baseline row).
    """
    period = config.controller.period_s
    events = (report or {}).get("events", [])
    actions = result.get("operator", [])
    row: dict[str, Any] = {
        "name": result["name"], "title": case.title if case else _baseline_title(result.get("overrides", [])),
        "kind": "process" if case is not None and case.process else "sim",
        "response": case.response if case else "tolerate",
        "expectation": case.expectation() if case else "no failsafe; completes; logs intact",
        "overrides": result.get("overrides", []), "note": case.note if case else "",
        "crashed": bool(result.get("crashed")), "error": result.get("error"),
        "completed": bool((report or {}).get("completed")),
    }
    checks: dict[str, bool] = {"no crash": not row["crashed"] and report is not None}
    logs = result.get("log_checks", {})
    checks["logs intact"] = bool(logs) and all(v.get("ok") for v in logs.values())
    row["log_check"] = logs
    wrong_resumes = self_resumes(events)
    checks["no motion without an operator request"] = not wrong_resumes
    row["self_resumes"] = wrong_resumes

    t_fault = case.start_s if case is not None else None
    all_fs = failsafe_events(events, t_fault if t_fault is not None else -math.inf)
    row["failsafes"] = len(failsafe_events(events))
    emu = (report or {}).get("emulator", {}) or {}
    trips = emu.get("watchdog_trips", [0, 0])
    row["watchdog_trips"] = int(sum(trips)) if isinstance(trips, list) else int(trips or 0)
    row["counts"] = {"can": (report or {}).get("can"), "faulty_bus": (report or {}).get("faulty_bus"),
                     "emulator_faults": emu.get("faults_injected"),
                     "emulator_frames_rejected": emu.get("frames_rejected")}
    for key in ("gcs", "injected_overruns"):
        if key in result:
            row["counts"][key] = result[key]
    if case is not None and case.counted is not None:
        name, minimum = case.counted
        row["fault_count"] = fault_count(name, row["counts"])
        checks[f"fault counted (>= {minimum})"] = row["fault_count"] >= minimum
    first = all_fs[0] if all_fs else None
    response = row["response"]
    if t_fault is None and first is not None:
        t_ref: float | None = first["time_s"]
    else:
        t_ref = t_fault
    detect_s = resolve_timeout(case.detect, config, case) if case is not None else None
    stop_timeout = resolve_timeout(case.stop_by, config, case) if case is not None and case.stop_by else detect_s
    if first is not None:
        row["failsafe"] = {"time_s": first["time_s"], "triggers": first["triggers"], "reason": first["reason"],
                           "detection_s": None if t_fault is None else first["time_s"] - t_fault,
                           "detect_timeout_s": detect_s,
                           "detect_bound_s": None if detect_s is None else detect_s + 2 * period}
    else:
        row["failsafe"] = None

    if response == "tolerate":
        checks["no failsafe"] = row["failsafes"] == 0 and row["watchdog_trips"] == 0
        checks["completes"] = row["completed"]
    if case is not None and case.triggers and all_fs:
        allowed = case.triggers
        bad = [e for e in all_fs if not all(t.startswith(allowed) for t in e["triggers"])]
        if response == "may_stop":
            checks["only allowed triggers"] = not bad
        else:
            checks["expected trigger"] = any(t.startswith(allowed) for t in first["triggers"])  # type: ignore[index]
    if response == "stop" and t_fault is not None and not (case is not None and case.process):
        checks["failsafe fired"] = first is not None
        if first is not None and detect_s is not None:
            checks["detected within timeout + 2T"] = first["time_s"] - t_fault <= detect_s + 2 * period + 1e-9

    row["stop"] = None
    if t_ref is not None and response in ("stop", "may_stop") and (response == "stop" or first is not None):
        motions = motion_requests(actions, t_ref)
        t_until = motions[0] if motions else math.inf
        t_zero, w_max = stop_time(truth, t_ref, t_until)
        base_timeout = 0.0 if t_fault is None else (stop_timeout or 0.0)
        decel = stop_decel_radps2(config)
        latency = None if t_zero is None else t_zero - t_ref
        issue_bound = base_timeout + 2 * period
        physical = issue_bound + (w_max / decel if math.isfinite(w_max) else 0.0)
        physical += case.transport_delay_s if case is not None else 0.0
        row["stop"] = {"t_ref_s": t_ref, "t_zero_s": t_zero, "latency_s": latency, "w_max_radps": w_max,
                       "timeout_s": base_timeout, "decel_radps2": decel,
                       "bound_issue_s": issue_bound, "bound_physical_s": physical,
                       "within_issue_bound": latency is not None and latency <= issue_bound + 1e-9,
                       "within_physical_bound": latency is not None and latency <= physical + 1e-9,
                       "held_until_s": None if not motions else t_until}
        if response == "stop" or first is not None:
            checks["zero wheel speed within bound"] = row["stop"]["within_physical_bound"]
        resume_auto = [e for e in events if e["to"] == "AUTO" and e["from"] != "AUTO"
                       and e["time_s"] > (t_zero if t_zero is not None else t_ref)]
        t_auto = resume_auto[0]["time_s"] if resume_auto else None
        tracked_after = 0
        if t_auto is not None:
            tracked_after = sum(1 for r in trace if float(r["t_s"]) >= t_auto and int(r["ref_k"]) >= 0)
        end = case.fault_end_s if case is not None else None
        row["resume"] = {"commanded_s": motions[0] if motions else None, "auto_s": t_auto,
                         "after_fault_end_s": None if t_auto is None or end is None else t_auto - end,
                         "tracked_s_after": tracked_after * period}
        checks["resumed on command"] = t_auto is not None and tracked_after * period >= 1.0
    else:
        row["resume"] = None

    tracking = _tracking(report)
    row["tracking"] = tracking
    if baseline is not None:
        row["baseline_tracking"] = _tracking(baseline.get("report"))
        base_trace = baseline.get("trace", [])
        if t_fault is not None:
            before = [r for r in trace if float(r["t_s"]) < t_fault]
            base_before = [r for r in base_trace if float(r["t_s"]) < t_fault]
            row["prefix_identical"] = _rows_equal(before, base_before)
            checks["identical to the baseline before the fault"] = row["prefix_identical"]
        if case is not None and case.identical:
            row["identical"] = _rows_equal(trace, base_trace)
            checks["trace identical to the baseline"] = row["identical"]
        elif response == "tolerate" and case is not None and not case.process:
            xte = tracking.get("max_cross_track_error_m")
            checks[f"within the {LANE_HALF_WIDTH_M:g} m lane"] = xte is not None and xte <= LANE_HALF_WIDTH_M
    row["checks"] = checks
    row["pass"] = all(checks.values())
    return row


def read_truth(path: str) -> list[tuple[float, ...]]:
    """``truth.csv`` rows as float tuples (empty when the file is missing)."""
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()[1:]
    except OSError:
        return []
    out: list[tuple[float, ...]] = []
    for line in lines:
        parts = line.split(",")
        if len(parts) == 6:
            out.append(tuple(float(p) for p in parts))
    return out
