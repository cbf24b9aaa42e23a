"""The wall-time cases with a ground station: the deployed ``difftrack controller --mavlink`` under load.

``mission_auto``
    ``difftrack emulator`` and ``difftrack controller --mavlink`` run on
    ``udp:PORT``; the campaign is the ground station
    (:class:`~hil_sim.campaign.gcs_station.UdpGcs`, pymavlink over a UDP
    socket on 127.0.0.1; what it does: :mod:`hil_sim.campaign.gcs_scripts`). It arms the robot and selects
    AUTO; once the robot is following the figure-eight it uploads a mission
    of :data:`~hil_sim.campaign.gcs_scripts.MISSION_WAYPOINTS` waypoints (plus
    home, item 0) with a 25 m loop in it
    (:func:`~hil_sim.campaign.gcs_scripts.mission_waypoints`): about 1900 steps, whose planning
    inside a cycle (as it once was) took a closest-step search over all of
    them per waypoint. The robot flies its first items; then the station
    makes item :data:`~hil_sim.campaign.gcs_scripts.JUMP_TO_ITEM` current (planned again) and the robot
    flies to the mission's end, passing within :data:`MISSION_PASS_M` of
    items 2, 3, 39 and 40 (the emulator's truth). Both plans must be made
    off the cycle: no failsafe (overruns or any other), no trip of the
    drives' watchdog, the loop's p99 wake-up lateness under
    :data:`LATENESS_BOUND_PERIODS` T and its worst under the drives' watchdog
    timeout, at most
    :data:`SKIPPED_SLOTS_MAX_FRACTION` of its slots skipped (one long cycle
    shows as skipped slots, not as lateness), and the last item reported
    reached at the path's end.
``fragment_flood``
    The same processes; once the robot follows the figure-eight, a second
    socket sends the endpoint
    :data:`~hil_sim.campaign.gcs_scripts.FLOOD_DATAGRAMS_PER_S` datagrams a
    second, each the first 10 bytes of a HEARTBEAT (a packet that never
    completes), for :data:`~hil_sim.campaign.gcs_scripts.FLOOD_DURATION_S`. The endpoint must take them
    within its per-cycle budget: the same timing bounds, no failsafe, no
    watchdog trip, the path completed, and the budget seen to bind
    (``rx_deferred``).

``survey_auto``
    The same processes (default T = 50 ms); once the robot follows the
    figure-eight the station uploads an 8-waypoint survey of 600 m legs
    (:func:`~hil_sim.campaign.gcs_scripts.survey_waypoints`, about 165,000
    steps: its planning and what the controller derives from it, time
    scaling's rate caps, once cost a 239 ms cycle when it was switched in).
    The run ends at its ``--duration`` (outcome ``duration``, exit 3): the
    same timing bounds, no failsafe, no watchdog trip, the survey accepted,
    installed and tracked.
``param_flood``
    The same processes at T = 10 ms; once the robot follows the figure-eight,
    the station writes a gain (:data:`~hil_sim.campaign.gcs_scripts.PARAM_FLOOD_NAME`,
    1 % off and back) :data:`~hil_sim.campaign.gcs_scripts.PARAM_FLOOD_PER_S`
    times a second for :data:`~hil_sim.campaign.gcs_scripts.PARAM_FLOOD_DURATION_S`,
    heartbeats going on: the same timing bounds, no failsafe (the GCS-lost
    one among them), every set answered or counted dropped, the path completed.

Both widen the staleness limits (:data:`GCS_CASE_SETUP`: encoder 0.5 s,
heartbeat 1 s, frozen encoder 0.5 s) and run the emulator and the
controller at niceness :data:`PROCESS_NICE` (where permitted) for a shared,
loaded machine. A ``--mavlink`` run
holds at its path's end until Ctrl-C: the campaign sends SIGINT half a
second after the vehicle said so (outcome ``completed``, exit 0); a
``--duration`` cap ends a run that never gets there.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from hil_sim.campaign.cases import Case
from hil_sim.campaign.framelog import as_rx, read_frames, rx_frames, tx_frames
from hil_sim.campaign.gcs_scripts import (
    JUMP_AFTER_ITEM,
    JUMP_TO_ITEM,
    MISSION_WAYPOINTS,
    FloodScript,
    GcsScript,
    MissionScript,
    ParamFloodScript,
    SurveyScript,
    mission_waypoints,
)
from hil_sim.campaign.gcs_station import UdpGcs
from hil_sim.campaign.jsonfile import load_json
from hil_sim.campaign.outputs import failsafe_events, read_truth
from hil_sim.campaign.process_rows import base_row, count_tracebacks, failed_row, finish_row
from hil_sim.campaign.procs import Children, emulator_argv, wait_until
from hil_sim.run_config import RunConfig, dump_toml, load_config

#: The loop's p99 wake-up lateness allowed, in periods. Its worst must stay under the drives' watchdog
#: timeout (``emulator.watchdog_timeout_s``): a cycle later than that starves the drives. A loaded
#: two-core machine stalls a process now and then (117 ms once at a load average of 7, against p99s of
#: 2-22 ms): the worst alone is not held to 2T.
LATENESS_BOUND_PERIODS = 2.0
#: Skipped slots allowed, as a fraction of the cycles run. A frozen cycle skips one slot per period it
#: lasts (a mission planned in the cycle: 280 slots; a drained fragment flood: 89); a loaded two-core
#: machine stalls a process now and then (3 slots of 229 in one run at a load average of 8).
SKIPPED_SLOTS_MAX_FRACTION = 0.05
#: The robot must pass this close to the waypoints it flies (the emulator's truth; m). Corner blends
#: cut a 10-degree corner by under 1 mm; the rest is tracking error.
MISSION_PASS_M = 0.15
#: Niceness added to the emulator and the controller: the emulator stands for drives, which do not stall
#: when a shared machine is loaded, and a robot's controller has its core. At a load average of 7 the
#: emulator was starved for over 0.5 s (encoder frames that old, the drives' watchdog tripped).
PROCESS_NICE = -10
#: The staleness limits of a shared, loaded machine (wider than the other process cases': a failsafe
#: here would stop the mission, whatever its cause) and a shorter path for the flood.
GCS_CASE_SETUP = ("failsafe.encoder_timeout_s=0.5", "failsafe.heartbeat_timeout_s=1.0",
                  "failsafe.encoder_frozen_timeout_s=0.5")
FLOOD_SETUP = ("scenario.duration_s=10.0",)
#: The PARAM_SET flood at T = 10 ms, on a path that outlasts it (the flood starts 1 s into AUTO, lasts 10 s).
PARAM_FLOOD_SETUP = ("controller.period_s=0.01", "scenario.duration_s=12.0")
#: The survey run's length (s): it ends there, far from the survey's end; its reference's least length (steps).
SURVEY_CAP_S = 20.0
SURVEY_MIN_STEPS = 100_000


def controller_argv(bus: str, gcs_url: str, out_dir: Path, duration_s: float, overrides: tuple[str, ...]) -> list[str]:
    """The deployed ``difftrack controller`` with a ground station, for ``duration_s``."""
    sets = [arg for o in overrides for arg in ("--set", o)]
    return [sys.executable, "-m", "hil_sim.cli", "controller", "--bus", bus, "--mavlink", gcs_url,
            "--out", str(out_dir), "--duration", str(duration_s), "--no-progress", *sets]


def emulator_config(out_dir: Path, overrides: tuple[str, ...]) -> tuple[Path, RunConfig]:
    """The run's configuration with ``overrides``, written to ``out_dir/run-config.toml`` for the emulator."""
    config = load_config(None, list(overrides))
    path = out_dir / "run-config.toml"
    path.write_text(dump_toml(config), encoding="utf-8")
    return path, config


