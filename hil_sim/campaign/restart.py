"""The wall-time restart cases: a process killed (SIGKILL, by pid) mid-path and restarted, over ``udp:PORT``.

(:func:`hil_sim.campaign.process_run.run_process_case` runs any process case; the two cases
run in :mod:`hil_sim.campaign.controller_restart` and :mod:`hil_sim.campaign.emulator_restart`.)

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
    drives report IDLE, and re-arm only on the operator's request. It is
    stopped (SIGTERM) once it has tracked in AUTO again for 3 s (quick; 6 s),
    not after a fixed run, so that a new emulator slow to come up on a loaded
    machine leaves it the same time to resume.

The loaded, shared machine these run on can stall a process for tens of
milliseconds, so both widen the staleness limits (encoder 0.2 s, heartbeat
0.5 s, as the two-process udp test does); nothing they check depends on
the defaults. The log check of a killed process is a prefix check against
what its peer logged: records it had written must match, in order, and what
it never wrote (its unflushed buffer, and frames in flight at the kill) is
counted as ``lost_tail``.

Each case runs its processes, collects what they left in a
:class:`RestartRun`, and judges it in two steps: its own figures and checks
(:class:`RestartFindings`), then :func:`restart_row`, the tail both share
(crash verdict, resume, log checks, the row). This module holds what both
share.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil_sim.campaign.cases import ZERO_RADPS, Case, quick_setup
from hil_sim.campaign.jsonfile import load_json
from hil_sim.campaign.logcheck import read_trace
from hil_sim.campaign.outputs import stop_decel_radps2, stop_time, tracked_s_after
from hil_sim.campaign.process_rows import WALL_SETUP, base_row, count_tracebacks, failed_row, finish_row
from hil_sim.run_config import RunConfig, dump_toml, load_config


def restart_config(out_dir: Path, quick: bool) -> tuple[Path, RunConfig, list[str]]:
    """The configuration both processes of a restart case run with, written to ``out_dir``."""
    overrides = [*quick_setup(quick), *WALL_SETUP]
    config = load_config(None, overrides)
    path = out_dir / "run-config.toml"
    path.write_text(dump_toml(config), encoding="utf-8")
    return path, config, overrides


def not_started(case: Case, overrides: list[str], emulator_stderr: str) -> dict[str, Any]:
    """The row of a case whose emulator did not start."""
    return failed_row(case, overrides, "emulator did not start: " + emulator_stderr[-2000:])


def stop_row(truth: Sequence[tuple[float, ...]], t_ref: float, t_until: float, timeout_s: float,
              config: RunConfig, *, allowance_s: float = 0.0) -> dict[str, Any]:
    """The row's ``stop``: when ``truth``'s wheels reached zero after ``t_ref``, against both bounds."""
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


def wheels_moving(sample: tuple[float, ...]) -> bool:
    return abs(sample[4]) >= ZERO_RADPS or abs(sample[5]) >= ZERO_RADPS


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


@dataclass(frozen=True, slots=True)
class ControllerOutputs:
    """What the controller that ran to the end left in its directory, times on the monotonic clock.

    Attributes
    ----------
    out_dir
        Its output directory.
    report
        ``report.json`` (``None`` when it wrote none).
    campaign
        ``campaign.json``: its crash record, operator actions, log checks, ``t0_s``.
    events, trace
        Its supervisor events and ``trace.csv`` rows, shifted onto the monotonic clock.
    """

    out_dir: Path
    report: dict[str, Any] | None
    campaign: dict[str, Any]
    events: list[dict[str, Any]]
    trace: list[dict[str, str]]

    @property
    def actions(self) -> list[dict[str, Any]]:
        """The operator's requests to this controller."""
        actions: list[dict[str, Any]] = self.campaign.get("operator", [])
        return actions


def read_controller_outputs(out_dir: Path) -> ControllerOutputs:
    """Read what a campaign controller process left in ``out_dir`` (see :class:`ControllerOutputs`)."""
    report = load_json(out_dir / "report.json")
    campaign = load_json(out_dir / "campaign.json") or {}
    trace = read_trace(out_dir / "trace.csv") if (out_dir / "trace.csv").exists() else []
    events, trace = on_monotonic(report, trace, campaign.get("t0_s"))
    return ControllerOutputs(out_dir, report, campaign, events, trace)


