"""The fault campaign: a shortened run of ``difftrack bench faults`` and the checks it relies on.

The quick campaign (an 8 s path, a dozen simulated-time cases, their bus and
drive rows again on the CiA 402 family with its own three, their baselines, a
few thousand fuzz inputs) runs once for the module through the CLI; each case
must pass its stated expectation. The log and trace checks,
the stop-time measurement and the operator are also tested on their own,
against inputs built by hand, so they are seen to fail when they should.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from firmware_model.feedback import DriveFeedback
from firmware_model.supervisor_io import Mode, State
from hil_sim.bench.faults_families import BUS_AND_DRIVE_ROWS, FAMILIES, family_cases
from hil_sim.campaign.cases import sim_cases
from hil_sim.campaign.checks import run_checks
from hil_sim.campaign.context import CaseContext
from hil_sim.campaign.logcheck import check_trace, compare
from hil_sim.campaign.operator import Operator, OperatorPolicy
from hil_sim.campaign.outputs import self_resumes, stop_time
from hil_sim.campaign.simrun import full_disk_check, run_sim
from hil_sim.cli import main
from hil_sim.run_config import load_config

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_bench_faults")

QUICK = [c.name for c in sim_cases(quick=True)]
BASELINES = ["baseline_gcs_required", "baseline_enabled_enabled_pose_delay_s"]
#: The quick rows again on CiA 402 drives (``NAME@cia402``), and the CANopen-only rows.
QUICK_CIA402 = [c.name for c in family_cases(FAMILIES["cia402"], quick=True)]
#: Their baseline: the CiA 402 family selected, with its encoder time-out (bench/faults_families.py).
CIA402_BASELINE = "baseline_protocol_encoder_timeout_s"

@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("bench")
    rc = main(["bench", "faults", "--quick", "--no-process", "--no-progress", "--fuzz-inputs", "1500",
               "--out", str(out), "--runs", str(out / "runs")])
    data = json.loads((out / "faults.json").read_text())
    return rc, data, out


def _row(data: dict[str, Any], name: str) -> dict[str, Any]:
    return next(r for r in data["cases"] if r["name"] == name)


def test_quick_campaign_writes_json_and_a_table_row_per_case(campaign: tuple[int, dict[str, Any], Path]) -> None:
    rc, data, out = campaign
    names = [r["name"] for r in data["cases"]]
    # Baselines: the default setup, the ground-station case's, the external pose's and the CiA 402 family's.
    assert sorted(names) == sorted({"baseline", *BASELINES, CIA402_BASELINE, *QUICK, *QUICK_CIA402})
    # Every quick bus and drive row is there on both families.
    assert {n.split("@")[0] for n in QUICK_CIA402} >= {n for n in QUICK if n in BUS_AND_DRIVE_ROWS}
    table = (out / "faults.md").read_text()
    for r in data["cases"]:
        assert f"| {r['title']} |" in table
    assert rc == (0 if data["summary"]["passed"] == data["summary"]["rows"]
                  and all(f["ok"] for f in data["fuzz"]) else 1)


@pytest.mark.parametrize("name", ["baseline", *BASELINES, CIA402_BASELINE, *QUICK, *QUICK_CIA402])
def test_case_passes_its_expectation(campaign: tuple[int, dict[str, Any], Path], name: str) -> None:
    row = _row(campaign[1], name)
    assert row["pass"], {k: v for k, v in row["checks"].items() if not v}


def test_no_crash_and_no_exception_escaped_anywhere(campaign: tuple[int, dict[str, Any], Path]) -> None:
    s = campaign[1]["summary"]
    assert s["crashes"] == 0 and s["escaped_exceptions"] == 0
    for f in campaign[1]["fuzz"]:
        assert f["inputs"] == 1500 and f["escaped"] == 0


def test_every_stop_case_has_its_latency_and_both_bounds(campaign: tuple[int, dict[str, Any], Path]) -> None:
    stops = [r for r in campaign[1]["cases"] if r["response"] == "stop"]
    odrive = {"burst_0.5s", "heartbeat_stop_1s", "silent_idle", "gcs_lost", "overruns", "second_master",
              "duplicate_node"}
    cia402 = {f"{n}@cia402" for n in odrive & BUS_AND_DRIVE_ROWS} | {"nmt_stop@cia402", "node_reboot@cia402",
                                                                     "node_bus_off@cia402"}
    assert {r["name"] for r in stops} == odrive | cia402 | {"pose_lost"}
    for r in stops:
        st = r["stop"]
        assert st["latency_s"] is not None and st["latency_s"] > 0.0
        assert st["bound_physical_s"] >= st["bound_issue_s"]  # the physical bound adds w_max / a
        assert r["failsafe"]["detection_s"] <= r["failsafe"]["detect_bound_s"] + 1e-9


@pytest.mark.parametrize("name", ["duplicate_10pct", "duplicate_10pct@cia402"])
def test_duplicates_change_nothing_the_trace_equals_the_baseline(campaign: tuple[int, dict[str, Any], Path],
                                                                 name: str) -> None:
    row = _row(campaign[1], name)
    assert row["identical"] and row["fault_count"] > 0


def test_error_frame_flood_changes_nothing_the_trace_equals_the_baseline(
        campaign: tuple[int, dict[str, Any], Path]) -> None:
    # every error frame makes a recv raise; the drive client skips it within its budget, so
    # the feedback and everything after it are the baseline's
    row = _row(campaign[1], "error_frames_1000")
    assert row["identical"] and row["fault_count"] >= 5_000


def test_a_case_is_bit_for_bit_repeatable(tmp_path: Path) -> None:
    case = next(c for c in sim_cases(quick=True) if c.name == "heartbeat_stop_1s")
    for name in ("a", "b"):
        assert not run_sim(name, case, case.setup, tmp_path / name, quick=True)["crashed"]
    assert (tmp_path / "a" / "trace.csv").read_bytes() == (tmp_path / "b" / "trace.csv").read_bytes()
    # each run has a bus of its own (virtual:campaign-a, -b), which can.log names in every record
    log_a, log_b = ((tmp_path / n / "can.log").read_text() for n in ("a", "b"))
    assert " virtual:campaign-a " in log_a and " virtual:campaign-b " in log_b
    assert log_a.replace(" virtual:campaign-a ", " BUS ") == log_b.replace(" virtual:campaign-b ", " BUS ")


# ---------------------------------------------------------------- the checks themselves

K = [(True, 0x09, False, False, b"\x01"), (False, 0x0D, False, False, b"\x02"), (True, 0x01, False, False, b"\x03")]


def test_log_equal_to_the_witness_passes() -> None:
    assert compare("x", K, K, [0.0, 0.1, 0.2]).ok


def test_log_missing_a_record_fails_as_missing() -> None:
    c = compare("x", K, [K[0], K[2]], [0.0, 0.2])
    assert not c.ok and c.missing == 1 and c.extra == 0


def test_log_with_a_record_twice_fails_as_extra() -> None:
    c = compare("x", K, [K[0], K[1], K[1], K[2]], [0.0, 0.1, 0.1, 0.2])
    assert not c.ok and c.extra == 1 and c.missing == 0


def test_log_out_of_order_fails_even_with_every_record_present() -> None:
    c = compare("x", K, [K[1], K[0], K[2]], [0.0, 0.1, 0.2])
    assert not c.ok and not c.in_order and c.missing == 0 and c.extra == 0


def test_log_time_going_back_fails() -> None:
    assert not compare("x", K, K, [0.0, 0.2, 0.1]).ok


def test_prefix_check_counts_the_unwritten_tail_of_a_killed_process() -> None:
    c = compare("x", K, K[:2], [0.0, 0.1], prefix=True)
    assert c.lost_tail == 1 and not c.ok
    assert compare("x", K, K, [0.0, 0.1, 0.2], prefix=True).ok


def _trace(path: Path, ks: list[int], ts: list[float]) -> Path:
    path.write_text("k,t_s,ref_k\n" + "".join(f"{k},{t!r},-1\n" for k, t in zip(ks, ts, strict=True)))
    return path


def test_trace_check_accepts_one_row_per_cycle_and_catches_a_gap_or_a_count_mismatch(tmp_path: Path) -> None:
    good = _trace(tmp_path / "a.csv", [0, 1, 2], [0.0, 0.05, 0.15])  # a skipped slot is no gap in cycles
    assert check_trace(good, cycles=3, period_s=0.05, sim=True).ok
    assert not check_trace(good, cycles=4, period_s=0.05, sim=True).ok
    gap = _trace(tmp_path / "b.csv", [0, 1, 3], [0.0, 0.05, 0.1])
    assert not check_trace(gap, cycles=3, period_s=0.05, sim=True).ok
    off_grid = _trace(tmp_path / "c.csv", [0, 1], [0.0, 0.07])
    assert not check_trace(off_grid, cycles=2, period_s=0.05, sim=True).ok


def test_stop_time_is_the_first_sample_after_which_the_wheels_stay_below_zero_speed() -> None:
    # Samples every 10 ms: moving, then stopped at 0.03, a blip at 0.05 (moving again), stopped from 0.06.
    truth = [(t, 0, 0, 0, w, 0.0) for t, w in ((0.0, 3.0), (0.01, 1.0), (0.02, 0.2), (0.03, 0.0), (0.04, 0.0),
                                                (0.05, 0.3), (0.06, 0.01), (0.07, 0.0))]
    t_zero, w_max = stop_time(truth, 0.0, 1.0)
    assert t_zero == 0.06 and w_max == 3.0
    assert stop_time(truth, 0.0, 0.055)[0] is None  # still turning at the last sample before 0.055


def test_self_resume_is_a_transition_into_motion_without_an_operator_reason() -> None:
    events = [{"time_s": 1.0, "from": "FAILSAFE", "to": "AUTO", "reason": "operator mode after failsafe cleared"},
              {"time_s": 2.0, "from": "ARMING", "to": "AUTO", "reason": "armed: both drives confirmed"},
              {"time_s": 3.0, "from": "FAILSAFE", "to": "AUTO", "reason": "triggers cleared"}]
    assert self_resumes(events) == [events[2]]


def _fb(error: int = 0) -> DriveFeedback:
    return DriveFeedback(heartbeat_time_s=0.0, axis_state=8, axis_error=error, encoder_time_s=0.0)


def test_operator_waits_for_triggers_to_stay_clear_then_asks_for_auto_once_per_retry() -> None:
    op = Operator(OperatorPolicy(arm_at_s=0.0, retry_s=0.5, settle_s=0.5))
    drives = (_fb(), _fb())
    assert op.decide(0.0, State.FAILSAFE, ("heartbeat_lost_left",), drives) is None
    assert op.decide(0.1, State.FAILSAFE, (), drives) is None  # clear since 0.1
    assert op.decide(0.55, State.FAILSAFE, (), drives) is None  # 0.45 s clear: not yet
    req = op.decide(0.6, State.FAILSAFE, (), drives)
    assert req is not None and req.mode is Mode.AUTO and not req.arm
    assert op.decide(0.65, State.FAILSAFE, (), drives) is None  # retry interval


def test_operator_clears_latched_drive_errors_before_arming() -> None:
    op = Operator(OperatorPolicy(arm_at_s=0.0, retry_s=0.5))
    first = op.decide(0.0, State.DISARMED, (), (_fb(0x1000000), _fb()))
    assert first is not None and first.disarm and not first.arm
    second = op.decide(0.5, State.DISARMED, (), (_fb(), _fb()))
    assert second is not None and second.arm and second.mode is Mode.AUTO


# ---------------------------------------------------------------- full disk and a second ground station

def _context(case_name: str, *, report: dict[str, Any], result: dict[str, Any] | None = None,
             truth: list[tuple[float, ...]] | None = None,
             baseline_truth: list[tuple[float, ...]] | None = None) -> CaseContext:
    case = next(c for c in sim_cases(quick=True) if c.name == case_name)
    config = load_config(None, list(case.setup))
    return CaseContext(case, config, result or {}, report, [], truth or [],
                       {"report": None, "trace": [], "truth": baseline_truth or []})


def test_full_disk_check_fails_without_counted_errors_or_with_an_attempt_unaccounted() -> None:
    # 192 cycles: 182 rows handed to the file + 10 failed writes account for every one of them.
    good = {"trace_rows": 182, "trace_write_errors": 10}
    assert full_disk_check("trace.csv", good, 192)["ok"]
    assert not full_disk_check("trace.csv", {"trace_rows": 192, "trace_write_errors": 0}, 192)["ok"]
    assert not full_disk_check("trace.csv", {"trace_rows": 180, "trace_write_errors": 10}, 192)["ok"]
    assert not full_disk_check("can.log", {"can": {"log_records": 5, "log_write_errors": 0}}, 5)["ok"]


def test_wheels_identical_to_the_baseline_fails_when_one_sample_differs() -> None:
    truth = [(0.0, 0, 0, 0, 1.0, 1.0), (0.01, 0, 0, 0, 2.0, 2.0)]
    ctx = _context("disk_full", report={}, truth=truth, baseline_truth=list(truth))
    assert run_checks(ctx)["wheels identical to the baseline"]
    ctx = _context("disk_full", report={}, truth=truth, baseline_truth=[truth[0], (0.01, 0, 0, 0, 2.0, 2.1)])
    assert not run_checks(ctx)["wheels identical to the baseline"]


def test_second_station_checks_fail_on_a_lost_control_a_peak_above_the_limit_or_a_changed_limit() -> None:
    limit = load_config(None, []).robot.max_wheel_speed_radps
    assert limit is not None
    held = {"gcs": {"second_station": {"in_control_at_end": [255, 190], "commands_not_in_control": 40}}}
    taken = {"gcs": {"second_station": {"in_control_at_end": [254, 190], "commands_not_in_control": 40}}}
    truth = [(0.0, 0, 0, 0, 0.5 * limit, 0.5 * limit)]

    def report(peak: float, ended: float) -> dict[str, Any]:
        return {"limits": {"peak_wheel_speed_radps": peak}, "config": {"robot": {"max_wheel_speed_radps": ended}}}

    name = "wheel limit holds (peak <= limit, limit unchanged)"
    ok = run_checks(_context("second_gcs", report=report(0.5 * limit, limit), result=held, truth=truth))
    assert ok[name] and ok["the station that armed keeps control"] and ok["fault counted (>= 10)"]
    assert not run_checks(_context("second_gcs", report=report(0.5 * limit, limit), result=taken,
                                   truth=truth))["the station that armed keeps control"]
    assert not run_checks(_context("second_gcs", report=report(2.4 * limit, limit), result=held, truth=truth))[name]
    assert not run_checks(_context("second_gcs", report=report(0.5 * limit, 0.0), result=held, truth=truth))[name]
    fast = [(0.0, 0, 0, 0, 1.5 * limit, 0.0)]  # the emulated wheel faster than any command allowed
    assert not run_checks(_context("second_gcs", report=report(0.5 * limit, limit), result=held, truth=fast))[name]