def _texts(gcs: UdpGcs) -> list[str]:
    return [str(m.text) for _, m in gcs.of_type("STATUSTEXT")]


def _done_said(gcs: UdpGcs, words: str) -> Callable[[], bool]:
    return lambda: any(words in t for t in _texts(gcs))


def run_with_gcs(case: Case, out_dir: Path, script_of: Callable[[UdpGcs], GcsScript], *, port: int,
                 overrides: tuple[str, ...], done_text: str | None, cap_s: float) -> dict[str, Any]:
    """Emulator + ``difftrack controller --mavlink`` + the ground station ``script_of(gcs)``; the case's row.

    A ``--mavlink`` run holds at the end of its path until Ctrl-C: half a
    second after the vehicle says ``done_text`` (STATUSTEXT) the campaign
    sends SIGINT, as a user would (outcome ``completed``, exit 0: the path's
    end comes first in the outcomes); ``cap_s`` (its ``--duration``) ends a
    run that never gets there. ``done_text`` ``None``: the run is meant to end at ``cap_s`` (outcome
    ``duration``, exit 3), a path too long to fly in a bench run.
    """
    cfg_path, config = emulator_config(out_dir, overrides)
    bus = f"udp:{port}"
    c_dir = out_dir / "controller"
    gcs = UdpGcs()
    script = script_of(gcs)
    t_done: float | None = None
    try:
        with Children(out_dir) as kids:
            emu = kids.start("emulator", emulator_argv(bus, cfg_path, out_dir, "emulator"), nice=PROCESS_NICE)
            if not wait_until(lambda: (out_dir / "emulator.ready").exists(), 30.0, alive=(emu,)):
                return failed_row(case, list(overrides), "emulator did not start: " + emu.stderr()[-2000:])
            ctl = kids.start("controller", controller_argv(bus, gcs.url, c_dir, cap_s, overrides), nice=PROCESS_NICE)
            said = _done_said(gcs, done_text) if done_text is not None else (lambda: False)
            deadline = time.monotonic() + cap_s + 30.0
            while ctl.popen.poll() is None and time.monotonic() < deadline:
                new = gcs.poll()
                now = time.monotonic()
                script.step(now, new)
                if t_done is None and said():
                    t_done = now
                if t_done is not None and now - t_done >= 0.5:
                    ctl.popen.send_signal(signal.SIGINT)
                    break
                time.sleep(0.002)
            rc_ctl = kids.wait(ctl, 30.0)
            gcs.poll()
            rc_emu = kids.stop(emu)
            stderr = tuple(c.stderr() for c in kids.children)
    finally:
        gcs.close()
        if isinstance(script, FloodScript):
            script.close()
    return judge_row(case, config, list(overrides), out_dir, lambda report: _own_findings(script, report, out_dir),
                     (rc_ctl, rc_emu), stderr, t_done, until_cap=done_text is None)


