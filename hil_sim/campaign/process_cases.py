"""The two wall-time cases: a process killed (SIGKILL, by pid) mid-path and restarted, over ``udp:PORT``.

``controller_restart``
    ``difftrack emulator`` runs throughout. Controller 1 arms and follows
    the path; once its trace shows reference step ``K`` it is killed. The
    drives' watchdog must stop the wheels. Controller 2 starts 1.5 s later
    and must come up DISARMED, see the drives' state (its first arming
    request is refused because of the latched watchdog error), send nothing
    that moves the robot, and move it only after the operator has cleared
    the errors and armed (then it resumes tracking).
``emulator_restart``
    One controller runs throughout; the emulator is killed at step ``K`` and
    a new one starts on the same bus 1 s later (drives that rebooted: IDLE,
    error 0, counters at zero). The controller must detect the loss (encoder
    / heartbeat staleness), ramp its command to zero, hold while the new
    drives report IDLE, and re-arm only on the operator's request.

The loaded, shared machine these run on can stall a process for tens of
milliseconds, so both widen the staleness limits (encoder 0.2 s, heartbeat
0.5 s, as the two-process udp test does); nothing they check depends on
the defaults. The log check of a killed process is a prefix check against
what its peer logged: records it had written must match, in order, and what
it never wrote (its unflushed buffer, and frames in flight at the kill) is
counted as ``lost_tail``.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hil_sim.campaign.analysis import (
    failsafe_events,
    motion_requests,
    read_truth,
    self_resumes,
    stop_decel_radps2,
    stop_time,
)
from hil_sim.campaign.cases import ZERO_RADPS, Case, quick_setup, resolve_timeout
from hil_sim.campaign.jsonfile import load_json
from hil_sim.campaign.logcheck import LogCheck, check_trace, compare, read_log, read_trace
from hil_sim.campaign.procs import Children, controller_argv, emulator_argv, free_udp_ports, max_ref_k, wait_until
from hil_sim.campaign.witness import FrameKey
from hil_sim.config import RunConfig, dump_toml, load_config

WALL_SETUP = ("failsafe.encoder_timeout_s=0.2", "failsafe.heartbeat_timeout_s=0.5")
_SET_AXIS_STATE, _SET_INPUT_VEL, _HEARTBEAT = 0x07, 0x0D, 0x01
_CLOSED_LOOP = 8


def _frames(path: Path) -> list[tuple[FrameKey, float]]:
    try:
        keys, stamps = read_log(path)
    except (OSError, ValueError):
        return []
    return list(zip(keys, stamps))


def moves_robot(key: FrameKey) -> bool:
    """A host frame that can make a drive move: Set_Axis_State(CLOSED_LOOP) or a nonzero Set_Input_Vel."""
    _, arb, ext, rtr, data = key
    cmd = arb & 0x1F
    if ext or rtr:
        return False
    if cmd == _SET_AXIS_STATE and len(data) >= 4:
        return int(struct.unpack_from("<I", data)[0]) == _CLOSED_LOOP
    if cmd == _SET_INPUT_VEL and len(data) >= 4:
        vel = struct.unpack_from("<f", data)[0]
        return not (vel == 0.0)
    return False


def heartbeats(frames: list[tuple[FrameKey, float]], *, sent: bool) -> list[tuple[float, int, int, int]]:
    """``(t, node, axis_state, axis_error)`` of the heartbeats in a log (sent or received ones)."""
    out = []
    for key, t in frames:
        is_rx, arb, ext, rtr, data = key
        if is_rx != (not sent) or ext or rtr or (arb & 0x1F) != _HEARTBEAT or len(data) < 5:
            continue
        out.append((t, arb >> 5, data[4], int(struct.unpack_from("<I", data)[0])))
    return out


def _config(out_dir: Path, quick: bool) -> tuple[Path, RunConfig, list[str]]:
    overrides = [*quick_setup(quick), *WALL_SETUP]
    config = load_config(None, overrides)
    path = out_dir / "run-config.toml"
    path.write_text(dump_toml(config), encoding="utf-8")
    return path, config, overrides


def _tracebacks(*texts: str) -> int:
    return sum(t.count("Traceback (most recent call last)") for t in texts)


def _base_row(case: Case, overrides: list[str]) -> dict[str, Any]:
    return {"name": case.name, "title": case.title, "kind": "process", "response": case.response,
            "expectation": _expectation(case), "overrides": overrides, "note": case.note,
            "crashed": False, "error": None, "completed": False, "failsafe": None, "stop": None,
            "resume": None, "tracking": {}, "watchdog_trips": 0, "counts": {}, "log_check": {}}


def _expectation(case: Case) -> str:
    if case.name == "controller_restart":
        return ("drives' watchdog stops the wheels within bound; the new controller comes up DISARMED, sees "
                "the latched drive errors, moves nothing until cleared and armed; resumes")
    return ("`encoder_stale*` within `failsafe.encoder_timeout_s` + 2T, command ramped to zero; new drives "
            "detected (heartbeat gap, IDLE); holds; re-arms only on command; resumes")


def _stop_row(truth: Sequence[tuple[float, ...]], t_ref: float, t_until: float, timeout_s: float,
              config: RunConfig, *, allowance_s: float = 0.0) -> dict[str, Any]:
    period = config.controller.period_s
    t_zero, w_max = stop_time(truth, t_ref, t_until)
    latency = None if t_zero is None else t_zero - t_ref
    issue = timeout_s + 2 * period
    physical = issue + (w_max / stop_decel_radps2(config) if math.isfinite(w_max) else 0.0) + allowance_s
    return {"t_ref_s": t_ref, "t_zero_s": t_zero, "latency_s": latency, "w_max_radps": w_max,
            "timeout_s": timeout_s, "decel_radps2": stop_decel_radps2(config), "bound_issue_s": issue,
            "bound_physical_s": physical, "lateness_allowance_s": allowance_s,
            "within_issue_bound": latency is not None and latency <= issue + 1e-9,
            "within_physical_bound": latency is not None and latency <= physical + 1e-9,
            "held_until_s": None if not math.isfinite(t_until) else t_until}


def _tx(frames: list[tuple[FrameKey, float]]) -> list[tuple[FrameKey, float]]:
    return [f for f in frames if not f[0][0]]


def _rx(frames: list[tuple[FrameKey, float]]) -> list[tuple[FrameKey, float]]:
    return [f for f in frames if f[0][0]]


def _as_rx(key: FrameKey) -> FrameKey:
    return (True, *key[1:])


def _prefix_check(path: Path, logged: list[tuple[FrameKey, float]], reference: list[FrameKey]) -> LogCheck:
    return compare(path, reference, [k for k, _ in logged], [t for _, t in logged], prefix=True)


def on_monotonic(report: dict[str, Any] | None, trace: list[dict[str, str]],
                 t0_s: float | None) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Events and trace rows with times on the monotonic clock.

    The harness may report times from the run's first cycle; the operator
    saw that cycle's monotonic time (``t0_s``), and the trace's first row is
    that cycle, so the shift is ``t0_s - t_s`` of the first row.
    """
    events = list((report or {}).get("events", []))
    if t0_s is None or not trace:
        return events, trace
    shift = t0_s - float(trace[0]["t_s"])
    if abs(shift) < 1e-9:
        return events, trace
    events = [{**e, "time_s": float(e["time_s"]) + shift} for e in events]
    trace = [{**r, "t_s": repr(float(r["t_s"]) + shift)} for r in trace]
    return events, trace


