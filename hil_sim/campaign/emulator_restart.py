"""``emulator_restart``: the emulator killed mid-path and a new one started on the same bus.

See :mod:`hil_sim.campaign.restart` for the case; this is its run and its own findings.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from hil_sim.campaign.cases import Case, resolve_timeout
from hil_sim.campaign.framelog import (
    as_rx,
    ends_with,
    heartbeats,
    moves_robot,
    prefix_check,
    read_frames,
    rx_frames,
    tx_frames,
)
from hil_sim.campaign.outputs import failsafe_events, first_auto_entry, read_truth, self_resumes
from hil_sim.campaign.procs import Children, back_in_auto_s, controller_argv, emulator_argv, max_ref_k, wait_until
from hil_sim.campaign.restart import (
    RestartFindings,
    RestartRun,
    not_started,
    read_controller_outputs,
    restart_config,
    restart_row,
    stop_row,
    wheels_moving,
)
from hil_sim.campaign.witness import FrameKey

_IDLE = 1  # ODrive AxisState
#: The controller's cap on its run: it is stopped (SIGTERM) once it has tracked in AUTO again for
#: :func:`_resumed_s` after the restart, however long the new emulator took to come up.
_CONTROLLER_MAX_S = 60.0


def _resumed_s(quick: bool) -> float:
    """How long the controller tracks in AUTO again before it is stopped (the row's ``tracked_s_after``)."""
    return 3.0 if quick else 6.0


def run_emulator_restart(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """Emulator killed mid-path and restarted (see the module docstring)."""
    cfg_path, config, overrides = restart_config(out_dir, quick)
    bus = f"udp:{port}"
    kill_k = 30 if quick else 100
    c_dir = out_dir / "controller"
    with Children(out_dir) as kids:
        e1 = kids.start("emulator-1", emulator_argv(bus, cfg_path, out_dir, "emulator-1"))
        if not wait_until(lambda: (out_dir / "emulator-1.ready").exists(), 30.0, alive=(e1,)):
            return not_started(case, overrides, e1.stderr())
        ctl = kids.start("controller", controller_argv(bus, cfg_path, c_dir, {}, _CONTROLLER_MAX_S))
        reached = wait_until(lambda: max_ref_k(c_dir / "trace.csv") >= kill_k, 60.0, alive=(ctl,))
        t_kill = kids.kill(e1)
        time.sleep(1.0)
        e2 = kids.start("emulator-2", emulator_argv(bus, cfg_path, out_dir, "emulator-2"))
        wait_until(lambda: (out_dir / "emulator-2.ready").exists(), 30.0, alive=(e2,))
        t_e2 = time.monotonic()
        # Until the controller has tracked again for a while, not for a fixed run: on a loaded machine the
        # new emulator took 8.5 s to come up, and a 12 s run ended 0.15 s after the resume.
        wait_until(lambda: back_in_auto_s(c_dir / "trace.csv") >= _resumed_s(quick), _CONTROLLER_MAX_S,
                   alive=(ctl,), poll_s=0.1)
        rc_c = kids.stop(ctl, timeout_s=20.0)
        rc_e2 = kids.stop(e2)
    run = RestartRun(case, config, overrides, out_dir, t_kill, kill_k, "controller reached the kill point", reached,
                     ((ctl.name, rc_c), (e2.name, rc_e2)), tuple(c.stderr() for c in kids.children),
                     read_controller_outputs(c_dir), read_truth(str(out_dir / "emulator-2-truth.csv")))
    return restart_row(run, _emulator_restart_findings(run, t_e2))


def _emulator_restart_findings(run: RestartRun, t_e2: float) -> RestartFindings:
    """The controller's detection and stop when its drives vanished, and how it met the new ones."""
    ctl, config, t_kill = run.controller, run.config, run.t_kill_s
    c_frames = read_frames(ctl.out_dir / "can.log")
    detect = resolve_timeout(run.case.detect, config, run.case) or 0.0
    # Wall time on a shared machine: the controller's worst wake-up lateness in this run (measured by its
    # scheduler) is allowed on top, since a cycle that wakes late sees the staleness late.
    late = float(((ctl.report or {}).get("timing") or {}).get("lateness_max_s") or 0.0)
    failsafe, detect_checks = _staleness_failsafe(run, detect, late)
    t_arm_req = _first_arm_request(ctl.actions, t_kill)
    # The emulated wheels died with the process; what stops is the controller's command (trace, every cycle).
    stop = stop_row(_command_truth(ctl.trace), t_kill, t_arm_req, detect, config, allowance_s=late)
    stop["what"] = "the controller's wheel command (the emulated wheels died with the process)"
    t_auto = first_auto_entry(ctl.events, after_s=t_kill)
    restart, meet_checks = _new_drives_met(run, c_frames, t_e2, t_arm_req, t_auto, late)
    jump = _odometry_jump(ctl.trace, stop["t_zero_s"], t_arm_req)
    restart["odometry_moved_at_rest_m"] = jump
    report = ctl.report or {}
    figures = {"failsafe": failsafe, "stop": stop, "restart": restart,
               "tracking": {"estimated": report.get("estimated_tracking")},
               "counts": {"controller_can": report.get("can")}}
    checks = {**detect_checks, "command at zero within bound": stop["within_physical_bound"], **meet_checks,
              "odometry unchanged while at rest (< 0.01 m)": jump is not None and jump < 0.01}
    return RestartFindings(figures, checks, _emulator_restart_logs(run, c_frames, t_e2), t_auto,
                           None if not math.isfinite(t_arm_req) else t_arm_req - t_kill)


def _first_arm_request(actions: list[dict[str, Any]], after_s: float) -> float:
    """When the operator first asked to arm after ``after_s`` (``inf``: never)."""
    arms = [a["time_s"] for a in actions if a["time_s"] > after_s and str(a["request"]).startswith("arm")]
    t_arm: float = arms[0] if arms else math.inf
    return t_arm


def _staleness_failsafe(run: RestartRun, detect_s: float,
                        late_s: float) -> tuple[dict[str, Any] | None, dict[str, bool]]:
    """The controller's first failsafe after the kill (times after it), and whether it fired right and in time."""
    fs = failsafe_events(run.controller.events, run.t_kill_s)
    first = fs[0] if fs else None
    bound = detect_s + 2 * run.config.controller.period_s + late_s
    checks = {"expected trigger": first is not None and any(t.startswith(run.case.triggers) for t in first["triggers"]),
              "detected within timeout + 2T": first is not None and first["time_s"] - run.t_kill_s <= bound}
    if first is None:
        return None, checks
    after_kill = first["time_s"] - run.t_kill_s
    return {"time_s": after_kill, "triggers": first["triggers"], "reason": first["reason"],
            "detection_s": after_kill, "detect_timeout_s": detect_s, "detect_bound_s": bound,
            "lateness_allowance_s": late_s}, checks


def _command_truth(trace: list[dict[str, str]]) -> list[tuple[float, ...]]:
    """The controller's wheel commands in the shape of truth rows (``t_s, 0, 0, 0, left, right``; NaN -> 0)."""
    def cmd(value: str) -> float:
        return 0.0 if value in ("nan", "") else float(value)

    return [(float(r["t_s"]), 0.0, 0.0, 0.0, cmd(r["wheel_left_cmd_radps"]), cmd(r["wheel_right_cmd_radps"]))
            for r in trace]


def _new_drives_met(run: RestartRun, c_frames: list[tuple[FrameKey, float]], t_e2: float, t_arm_req: float,
                    t_auto: float | None, late_s: float) -> tuple[dict[str, Any], dict[str, bool]]:
    """The new drives as the controller saw them (heartbeat gap, IDLE), and that it held until armed."""
    ctl, t_kill = run.controller, run.t_kill_s
    # The controller stamps a frame when its cycle drains the bus: a heartbeat the old emulator sent just
    # before the kill can carry a stamp up to one (late) period after it. Such a frame is not the new drive's.
    gap, new_state = _heartbeat_gap(c_frames, t_kill + run.config.controller.period_s + late_s)
    # Log stamps have microsecond resolution: the arming frames of the operator's cycle print just below it.
    tx_moving = [k for k, t in tx_frames(c_frames) if t_e2 <= t < t_arm_req - 1e-5 and moves_robot(k)]
    t_end = t_auto if t_auto is not None else math.inf
    truth_moving = [r for r in run.truth if r[0] < t_end and wheels_moving(r)]
    restart = {
        "killed_at_ref_k": run.kill_k, "heartbeat_gap_s": gap,
        "first_new_heartbeat_state": new_state,
        "new_emulator_ready_after_kill_s": t_e2 - t_kill,
        "frames_that_could_move_before_arm": len(tx_moving), "new_drive_motion_before_auto": len(truth_moving),
        "arm_request_after_kill_s": None if not math.isfinite(t_arm_req) else t_arm_req - t_kill}
    checks = {
        "restart detected (heartbeat gap, IDLE)": gap is not None and gap > 0.5 and new_state == _IDLE,
        "holds: nothing that moves the new drives sent before the operator arms": not tx_moving and not truth_moving,
        "no motion without an operator request": not self_resumes(ctl.events)}
    return restart, checks


def _heartbeat_gap(c_frames: list[tuple[FrameKey, float]], t_old_s: float) -> tuple[float | None, int | None]:
    """``(gap, state)``: the silence between the last heartbeat stamped by ``t_old_s`` and the next, and its state."""
    hb = heartbeats(c_frames, sent=False)
    before = [h for h in hb if h[0] <= t_old_s]
    after = [h for h in hb if h[0] > t_old_s]
    gap = (after[0][0] - before[-1][0]) if before and after else None
    return gap, (after[0][2] if after else None)


def _odometry_jump(trace: list[dict[str, str]], t_zero: float | None, t_until: float) -> float | None:
    """How far the position estimate moved while the robot was at rest (``t_zero`` to ``t_until``)."""
    est = [(float(r["t_s"]), float(r["x1_est_m"]), float(r["x2_est_m"])) for r in trace]
    at_rest = [p for p in est if t_zero is not None and t_zero <= p[0] < t_until]
    if not at_rest:
        return None
    return max(math.hypot(p[1] - at_rest[0][1], p[2] - at_rest[0][2]) for p in at_rest)


def _emulator_restart_logs(run: RestartRun, c_frames: list[tuple[FrameKey, float]], t_e2: float) -> dict[str, Any]:
    """Emulator 1, killed: a prefix of what the controller sent it; emulator 2: all it sent once it was up."""
    out_dir = run.out_dir
    c_tx_before = [as_rx(k) for k, t in tx_frames(c_frames) if t <= run.t_kill_s]
    killed = prefix_check(out_dir / "emulator-1.log", rx_frames(read_frames(out_dir / "emulator-1.log")), c_tx_before)
    c_tx_after = [as_rx(k) for k, t in tx_frames(c_frames) if t >= t_e2]
    e2_rx = [k for k, _ in rx_frames(read_frames(out_dir / "emulator-2.log"))]
    tail_ok = ends_with(e2_rx, c_tx_after)
    return {"emulator_1_log (killed)": killed.as_dict(),
            "emulator_2_log vs the controller": {"path": str(out_dir / "emulator-2.log"), "rx_records": len(e2_rx),
                                                 "controller_tx_after_ready": len(c_tx_after),
                                                 "all_received_in_order": tail_ok, "ok": tail_ok}}