#: A case's own figures and checks, from the controller's report (``None``: none was written).
Findings = Callable[[dict[str, Any] | None], tuple[dict[str, Any], dict[str, bool]]]


def judge_row(case: Case, config: RunConfig, overrides: list[str], out_dir: Path, findings: Findings,
              exits: tuple[int | None, int], stderr: tuple[str, ...], t_done: float | None, *,
              until_cap: bool = False) -> dict[str, Any]:
    """The row: what every ground-station case checks (exit, timing, no failsafe, logs), then the case's own.

    The controller's outputs are in ``out_dir/controller``; ``exits`` are
    the controller's and the emulator's exit codes; ``t_done`` when the
    vehicle said the path was done (``None``: never).
    """
    rc_ctl, rc_emu = exits
    c_dir = out_dir / "controller"
    report = load_json(c_dir / "report.json")
    rep = report or {}
    summary = load_json(out_dir / "emulator.json") or {}
    trips = summary.get("watchdog_trips", [0, 0])
    watchdog_trips = int(sum(trips)) if isinstance(trips, list) else int(trips or 0)
    failsafes = failsafe_events(rep.get("events", []))
    status = rep.get("status") or {}
    crashed, error = _crash(report, rc_ctl, rc_emu, stderr)
    row = base_row(case, overrides)
    row.update(crashed=crashed, completed=float(status.get("progress") or 0.0) >= 1.0, error=error,
               watchdog_trips=watchdog_trips,
               failsafe=None if not failsafes else {"time_s": failsafes[0]["time_s"], "triggers":
                                                    failsafes[0]["triggers"], "reason": failsafes[0]["reason"],
                                                    "detection_s": None},
               tracking={"estimated": rep.get("estimated_tracking")}, **_timing_figures(rep, config),
               status=status, niceness_added=PROCESS_NICE,
               mavlink={k: v for k, v in (rep.get("mavlink") or {}).items() if k != "parameter_log"})
    logs = _log_check(out_dir, c_dir)
    row["log_check"] = logs
    ending = (("ends at its --duration (outcome duration, exit 3)", rc_ctl == 3 and status.get("outcome") == "duration")
              if until_cap else
              ("completes (outcome completed, exit 0)", rc_ctl == 0 and status.get("outcome") == "completed"))
    checks = {"no crash (a whole report, no traceback)": not crashed, ending[0]: ending[1],
              "no failsafe": not failsafes, "no drive watchdog trip": watchdog_trips == 0,
              **_timing_checks(rep, config)}
    own_figures, own_checks = findings(report)
    row.update(own_figures)
    checks.update(own_checks)
    if not until_cap:
        checks["done said by the vehicle"] = t_done is not None
    checks["logs intact"] = all(v["ok"] for v in logs.values())
    return finish_row(row, checks)


