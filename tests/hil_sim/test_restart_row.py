"""The shared tail of both restart cases (``restart_row``), on hand-built outputs: no processes, no sockets.

``tests/hil_sim/test_restart.py`` runs the two cases for real; here the tail's
own contract is pinned: the order of the checks, the crash verdict from exit
codes and tracebacks, the resume, and the merge of the log checks.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from hil_sim.campaign.cases import process_cases
from hil_sim.campaign.restart import ControllerOutputs, RestartFindings, RestartRun, restart_row
from hil_sim.run_config import load_config

T_KILL_S = 8.0


def _run(tmp_path: Path) -> RestartRun:
    case = next(c for c in process_cases() if c.name == "emulator_restart")
    # AUTO at 10.0 s; 30 tracked cycles from it at T = 0.05 s: 1.5 s (>= the 1 s "resumed" needs).
    trace = [{"t_s": repr(10.0 + k * 0.05), "ref_k": str(k)} for k in range(30)]
    survivor = ControllerOutputs(tmp_path, {"completed": True}, {"log_checks": {"can_log": {"ok": True}}}, [], trace)
    truth = [(9.0, 0.0, 0.0, 0.0, 0.0, 0.0), (10.5, 0.0, 0.0, 0.0, 3.0, 3.0)]  # the left wheel turns after AUTO
    return RestartRun(case, load_config(None, []), [], tmp_path, T_KILL_S, 100, "controller reached the kill point",
                      True, (("controller", 0), ("emulator-2", 0)), ("", "", ""), survivor, truth)


def _findings(*, killed_log_ok: bool = True) -> RestartFindings:
    return RestartFindings({"restart": {"killed_at_ref_k": 100}}, {"the case's own check": True},
                           {"emulator_1_log (killed)": {"ok": killed_log_ok}}, t_auto_s=10.0, commanded_s=1.9)


def test_restart_row_orders_the_checks_shared_first_own_then_resume_and_logs(tmp_path: Path) -> None:
    row = restart_row(_run(tmp_path), _findings())
    assert list(row["checks"]) == ["no crash", "controller reached the kill point", "the case's own check",
                                   "resumed on command", "logs intact"]
    assert row["pass"] and not row["crashed"] and row["error"] is None
    # AUTO 10.0 s - kill 8.0 s = 2.0 s after the kill; 30 rows x 0.05 s tracked.
    assert row["resume"] == {"commanded_s": 1.9, "auto_s": 2.0, "after_fault_end_s": None, "tracked_s_after": 1.5}
    assert list(row["log_check"]) == ["can_log", "emulator_1_log (killed)"]  # the survivor's own, then the killed
    assert list(row)[-3:] == ["restart", "checks", "pass"]  # the case's new entry after the shared ones


def test_restart_row_counts_a_process_that_did_not_exit_as_a_crash_and_says_which(tmp_path: Path) -> None:
    run = replace(_run(tmp_path), exit_codes=(("controller", 0), ("emulator-2", None)))
    row = restart_row(run, _findings())
    assert row["crashed"] and not row["checks"]["no crash"] and not row["pass"]
    assert row["error"] == "exit codes controller 0, emulator-2 None; 0 tracebacks"


def test_restart_row_counts_a_traceback_in_any_stderr_as_a_crash(tmp_path: Path) -> None:
    run = replace(_run(tmp_path), stderr=("", "Traceback (most recent call last):\n  ...", ""))
    assert restart_row(run, _findings())["error"] == "exit codes controller 0, emulator-2 0; 1 tracebacks"


def test_restart_row_fails_logs_intact_when_the_killed_process_log_does_not_match(tmp_path: Path) -> None:
    row = restart_row(_run(tmp_path), _findings(killed_log_ok=False))
    assert [k for k, v in row["checks"].items() if not v] == ["logs intact"]


def test_restart_row_needs_the_wheels_to_turn_again_for_resumed(tmp_path: Path) -> None:
    run = replace(_run(tmp_path), truth=[(9.0, 0.0, 0.0, 0.0, 0.0, 0.0)])  # AUTO entered, nothing moved
    assert restart_row(run, _findings())["checks"]["resumed on command"] is False


def test_back_in_auto_counts_only_the_stretch_after_auto_was_left_and_a_torn_or_missing_trace_is_zero(
        tmp_path: Path) -> None:
    from hil_sim.campaign.procs import back_in_auto_s

    def trace(states: list[str], tail: str = "") -> Path:
        path = tmp_path / "trace.csv"
        path.write_text("t_s,state\n" + "".join(f"{0.5 * k!r},{s}\n" for k, s in enumerate(states)) + tail)
        return path

    # The first AUTO stretch (before the kill) is not a resume: 0 until AUTO comes back.
    assert back_in_auto_s(trace(["DISARMED", "ARMING", "AUTO", "AUTO", "FAILSAFE", "DISARMED"])) == 0.0
    # Back in AUTO at row 6 (3.0 s), the newest row 8 (4.0 s): 1.0 s; a torn last line is not read.
    assert back_in_auto_s(trace(["DISARMED", "AUTO", "AUTO", "FAILSAFE", "DISARMED", "ARMING", "AUTO", "AUTO",
                                 "AUTO"], tail="4.5,AU")) == 1.0
    # Left again: the count starts over at the next return.
    assert back_in_auto_s(trace(["AUTO", "FAILSAFE", "AUTO", "AUTO", "FAILSAFE", "AUTO"])) == 0.0
    assert back_in_auto_s(tmp_path / "none.csv") == 0.0
