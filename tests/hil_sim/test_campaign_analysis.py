"""The campaign's table of checks (:mod:`hil_sim.campaign.checks`) on hand-built outputs.

The inputs are built here, not taken from a run, so each check is seen to
pass and to fail when it should and the figures can be derived by hand.
"""

from __future__ import annotations

from typing import Any

import pytest

from hil_sim.campaign.analysis import analyse
from hil_sim.campaign.cases import sim_cases
from hil_sim.campaign.checks import CHECKS, run_checks
from hil_sim.campaign.context import CaseContext
from hil_sim.campaign.outputs import first_auto_entry, tracked_s_after
from hil_sim.run_config import RunConfig, load_config

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_campaign_analysis")

PERIOD_S = 0.05  # the shipped controller.period_s


@pytest.fixture(scope="module")
def config() -> RunConfig:
    return load_config(None, [])


def _trace(ref_k_of: Any, n: int = 260) -> list[dict[str, str]]:
    return [{"t_s": repr(k * PERIOD_S), "ref_k": str(ref_k_of(k * PERIOD_S, k))} for k in range(n)]


def _result(name: str, operator: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    return {"name": name, "overrides": [], "crashed": False, "error": None,
            "log_checks": {"can_log": {"ok": True}, "trace": {"ok": True}}, "operator": operator or []}


def test_baseline_row_has_the_five_baseline_checks_in_table_order(config: RunConfig) -> None:
    report = {"completed": True, "events": [], "emulator": {"watchdog_trips": [0, 0]}}
    row = analyse(None, config, _result("baseline"), report, _trace(lambda t, k: k), [], None)
    assert list(row["checks"]) == ["no crash", "logs intact", "no motion without an operator request",
                                   "no failsafe", "completes"]
    assert row["pass"] and row["stop"] is None and row["resume"] is None and row["failsafe"] is None


def test_baseline_without_a_report_fails_no_crash_and_completes(config: RunConfig) -> None:
    row = analyse(None, config, _result("baseline"), None, [], [], None)
    assert row["checks"]["no crash"] is False and row["checks"]["completes"] is False and not row["pass"]


def _stop_case_outputs(t_failsafe_s: float) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, str]],
                                                     list[tuple[float, ...]]]:
    # heartbeat_stop_1s: fault at 8.02 s; the left heartbeat lost; the operator arms at 9.5 s, AUTO at 9.6 s.
    events = [{"time_s": 0.5, "from": "DISARMED", "to": "AUTO", "reason": "operator: arm", "triggers": []},
              {"time_s": t_failsafe_s, "from": "AUTO", "to": "FAILSAFE", "reason": "failsafe: heartbeat lost",
               "triggers": ["heartbeat_lost_left"]},
              {"time_s": 9.6, "from": "FAILSAFE", "to": "AUTO", "reason": "operator: mode AUTO", "triggers": []}]
    report: dict[str, Any] = {"completed": True, "events": events, "emulator": {
        "watchdog_trips": [0, 0], "faults_injected": {"heartbeats_suppressed": 10}}}
    result = _result("heartbeat_stop_1s", operator=[{"time_s": 9.5, "request": "arm"}])
    # Tracking (ref_k >= 0) until the failsafe, held at -1 until AUTO at 9.6 s, then again.
    trace = _trace(lambda t, k: k if t < t_failsafe_s or t >= 9.6 - 1e-9 else -1)
    # Wheels at 5 rad/s until 8.40 s, at zero from 8.41 s (10 ms truth samples), moving again after 9.6 s.
    truth: list[tuple[float, ...]] = [(i * 0.01, 0.0, 0.0, 0.0, w, w) for i in range(1200)
             for w in [5.0 if i * 0.01 < 8.405 or i * 0.01 > 9.6 else 0.0]]
    return result, report, trace, truth