def _crash(report: dict[str, Any] | None, rc_ctl: int | None, rc_emu: int,
           stderr: tuple[str, ...]) -> tuple[bool, str | None]:
    """``(crashed, error)``: no report, a traceback, or an exit that no outcome gives."""
    tracebacks = count_tracebacks(*stderr)
    # The path's end: outcome "completed", exit 0 (EXIT_CODES); --duration would be 3, a failsafe 1.
    crashed = report is None or tracebacks > 0 or rc_ctl not in (0, 1, 3) or rc_emu != 0
    if not crashed:
        return False, None
    return True, (f"controller exit {rc_ctl}, emulator exit {rc_emu}, {tracebacks} tracebacks; "
                  + (stderr[-1] if stderr else "")[-1500:])


_TIMING_KEYS = ("cycles", "overruns", "skipped_slots", "lateness_p50_s", "lateness_p99_s", "lateness_max_s",
                "compute_p99_s")


def _timing_figures(report: dict[str, Any], config: RunConfig) -> dict[str, Any]:
    """The row's ``timing`` (the controller's report) and ``bounds`` (what :func:`_timing_checks` holds it to)."""
    timing = report.get("timing") or {}
    return {"timing": {k: timing.get(k) for k in _TIMING_KEYS},
            "bounds": {"lateness_p99_s": LATENESS_BOUND_PERIODS * config.controller.period_s,
                       "lateness_max_s": config.emulator.watchdog_timeout_s,
                       "skipped_slots_max": SKIPPED_SLOTS_MAX_FRACTION * int(timing.get("cycles") or 0)}}


def _timing_checks(report: dict[str, Any], config: RunConfig) -> dict[str, bool]:
    """The loop's lateness (p99 and worst) and its skipped slots against their bounds."""
    timing = report.get("timing") or {}
    period = config.controller.period_s
    late, late_p99 = timing.get("lateness_max_s"), timing.get("lateness_p99_s")
    watchdog_s = config.emulator.watchdog_timeout_s
    cycles, skipped = int(timing.get("cycles") or 0), int(timing.get("skipped_slots") or 0)
    return {f"lateness p99 < {LATENESS_BOUND_PERIODS:g}T": late_p99 is not None
            and float(late_p99) < LATENESS_BOUND_PERIODS * period,
            "lateness max < the drives' watchdog timeout": late is not None and watchdog_s is not None
            and float(late) < watchdog_s,
            f"skipped slots <= {SKIPPED_SLOTS_MAX_FRACTION:.0%} of cycles": cycles > 0
            and skipped <= SKIPPED_SLOTS_MAX_FRACTION * cycles}


def _log_check(out_dir: Path, c_dir: Path) -> dict[str, Any]:
    """What the controller sent against what the emulator received: every frame, in order."""
    c_tx = [as_rx(k) for k, _ in tx_frames(read_frames(c_dir / "can.log"))]
    e_rx = [k for k, _ in rx_frames(read_frames(out_dir / "emulator.log"))]
    return {"controller can.log vs the emulator's log": {
        "controller_tx": len(c_tx), "emulator_rx": len(e_rx), "ok": bool(c_tx) and c_tx == e_rx}}