def _tracked_after(trace: list[dict[str, str]], t_s: float | None, period: float) -> float:
    if t_s is None:
        return 0.0
    return period * sum(1 for r in trace if float(r["t_s"]) >= t_s and int(r["ref_k"]) >= 0)


def run_controller_restart(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """Controller killed mid-path and restarted (see the module docstring)."""
    cfg_path, config, overrides = _config(out_dir, quick)
    row = _base_row(case, overrides)
    period = config.controller.period_s
    bus = f"udp:{port}"
    kill_k = 30 if quick else 100
    c1_dir, c2_dir = out_dir / "controller-1", out_dir / "controller-2"
    checks: dict[str, bool] = {}
    with Children(out_dir) as kids:
        emu = kids.start("emulator", emulator_argv(bus, cfg_path, out_dir, "emulator"))
        if not wait_until(lambda: (out_dir / "emulator.ready").exists(), 30.0, alive=(emu,)):
            row.update(crashed=True, error="emulator did not start: " + emu.stderr()[-2000:])
            return _finish(row, {"no crash": False})
        c1 = kids.start("controller-1", controller_argv(bus, cfg_path, c1_dir, {}, 60.0))
        reached = wait_until(lambda: max_ref_k(c1_dir / "trace.csv") >= kill_k, 60.0, alive=(c1,))
        t_kill = kids.kill(c1)
        time.sleep(1.5)
        policy2 = {"arm_at_s": 1.0, "first_arm_blind": True}
        c2 = kids.start("controller-2", controller_argv(bus, cfg_path, c2_dir, policy2, 7.0 if quick else 9.0))
        rc2 = kids.wait(c2, 60.0)
        rc_emu = kids.stop(emu)
    c1_frames, c2_frames = _frames(c1_dir / "can.log"), _frames(c2_dir / "can.log")
    e_frames = _frames(out_dir / "emulator.log")
    truth = read_truth(str(out_dir / "emulator-truth.csv"))
    summary = load_json(out_dir / "emulator.json") or {}
    rep2 = load_json(c2_dir / "report.json")
    camp2 = load_json(c2_dir / "campaign.json") or {}
    trace2 = read_trace(c2_dir / "trace.csv") if (c2_dir / "trace.csv").exists() else []
    events2, trace2 = on_monotonic(rep2, trace2, camp2.get("t0_s"))
    tb = _tracebacks(c1.stderr(), c2.stderr(), emu.stderr())
    row["crashed"] = bool(camp2.get("crashed")) or rc2 != 0 or rc_emu != 0 or tb > 0 or rep2 is None
    row["error"] = camp2.get("error") or (None if not row["crashed"] else
                                          f"exit codes controller-2 {rc2}, emulator {rc_emu}; {tb} tracebacks")
    checks["no crash"] = not row["crashed"]
    checks["controller 1 reached the kill point"] = reached
    row["completed"] = bool((rep2 or {}).get("completed"))
    trips = summary.get("watchdog_trips", [0, 0])
    row["watchdog_trips"] = int(sum(trips)) if isinstance(trips, list) else 0
    checks["drives' watchdog tripped"] = row["watchdog_trips"] >= 1
    actions2 = camp2.get("operator", [])
    motions = motion_requests(actions2, t_kill)
    arm_events = [e for e in events2 if e["to"] == "ARMING"]
    t_arm = arm_events[0]["time_s"] if arm_events else math.inf
    t_until = min([t_arm, *motions]) if motions or arm_events else math.inf
    watchdog = resolve_timeout("drives.watchdog_timeout_s", config, case) or 0.0
    row["stop"] = _stop_row(truth, t_kill, t_until, watchdog, config)
    checks["zero wheel speed within bound"] = row["stop"]["within_physical_bound"]
    trips_hb = [h for h in heartbeats(e_frames, sent=True) if h[0] >= t_kill and h[3] & 0x01000000]
    row["failsafe"] = {"time_s": None if not trips_hb else trips_hb[0][0] - t_kill, "triggers": ["drive watchdog"],
                       "reason": "WATCHDOG_TIMER_EXPIRED in the drives' heartbeat",
                       "detection_s": None if not trips_hb else trips_hb[0][0] - t_kill,
                       "detect_timeout_s": watchdog, "detect_bound_s": watchdog + 2 * period}
    first_state = trace2[0]["state"] if trace2 else None
    refused = [e for e in events2 if "arming refused" in e["reason"] and "error" in e["reason"]]
    # The emulator stamps a frame at the sub-step it handles it in (rounded
    # down, up to one sub-step before its arrival): frames stamped within two
    # sub-steps before the ARMING event are that cycle's arming frames.
    e_rx_after = [k for k, t in _rx(e_frames) if t_kill <= t < t_arm - 2.0 * config.emulator.substep_s]
    moving_cmds = sum(1 for k in e_rx_after if moves_robot(k))
    moving_truth = [r for r in truth if row["stop"]["t_zero_s"] is not None and
                    row["stop"]["t_zero_s"] <= r[0] < t_arm and (abs(r[4]) >= ZERO_RADPS or abs(r[5]) >= ZERO_RADPS)]
    auto = [e for e in events2 if e["to"] == "AUTO" and e["from"] != "AUTO"]
    t_auto = auto[0]["time_s"] if auto else None
    moved_after = any(abs(r[4]) >= ZERO_RADPS for r in truth if t_auto is not None and r[0] > t_auto)
    row["restart"] = {
        "killed_at_ref_k": kill_k, "first_state": first_state,
        "arming_refused": refused[0]["reason"] if refused else None,
        "frames_that_could_move_before_arm": moving_cmds, "wheel_motion_samples_before_arm": len(moving_truth),
        "arm_request_after_kill_s": None if not math.isfinite(t_arm) else t_arm - t_kill,
        "auto_after_kill_s": None if t_auto is None else t_auto - t_kill}
    checks["comes up DISARMED"] = first_state == "DISARMED"
    checks["sees the drives' state (arming refused on the latched error)"] = bool(refused)
    checks["nothing moves the robot until armed"] = moving_cmds == 0 and not moving_truth
    checks["no motion without an operator request"] = not self_resumes(events2)
    tracked = _tracked_after(trace2, t_auto, period)
    row["resume"] = {"commanded_s": motions[0] - t_kill if motions else None,
                     "auto_s": None if t_auto is None else t_auto - t_kill, "after_fault_end_s": None,
                     "tracked_s_after": tracked}
    checks["resumed on command"] = t_auto is not None and tracked >= 1.0 and moved_after
    row["tracking"] = {"estimated (controller 2)": (rep2 or {}).get("estimated_tracking")}
    # Logs: controller 2 against its witness (checked in its process); controller 1, killed, a prefix
    # of what the emulator received from it; the emulator's log holds both controllers' frames, in order.
    logs: dict[str, Any] = dict((camp2.get("log_checks") or {}))
    e_rx = [k for k, _ in _rx(e_frames)]
    c1_tx = [_as_rx(k) for k, _ in _tx(c1_frames)]
    c2_tx = [_as_rx(k) for k, _ in _tx(c2_frames)]
    head_ok = e_rx[:len(c1_tx)] == c1_tx
    tail_ok = len(c2_tx) == 0 or e_rx[-len(c2_tx):] == c2_tx
    lost = len(e_rx) - len(c1_tx) - len(c2_tx)  # negative: the emulator has fewer frames than were logged
    logs["controller_1_can_log (killed)"] = {
        "path": str(c1_dir / "can.log"), "logged_tx": len(c1_tx), "matches_emulator_rx_in_order": head_ok,
        "lost_tail": lost, "ok": head_ok and tail_ok and lost == 0}
    logs["emulator_log vs both controllers"] = {"path": str(out_dir / "emulator.log"), "rx_records": len(e_rx),
                                                "controller_2_tx_all_received_in_order": tail_ok, "ok": tail_ok}
    c1_trace = check_trace(c1_dir / "trace.csv", cycles=None, period_s=period, sim=False).as_dict()
    logs["controller_1_trace (killed)"] = c1_trace
    row["log_check"] = logs
    checks["logs intact"] = all(v.get("ok") for v in logs.values())
    row["counts"] = {"controller_2_can": (rep2 or {}).get("can"), "emulator": {
        k: summary.get(k) for k in ("frames_rx", "frames_tx", "frames_rejected", "watchdog_trips")}}
    return _finish(row, checks)


def run_emulator_restart(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """Emulator killed mid-path and restarted (see the module docstring)."""
    cfg_path, config, overrides = _config(out_dir, quick)
    row = _base_row(case, overrides)
    period = config.controller.period_s
    bus = f"udp:{port}"
    kill_k = 30 if quick else 100
    c_dir = out_dir / "controller"
    checks: dict[str, bool] = {}
    with Children(out_dir) as kids:
        e1 = kids.start("emulator-1", emulator_argv(bus, cfg_path, out_dir, "emulator-1"))
        if not wait_until(lambda: (out_dir / "emulator-1.ready").exists(), 30.0, alive=(e1,)):
            row.update(crashed=True, error="emulator did not start: " + e1.stderr()[-2000:])
            return _finish(row, {"no crash": False})
        ctl = kids.start("controller", controller_argv(bus, cfg_path, c_dir, {}, 12.0 if quick else 16.0))
        reached = wait_until(lambda: max_ref_k(c_dir / "trace.csv") >= kill_k, 60.0, alive=(ctl,))
        t_kill = kids.kill(e1)
        time.sleep(1.0)
        e2 = kids.start("emulator-2", emulator_argv(bus, cfg_path, out_dir, "emulator-2"))
        wait_until(lambda: (out_dir / "emulator-2.ready").exists(), 30.0, alive=(e2,))
        t_e2 = time.monotonic()
        rc_c = kids.wait(ctl, 60.0)
        rc_e2 = kids.stop(e2)
    c_frames = _frames(c_dir / "can.log")
    e1_frames, e2_frames = _frames(out_dir / "emulator-1.log"), _frames(out_dir / "emulator-2.log")
    truth2 = read_truth(str(out_dir / "emulator-2-truth.csv"))
    rep = load_json(c_dir / "report.json")
    camp = load_json(c_dir / "campaign.json") or {}
    trace = read_trace(c_dir / "trace.csv") if (c_dir / "trace.csv").exists() else []
    events, trace = on_monotonic(rep, trace, camp.get("t0_s"))
    tb = _tracebacks(ctl.stderr(), e1.stderr(), e2.stderr())
    row["crashed"] = bool(camp.get("crashed")) or rc_c != 0 or rc_e2 != 0 or tb > 0 or rep is None
    row["error"] = camp.get("error") or (None if not row["crashed"] else
                                         f"exit codes controller {rc_c}, emulator-2 {rc_e2}; {tb} tracebacks")
    checks["no crash"] = not row["crashed"]
    checks["controller reached the kill point"] = reached
    row["completed"] = bool((rep or {}).get("completed"))
    detect = resolve_timeout(case.detect, config, case) or 0.0
    fs = failsafe_events(events, t_kill)
    first = fs[0] if fs else None
    # Wall time on a shared machine: the controller's worst wake-up lateness in this run (measured by its
    # scheduler) is allowed on top, since a cycle that wakes late sees the staleness late.
    late = float(((rep or {}).get("timing") or {}).get("lateness_max_s") or 0.0)
    bound = detect + 2 * period + late
    row["failsafe"] = None if first is None else {
        "time_s": first["time_s"] - t_kill, "triggers": first["triggers"], "reason": first["reason"],
        "detection_s": first["time_s"] - t_kill, "detect_timeout_s": detect, "detect_bound_s": bound,
        "lateness_allowance_s": late}
    checks["expected trigger"] = first is not None and any(t.startswith(case.triggers) for t in first["triggers"])
    checks["detected within timeout + 2T"] = first is not None and first["time_s"] - t_kill <= bound
    actions = camp.get("operator", [])
    arm_after = [a for a in actions if a["time_s"] > t_kill and str(a["request"]).startswith("arm")]
    t_arm_req = arm_after[0]["time_s"] if arm_after else math.inf
    # The emulated wheels died with the process; what stops is the controller's command (trace, every cycle).
    cmd_truth = [(float(r["t_s"]), 0.0, 0.0, 0.0,
                  0.0 if r["wheel_left_cmd_radps"] in ("nan", "") else float(r["wheel_left_cmd_radps"]),
                  0.0 if r["wheel_right_cmd_radps"] in ("nan", "") else float(r["wheel_right_cmd_radps"]))
                 for r in trace]
    row["stop"] = _stop_row(cmd_truth, t_kill, t_arm_req, detect, config, allowance_s=late)
    row["stop"]["what"] = "the controller's wheel command (the emulated wheels died with the process)"
    checks["command at zero within bound"] = row["stop"]["within_physical_bound"]
    hb = heartbeats(c_frames, sent=False)
    # The controller stamps a frame when its cycle drains the bus: a heartbeat the old emulator sent just
    # before the kill can carry a stamp up to one (late) period after it. Such a frame is not the new drive's.
    in_flight_s = t_kill + period + late
    before = [h for h in hb if h[0] <= in_flight_s]
    after = [h for h in hb if h[0] > in_flight_s]
    gap = (after[0][0] - before[-1][0]) if before and after else None
    # Log stamps have microsecond resolution: the arming frames of the operator's cycle print just below it.
    tx_moving = [k for k, t in _tx(c_frames) if t_e2 <= t < t_arm_req - 1e-5 and moves_robot(k)]
    auto = [e for e in events if e["to"] == "AUTO" and e["from"] != "AUTO" and e["time_s"] > t_kill]
    t_auto = auto[0]["time_s"] if auto else None
    truth_moving = [r for r in truth2 if r[0] < (t_auto if t_auto is not None else math.inf)
                    and (abs(r[4]) >= ZERO_RADPS or abs(r[5]) >= ZERO_RADPS)]
    moved_after = any(abs(r[4]) >= ZERO_RADPS for r in truth2 if t_auto is not None and r[0] > t_auto)
    est = [(float(r["t_s"]), float(r["x1_est_m"]), float(r["x2_est_m"])) for r in trace]
    at_rest = [p for p in est if row["stop"]["t_zero_s"] is not None and row["stop"]["t_zero_s"] <= p[0] < t_arm_req]
    jump = (max(math.hypot(p[1] - at_rest[0][1], p[2] - at_rest[0][2]) for p in at_rest) if at_rest else None)
    row["restart"] = {
        "killed_at_ref_k": kill_k, "heartbeat_gap_s": gap,
        "first_new_heartbeat_state": after[0][2] if after else None,
        "new_emulator_ready_after_kill_s": t_e2 - t_kill,
        "frames_that_could_move_before_arm": len(tx_moving), "new_drive_motion_before_auto": len(truth_moving),
        "arm_request_after_kill_s": None if not math.isfinite(t_arm_req) else t_arm_req - t_kill,
        "odometry_moved_at_rest_m": jump}
    checks["restart detected (heartbeat gap, IDLE)"] = gap is not None and gap > 0.5 and bool(after) and after[0][2] == 1
    checks["holds: nothing that moves the new drives sent before the operator arms"] = not tx_moving and not truth_moving
    checks["no motion without an operator request"] = not self_resumes(events)
    checks["odometry unchanged while at rest (< 0.01 m)"] = jump is not None and jump < 0.01
    tracked = _tracked_after(trace, t_auto, period)
    row["resume"] = {"commanded_s": None if not math.isfinite(t_arm_req) else t_arm_req - t_kill,
                     "auto_s": None if t_auto is None else t_auto - t_kill, "after_fault_end_s": None,
                     "tracked_s_after": tracked}
    checks["resumed on command"] = t_auto is not None and tracked >= 1.0 and moved_after
    row["tracking"] = {"estimated": (rep or {}).get("estimated_tracking")}
    logs: dict[str, Any] = dict(camp.get("log_checks") or {})
    c_tx_before = [_as_rx(k) for k, t in _tx(c_frames) if t <= t_kill]
    logs["emulator_1_log (killed)"] = _prefix_check(out_dir / "emulator-1.log", _rx(e1_frames), c_tx_before).as_dict()
    c_tx_after = [_as_rx(k) for k, t in _tx(c_frames) if t >= t_e2]
    e2_rx = [k for k, _ in _rx(e2_frames)]
    tail_ok = len(c_tx_after) == 0 or e2_rx[-len(c_tx_after):] == c_tx_after
    logs["emulator_2_log vs the controller"] = {"path": str(out_dir / "emulator-2.log"), "rx_records": len(e2_rx),
                                                "controller_tx_after_ready": len(c_tx_after),
                                                "all_received_in_order": tail_ok, "ok": tail_ok}
    row["log_check"] = logs
    checks["logs intact"] = all(v.get("ok") for v in logs.values())
    row["counts"] = {"controller_can": (rep or {}).get("can")}
    return _finish(row, checks)


def _finish(row: dict[str, Any], checks: dict[str, bool]) -> dict[str, Any]:
    row["checks"] = checks
    row["pass"] = all(checks.values())
    return row


def run_process_case(case: Case, out_dir: Path, *, quick: bool, port: int | None = None) -> dict[str, Any]:
    """Run one process case into ``out_dir`` on ``udp:port``; its table row.

    Cases run side by side must be given distinct ports
    (:func:`~hil_sim.campaign.procs.free_udp_ports`); ``None`` picks one.
    """
    out_dir = Path(out_dir)
    if out_dir.exists():
        shutil.rmtree(out_dir)  # a trace left by an earlier run would be read as this run's progress
    out_dir.mkdir(parents=True)
    runner = run_controller_restart if case.name == "controller_restart" else run_emulator_restart
    try:
        row = runner(case, out_dir, quick=quick, port=port if port is not None else free_udp_ports(1)[0])
    except Exception as exc:  # noqa: BLE001 - the orchestration itself failed: a failed row, not a crash of the bench
        import traceback

        row = _base_row(case, [])
        row.update(crashed=True, error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        row = _finish(row, {"case ran": False})
    (out_dir / "row.json").write_text(json.dumps(row, indent=1, default=str) + "\n", encoding="utf-8")
    return row