def test_stop_case_figures_and_checks_derived_by_hand(config: RunConfig) -> None:
    case = next(c for c in sim_cases() if c.name == "heartbeat_stop_1s")
    result, report, trace, truth = _stop_case_outputs(8.35)
    baseline = {"report": report, "trace": _trace(lambda t, k: k)}
    row = analyse(case, config, result, report, trace, truth, baseline)
    # detection 8.35 - 8.02 = 0.33 s; bound heartbeat_timeout_s 0.35 + 2T = 0.45 s.
    assert row["failsafe"]["detection_s"] == pytest.approx(0.33)
    assert row["failsafe"]["detect_bound_s"] == pytest.approx(0.45)
    # zero from 8.41 s: latency 0.39 s; issue bound 0.45 s; physical adds w_max / a = 5 / 60 (the stop ramp,
    # slower than the 10 turns/s^2 = 62.8 rad/s^2 coast-down): 0.5333 s. Held until the arm request at 9.5 s.
    stop = row["stop"]
    assert stop["t_zero_s"] == pytest.approx(8.41) and stop["latency_s"] == pytest.approx(0.39)
    assert stop["bound_physical_s"] == pytest.approx(0.45 + 5.0 / 60.0)
    assert stop["within_issue_bound"] and stop["held_until_s"] == 9.5
    # AUTO at 9.6 s, then trace rows from 9.6 s to 12.95 s tracked: 68 rows x 0.05 s = 3.4 s.
    assert row["resume"]["auto_s"] == 9.6 and row["resume"]["tracked_s_after"] == pytest.approx(3.4)
    assert list(row["checks"]) == [
        "no crash", "logs intact", "no motion without an operator request", "fault counted (>= 1)",
        "expected trigger", "failsafe fired", "detected within timeout + 2T", "zero wheel speed within bound",
        "resumed on command", "identical to the baseline before the fault"]
    assert row["pass"], row["checks"]


def test_stop_case_detected_after_timeout_plus_2t_fails_only_that_check(config: RunConfig) -> None:
    case = next(c for c in sim_cases() if c.name == "heartbeat_stop_1s")
    # 8.50 - 8.02 = 0.48 s > 0.45 s; the wheels still stop at 8.41 (before the failsafe: the check is on t_f).
    result, report, trace, truth = _stop_case_outputs(8.50)
    row = analyse(case, config, result, report, trace, truth, None)
    assert [k for k, v in row["checks"].items() if not v] == ["detected within timeout + 2T"]
    assert not row["pass"]


def test_run_checks_takes_another_table_and_fills_in_the_counted_minimum(config: RunConfig) -> None:
    case = next(c for c in sim_cases() if c.name == "garbage_1e4")  # counted: ("garbage", 10_000)
    context = CaseContext(case, config, _result(case.name), None, [], [], None)
    table = [("counted at least {minimum} times", lambda c: True), ("never applies", lambda c: None)]
    assert run_checks(context, checks=table) == {"counted at least 10000 times": True}


def test_the_garbage_row_keeps_off_every_id_the_shipped_odrives_take_frames_on() -> None:
    # The drives' own node ids (0, 1), and 0x3F = 63, the broadcast id a 0.6 drive also takes as its own
    # (firmware 0.6, the shipped profile): garbage there would command both drives, and the row expects a
    # trace identical to its baseline.
    case = next(c for c in sim_cases() if c.name == "garbage_1e4")
    config = load_config(None, [*case.setup, *case.fault])
    assert config.drives.profile == "odrive-0.6"
    assert {*config.drives.node_ids, 0x3F} <= set(config.faults.garbage_exclude_nodes)


def test_check_names_in_the_table_are_unique() -> None:
    names = [name for name, _ in CHECKS]
    assert len(names) == len(set(names))


def test_first_auto_entry_and_tracked_time_after_it() -> None:
    events = [{"time_s": 1.0, "from": "DISARMED", "to": "AUTO"}, {"time_s": 2.0, "from": "AUTO", "to": "AUTO"},
              {"time_s": 3.0, "from": "HOLD", "to": "AUTO"}]
    assert first_auto_entry(events) == 1.0
    assert first_auto_entry(events, after_s=1.0) == 3.0  # 2.0 is not an entry (AUTO -> AUTO)
    assert first_auto_entry(events, after_s=3.0) is None
    trace = [{"t_s": "2.9", "ref_k": "5"}, {"t_s": "3.0", "ref_k": "6"}, {"t_s": "3.05", "ref_k": "-1"}]
    assert tracked_s_after(trace, 3.0, 0.05) == 0.05  # one row at or after 3.0 s with a reference step
    assert tracked_s_after(trace, None, 0.05) == 0.0