def _own_findings(script: GcsScript, report: dict[str, Any] | None,
                  out_dir: Path) -> tuple[dict[str, Any], dict[str, bool]]:
    """The case's own figures and checks, by its script."""
    if isinstance(script, MissionScript):
        return _mission_findings(script, report, read_truth(str(out_dir / "emulator-truth.csv")))
    if isinstance(script, FloodScript):
        return _flood_findings(script, report)
    if isinstance(script, ParamFloodScript):
        return _param_flood_findings(script, report)
    if isinstance(script, SurveyScript):
        return _survey_findings(script, report)
    return {}, {}


def _within(value: float | None, bound: float) -> bool:
    return value is not None and value <= bound


def _mission_findings(script: MissionScript, report: dict[str, Any] | None,
                      truth: list[tuple[float, ...]]) -> tuple[dict[str, Any], dict[str, bool]]:
    """The upload accepted and counted; the vehicle's reports; the waypoints really flown (truth); the end."""
    reached = script.reached
    waypoints = mission_waypoints()
    progress = float(((report or {}).get("status") or {}).get("progress") or 0.0)
    t_up = script.t_upload_s

    def after_upload(t: float | None) -> float | None:
        return None if t is None or t_up is None else round(t - t_up, 3)

    def miss_m(item: int, at_s: float | None = None) -> float:
        """The robot's distance to waypoint ``item``: its closest pass, or where it was at ``at_s``."""
        wx, wy = waypoints[item - 1]
        rows = truth if at_s is None else [min(truth, key=lambda r: abs(r[0] - at_s))] if truth else []
        return min((math.hypot(r[1] - wx, r[2] - wy) for r in rows), default=math.inf)

    def closest(item: int) -> dict[str, float | None]:
        wx, wy = waypoints[item - 1]
        row = min(truth, key=lambda r: math.hypot(r[1] - wx, r[2] - wy)) if truth else None
        return {"m": round(miss_m(item), 3), "after_upload_s": None if row is None else after_upload(row[0])}

    # Item 1 is approached from wherever the figure-eight left the robot: its corner's blend (radius
    # scenario.corner_radius_m) may pass well away from it, by design. The others are on gentle corners.
    flown = (*range(2, JUMP_AFTER_ITEM + 1), JUMP_TO_ITEM, MISSION_WAYPOINTS)
    passes = {item: closest(item) for item in (1, *flown)}
    # Where the robot was when the vehicle said an item was reached (MISSION_ITEM_REACHED), item by item.
    at_report = [{"item": item, "after_upload_s": after_upload(t), "robot_from_item_m": round(miss_m(item, t), 3)}
                 for item, t in zip(reached, script.reached_at_s, strict=True) if 1 <= item <= len(waypoints)]
    figures = {"mission": {
        "waypoints": MISSION_WAYPOINTS, "items_sent": script.items_sent, "ack_type": script.ack_type,
        "upload_after_auto_s": None if t_up is None or script.t_auto_s is None else t_up - script.t_auto_s,
        "ack_after_upload_s": after_upload(script.t_ack_s), "jump_after_upload_s": after_upload(script.t_jump_s),
        "closest_pass_m": passes, "items_reported_reached": at_report,
        "reference_at_end": (report or {}).get("reference"), "progress": progress}}
    uploads = int(((report or {}).get("mavlink") or {}).get("mission_uploads") or 0)
    items = ", ".join(str(i) for i in flown)
    checks = {"mission accepted (MISSION_ACK ACCEPTED, counted)": script.ack_type == mavlink2.MAV_MISSION_ACCEPTED
              and uploads == 1 and script.items_sent >= len(script.items),
              f"mission flown: the robot passed within {MISSION_PASS_M:g} m of items {items}":
              all(_within(passes[i]["m"], MISSION_PASS_M) for i in flown),
              f"item {MISSION_WAYPOINTS} reported reached, the path's end": bool(reached)
              and reached[-1] == MISSION_WAYPOINTS and progress >= 1.0}
    return figures, checks