@dataclass(frozen=True, slots=True)
class RestartRun:
    """One restart case once its processes are gone: what both cases' rows are judged from.

    Attributes
    ----------
    case, config, overrides
        The case, and the configuration its processes ran with.
    out_dir
        The case's run directory.
    t_kill_s
        Monotonic time of the SIGKILL.
    kill_k
        The reference step the killed process had reached.
    reached_check, reached
        Name and verdict of the check that the run got to the kill point.
    exit_codes
        ``(process name, exit status)`` of the processes that must end cleanly (``None``: timed out).
    stderr
        What every process of the case wrote to stderr.
    controller
        The outputs of the controller that ran to the end.
    truth
        Truth of the drives it ran on after the kill (the emulator, or the restarted one).
    """

    case: Case
    config: RunConfig
    overrides: list[str]
    out_dir: Path
    t_kill_s: float
    kill_k: int
    reached_check: str
    reached: bool
    exit_codes: tuple[tuple[str, int | None], ...]
    stderr: tuple[str, ...]
    controller: ControllerOutputs
    truth: Sequence[tuple[float, ...]]


@dataclass(frozen=True, slots=True)
class RestartFindings:
    """What one restart case's own checks found; :func:`restart_row` adds what both share.

    Attributes
    ----------
    figures
        Row entries of the case (``failsafe``, ``stop``, ``restart``, ``tracking``, ``counts``...).
    checks
        The case's own checks, in the order they are reported.
    logs
        Checks of the logs the killed process left (beside the survivor's own).
    t_auto_s
        The surviving controller's first entry into AUTO after the kill (monotonic; ``None``: none).
    commanded_s
        The operator's request to move again, seconds after the kill (``None``: none).
    """

    figures: dict[str, Any]
    checks: dict[str, bool]
    logs: dict[str, Any]
    t_auto_s: float | None
    commanded_s: float | None


def restart_row(run: RestartRun, findings: RestartFindings) -> dict[str, Any]:
    """The row of a restart case: crash verdict, the case's own findings, resume, logs.

    Parameters
    ----------
    run
        What the case's processes left (see :class:`RestartRun`).
    findings
        The case's own figures and checks (see :class:`RestartFindings`).

    Returns
    -------
    dict
        The row, checks in the order ``no crash``, the kill-point check, the
        case's own, ``resumed on command``, ``logs intact``.
    """
    ctl, t_auto = run.controller, findings.t_auto_s
    row = base_row(run.case, run.overrides)
    row["crashed"], row["error"] = _crash(run)
    row["completed"] = bool((ctl.report or {}).get("completed"))
    row.update(findings.figures)
    tracked = tracked_s_after(ctl.trace, t_auto, run.config.controller.period_s)
    row["resume"] = {"commanded_s": findings.commanded_s,
                     "auto_s": None if t_auto is None else t_auto - run.t_kill_s, "after_fault_end_s": None,
                     "tracked_s_after": tracked}
    logs = {**(ctl.campaign.get("log_checks") or {}), **findings.logs}
    row["log_check"] = logs
    resumed = t_auto is not None and tracked >= 1.0 and _left_wheel_moved_after(run.truth, t_auto)
    return finish_row(row, {"no crash": not row["crashed"], run.reached_check: run.reached, **findings.checks,
                         "resumed on command": resumed, "logs intact": all(v.get("ok") for v in logs.values())})


def _crash(run: RestartRun) -> tuple[bool, str | None]:
    """``(crashed, error)``: the survivor's own crash record, an unclean exit, a traceback, or no report."""
    ctl = run.controller
    tracebacks = count_tracebacks(*run.stderr)
    crashed = (bool(ctl.campaign.get("crashed")) or any(rc != 0 for _, rc in run.exit_codes)
               or tracebacks > 0 or ctl.report is None)
    exits = ", ".join(f"{name} {rc}" for name, rc in run.exit_codes)
    error: str | None = ctl.campaign.get("error") or (
        None if not crashed else f"exit codes {exits}; {tracebacks} tracebacks")
    return crashed, error


def _left_wheel_moved_after(truth: Sequence[tuple[float, ...]], t_s: float) -> bool:
    return any(abs(r[4]) >= ZERO_RADPS for r in truth if r[0] > t_s)