def _flood_findings(script: FloodScript, report: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, bool]]:
    """The flood was sent, the endpoint's budget bound (``rx_deferred``), the path completed."""
    mav = (report or {}).get("mavlink") or {}
    progress = float(((report or {}).get("status") or {}).get("progress") or 0.0)
    wanted = int(script.rate_per_s * script.duration_s)
    figures = {"flood": {"fragments_sent": script.sent, "fragment_bytes": len(script.fragment),
                         "send_errors": script.send_errors, "rate_per_s": script.rate_per_s,
                         "duration_s": script.duration_s, "rx_bytes": mav.get("rx_bytes"),
                         "rx_deferred": mav.get("rx_deferred"), "progress": progress},
               "fault_count": int(mav.get("rx_deferred") or 0)}
    checks = {f"flood sent ({wanted} fragments)": script.sent >= wanted and script.t_start_s is not None,
              "fault counted (rx_deferred >= 1)": int(mav.get("rx_deferred") or 0) >= 1,
              "the path's end reached": progress >= 1.0}
    return figures, checks


def _param_flood_findings(script: ParamFloodScript,
                          report: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, bool]]:
    """The flood was sent; each set answered with a PARAM_VALUE, or counted dropped; the path completed."""
    mav = (report or {}).get("mavlink") or {}
    progress = float(((report or {}).get("status") or {}).get("progress") or 0.0)
    wanted = int(script.rate_per_s * script.duration_s)
    answers, dropped = script.answers(), int(mav.get("rx_bulk_dropped") or 0)
    figures = {"param_flood": {"param_sets_sent": script.sent, "param_values_received": answers,
                               "rx_bulk_dropped": dropped, "rx_deferred": mav.get("rx_deferred"),
                               "param_changes": mav.get("param_changes"), "param_builds": mav.get("param_builds"),
                               "rate_per_s": script.rate_per_s, "duration_s": script.duration_s,
                               "progress": progress},
               "fault_count": int(mav.get("rx_deferred") or 0)}
    checks = {f"flood sent ({wanted} PARAM_SETs)": script.sent >= wanted and script.t_start_s is not None,
              "every set answered (PARAM_VALUE) or counted dropped": answers + dropped >= script.sent,
              "the path's end reached": progress >= 1.0}
    return figures, checks


def _survey_findings(script: SurveyScript,
                     report: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, bool]]:
    """The survey accepted, installed (the reference followed is its) and tracked from its start."""
    rep = report or {}
    status = rep.get("status") or {}
    steps, progress = int(status.get("reference_steps") or 0), float(status.get("progress") or 0.0)
    uploads = int((rep.get("mavlink") or {}).get("mission_uploads") or 0)
    figures = {"survey": {"items": len(script.items), "ack_type": script.ack_type, "items_sent": script.items_sent,
                          "ack_after_upload_s": None if script.t_ack_s is None or script.t_upload_s is None
                          else round(script.t_ack_s - script.t_upload_s, 3),
                          "reference_steps": steps, "progress": progress}}
    checks = {"survey accepted (MISSION_ACK ACCEPTED, counted)": script.ack_type == mavlink2.MAV_MISSION_ACCEPTED
              and uploads == 1,
              f"survey installed and tracked (over {SURVEY_MIN_STEPS} steps, progress > 0)": steps > SURVEY_MIN_STEPS
              and progress > 0.0}
    return figures, checks


def run_survey_auto(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """An 8-waypoint survey of 600 m legs uploaded in AUTO at T = 50 ms (see the module docstring)."""
    return run_with_gcs(case, out_dir, SurveyScript, port=port, overrides=GCS_CASE_SETUP, done_text=None,
                        cap_s=SURVEY_CAP_S)


def run_param_flood(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """PARAM_SETs of a changed gain at 500/s for 10 s in AUTO at T = 10 ms (see the module docstring)."""
    return run_with_gcs(case, out_dir, ParamFloodScript, port=port, overrides=(*GCS_CASE_SETUP, *PARAM_FLOOD_SETUP),
                        done_text="path complete", cap_s=30.0)


def run_mission_auto(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """A long mission uploaded in AUTO (see the module docstring)."""
    return run_with_gcs(case, out_dir, MissionScript, port=port, overrides=GCS_CASE_SETUP,
                        done_text="mission complete", cap_s=40.0)


def run_fragment_flood(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """A flood of MAVLink fragments at the endpoint (see the module docstring)."""
    return run_with_gcs(case, out_dir, FloodScript, port=port, overrides=(*GCS_CASE_SETUP, *FLOOD_SETUP),
                        done_text="path complete", cap_s=25.0)
