"""``difftrack bench timing``: what it measures and how it reports it (never the timings).

Unit parts: the cyclictest histogram parser and command, and the log
correlation behind the sample-to-actuation delay, on hand-made inputs. One
end-to-end ``--quick`` run (a few hundred cycles per period, the emulator in
its own process on a udp port of the test's own) checks the report's
structure and that its figures are consistent with each other.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from hil_sim.bench.timing_cyclictest import cyclictest_command, parse_cyclictest
from hil_sim.bench.timing_loop import ArmWhenReady, inherited_fifo
from hil_sim.commands.bench import build_parser
from hil_sim.harness import RunOptions, run
from hil_sim.latency_probe import Record, correlate, delay_stats
from hil_sim.run_config import load_config
from link.runtime.loop_config import LoopTimingConfig

# ------------------------------------------------------------------ cyclictest


def _ct_output(buckets: dict[int, int], total: int, overflows: int, max_us: int) -> str:
    lines = ["# /dev/cpu_dma_latency set to 0us", "# Histogram"]
    lines += [f"{us:06d} {n:06d}" for us, n in sorted(buckets.items())]
    lines += [f"# Total: {total:09d}", "# Min Latencies: 00012", "# Avg Latencies: 00025",
              f"# Max Latencies: {max_us:05d}", f"# Histogram Overflows: {overflows:05d}",
              "# Histogram Overflow at cycle number:", "# Thread 0:"]
    return "\n".join(lines) + "\n"


def test_parse_cyclictest_nearest_rank_percentiles_from_the_histogram():
    # 10 samples: five at 20 us, four at 25 us, one at 80 us.
    # p50: rank ceil(0.5 * 10) = 5 -> 20 us; p99: rank ceil(9.9) = 10 -> 80 us; p99.9 -> 80 us.
    out = parse_cyclictest(_ct_output({0: 0, 20: 5, 25: 4, 80: 1}, 10, 0, 80))
    assert out["cycles"] == 10
    assert out["p50_s"] == pytest.approx(20e-6)
    assert out["p99_s"] == pytest.approx(80e-6)
    assert out["p999_s"] == pytest.approx(80e-6)
    assert out["min_s"] == pytest.approx(12e-6) and out["max_s"] == pytest.approx(80e-6)
    assert out["p99_beyond_histogram"] is False


def test_parse_cyclictest_p999_exactly_on_a_rank_is_not_rounded_up():
    # 1000 samples, 999 at 30 us and one at 31 us: p99.9 is rank 99.9 * 1000 / 100 = 999 -> 30 us
    # (in floats 99.9 / 100 * 1000 = 999.0000000000001, whose ceiling 1000 would give 31 us)
    out = parse_cyclictest(_ct_output({30: 999, 31: 1}, 1000, 0, 31))
    assert out["p999_s"] == pytest.approx(30e-6)


def test_parse_cyclictest_percentile_beyond_the_histogram_is_the_max_flagged():
    # 100 samples, 98 in the histogram, 2 overflowed: p99 (rank 99) is past the last bucket
    out = parse_cyclictest(_ct_output({40: 98}, 100, 2, 25000))
    assert out["p99_s"] == pytest.approx(25000e-6)
    assert out["p99_beyond_histogram"] is True and out["overflows"] == 2


def test_parse_cyclictest_without_a_total_is_an_error():
    with pytest.raises(ValueError):
        parse_cyclictest("cyclictest: something went wrong\n")


def test_cyclictest_command_matches_the_loop_policy():
    fifo = LoopTimingConfig(sched_fifo_priority=80, cpu_dma_latency_us=0, cpu_affinity=(1,), mlockall=True)
    cmd, words = cyclictest_command("/usr/bin/cyclictest", fifo, 0.01, 500)
    assert cmd[cmd.index("-p") + 1] == "80" and cmd[cmd.index("-i") + 1] == "10000"
    assert cmd[cmd.index("-l") + 1] == "500" and cmd[cmd.index("-a") + 1] == "1"
    assert "-m" in cmd and "--laptop" not in cmd  # cyclictest holds PM QoS 0 itself, as the loop does
    assert "SCHED_FIFO 80" in words
    other = LoopTimingConfig()  # SCHED_OTHER, no PM QoS, no mlockall, not pinned
    cmd, words = cyclictest_command("cyclictest", other, 0.001, 300)
    assert "-p" not in cmd and "--laptop" in cmd and "-m" not in cmd and "-a" not in cmd
    assert cmd[cmd.index("-i") + 1] == "1000" and "SCHED_OTHER" in words


# ------------------------------------------------------------------ delay correlation

ENC, SP = 0x09, 0x0D


def _emu_sent(t: float, node: int, data: str) -> Record:
    return Record(t, node, ENC, data, False)


def _fw_rx(t: float, node: int, data: str) -> Record:
    return Record(t, node, ENC, data, True)


def _fw_sp(t: float, node: int, data: str) -> Record:
    return Record(t, node, SP, data, False)


def _emu_sp(t: float, node: int, data: str) -> Record:
    return Record(t, node, SP, data, True)


def test_correlate_measures_sample_to_actuation_per_cycle():
    # Encoder frames A (t 1.000) and B (t 1.010) for nodes 0 and 1. Cycle 1.004 took A and sent
    # S, applied at 1.005 on both wheels: sensor 4 ms, actuation 1 ms, total 5 ms. Cycle 1.014
    # took B and sent U, applied at 1.016 (node 0) and 1.015 (node 1): the later wheel counts,
    # so sensor 4 ms, actuation 2 ms, total 6 ms.
    emu = [_emu_sent(1.000, 0, "A0"), _emu_sent(1.000, 1, "A1"), _emu_sp(1.005, 0, "S0"), _emu_sp(1.005, 1, "S1"),
           _emu_sent(1.010, 0, "B0"), _emu_sent(1.010, 1, "B1"), _emu_sp(1.015, 1, "U1"), _emu_sp(1.016, 0, "U0")]
    fw = [_fw_rx(1.004, 0, "A0"), _fw_rx(1.004, 1, "A1"), _fw_sp(1.004, 0, "S0"), _fw_sp(1.004, 1, "S1"),
          _fw_rx(1.014, 0, "B0"), _fw_rx(1.014, 1, "B1"), _fw_sp(1.014, 0, "U0"), _fw_sp(1.014, 1, "U1")]
    got = correlate(fw, emu, (0, 1), substep_s=0.001)
    assert [(s.sensor_leg_s, s.actuation_leg_s, s.total_s) for s in got] == [
        pytest.approx((0.004, 0.001, 0.005)), pytest.approx((0.004, 0.002, 0.006))]
    stats = delay_stats(got)
    assert stats["cycles_measured"] == 2
    assert stats["total_max_s"] == pytest.approx(0.006)


def test_correlate_uses_the_older_wheel_sample_and_skips_a_robot_at_rest():
    # Node 1's newest sample is older (1.000) than node 0's (1.010): the cycle's sample is 1.000.
    # Then a cycle whose frames repeat the previous payloads (at rest) cannot be matched
    # unambiguously and is left out.
    emu = [_emu_sent(1.000, 0, "A0"), _emu_sent(1.000, 1, "A1"), _emu_sent(1.010, 0, "B0"),
           _emu_sp(1.013, 0, "S0"), _emu_sp(1.013, 1, "S1"),
           _emu_sent(1.020, 0, "B0"), _emu_sent(1.020, 1, "A1"), _emu_sp(1.023, 0, "S0"), _emu_sp(1.023, 1, "S1")]
    fw = [_fw_rx(1.004, 0, "A0"), _fw_rx(1.004, 1, "A1"), _fw_rx(1.012, 0, "B0"),
          _fw_sp(1.012, 0, "S0"), _fw_sp(1.012, 1, "S1"),
          _fw_rx(1.022, 0, "B0"), _fw_rx(1.022, 1, "A1"), _fw_sp(1.022, 0, "S0"), _fw_sp(1.022, 1, "S1")]
    got = correlate(fw, emu, (0, 1), substep_s=0.001)
    assert len(got) == 1
    assert got[0].sample_s == 1.000 and got[0].total_s == pytest.approx(0.013)


def test_correlate_skips_a_cycle_whose_setpoint_never_arrived():
    emu = [_emu_sent(1.000, 0, "A0"), _emu_sent(1.000, 1, "A1"), _emu_sp(1.005, 0, "S0")]  # S1 lost
    fw = [_fw_rx(1.004, 0, "A0"), _fw_rx(1.004, 1, "A1"), _fw_sp(1.004, 0, "S0"), _fw_sp(1.004, 1, "S1")]
    assert correlate(fw, emu, (0, 1), substep_s=0.001) == []


def test_correlate_groups_a_cycle_by_drive_when_each_setpoint_has_its_own_send_time():
    # can.log stamps each frame with its own time: the cycle's two setpoints 0.2 ms apart are one
    # cycle (a new one starts with a second setpoint to a drive), its time the first one's
    emu = [_emu_sent(1.000, 0, "A0"), _emu_sent(1.000, 1, "A1"), _emu_sp(1.006, 0, "S0"), _emu_sp(1.006, 1, "S1"),
           _emu_sent(1.010, 0, "B0"), _emu_sent(1.010, 1, "B1"), _emu_sp(1.016, 0, "U0"), _emu_sp(1.016, 1, "U1")]
    fw = [_fw_rx(1.0011, 0, "A0"), _fw_rx(1.0012, 1, "A1"), _fw_sp(1.0041, 0, "S0"), _fw_sp(1.0043, 1, "S1"),
          _fw_rx(1.0111, 0, "B0"), _fw_rx(1.0112, 1, "B1"), _fw_sp(1.0141, 0, "U0"), _fw_sp(1.0143, 1, "U1")]
    got = correlate(fw, emu, (0, 1), substep_s=0.001)
    assert [(s.cycle_s, s.sensor_leg_s, s.total_s) for s in got] == [
        pytest.approx((1.0041, 0.0041, 0.006)), pytest.approx((1.0141, 0.0041, 0.006))]


def test_the_loop_runs_operator_asks_again_while_the_first_arming_is_refused_and_not_once_armed(tmp_path: Path):
    # What a loaded machine did to the quick bench: data of a drive not in yet at the first cycle. Here every
    # frame from the drives is lost for the first 0.05 s (lockstep, the emulator on a virtual bus, T = 50 ms),
    # so the arming at cycle 0 (and at 0.05 s, the window's end) is refused. Asked once, as the harness's
    # default operator does, the run ends right there; the bench's operator asks again every 20 ms until
    # the supervisor leaves DISARMED, then never again: one arming, and the run reaches its reference's end.
    config = load_config(None, ["faults.drop_window_start_s=0.0", "faults.drop_window_duration_s=0.05",
                                "faults.bus_directions=rx", "scenario.duration_s=1.0"])

    def arming(out: str, operator: ArmWhenReady | None = None) -> tuple[list[str], dict]:
        report = run(config, RunOptions(plant="realistic", clock="sim", bus=f"virtual:arm-{out}",
                                        out_dir=tmp_path / out, progress=False, plot=False), operator=operator).report
        asked = [e["reason"] for e in report["events"] if e["reason"].startswith(("arming refused", "operator arm"))]
        return asked, report

    once, report_once = arming("once")
    assert len(once) == 1 and once[0].startswith("arming refused") and not report_once["completed"]
    again, report_again = arming("again", operator=ArmWhenReady())
    assert again[-1] == "operator arm; pre-arm checks passed" and again.count(again[-1]) == 1
    assert all(r.startswith("arming refused") for r in again[:-1]) and len(again) >= 2
    assert report_again["completed"]


# ------------------------------------------------------------------ the quick bench, end to end


def test_quick_bench_reports_consistent_figures_for_both_periods_and_both_samplings(
        tmp_path: Path, free_udp_port: int):
    args = build_parser().parse_args(["timing", "--quick", "--out", str(tmp_path),
                                      "--port", str(free_udp_port)])
    assert args.bench_run(args) == 0
    result = json.loads((tmp_path / "timing.json").read_text(encoding="utf-8"))
    md = (tmp_path / "timing.md").read_text(encoding="utf-8")
    assert result["cycles"] == 300 and result["runs"] == 1 and result["modes"] == ["grid", "lock"]
    assert result["emulator_fifo"] is None  # quick runs change no scheduling policy
    assert [p["period_s"] for p in result["periods"]] == [0.01, 0.001]
    assert result["encoder_period_s"] == {"0.01": 0.01, "0.001": 0.001}  # the 1 ms loop gets a 1 ms stream
    have_ct = shutil.which("cyclictest") is not None
    assert result["cyclictest"]["available"] == have_ct
    for per in result["periods"]:
        assert f"## T = {1e3 * per['period_s']:g} ms" in md
        (r,) = per["runs"]
        assert set(r["loops"]) == {"grid", "lock"}
        for mode, lp in r["loops"].items():
            assert "error" not in lp
            assert lp["cycles"] == 300, lp["events"]  # the run is capped at exactly the cycles asked for
            assert lp["overrun_pct"] == pytest.approx(100.0 * lp["overruns"] / lp["cycles"])
            assert lp["lateness_p50_s"] <= lp["lateness_p99_s"] <= lp["lateness_p999_s"] <= lp["lateness_max_s"]
            assert lp["compute_p50_s"] <= lp["compute_p99_s"]
            assert lp["sensor_age_p50_s"] <= lp["sensor_age_p99_s"] <= lp["sensor_age_max_s"]
            assert lp["options"]["gc_freeze"]["applied"] is True  # the run's own options report is kept
            # the sampling asked for is the one the run reports
            assert lp["sample_sync"]["mode"] == {"grid": "none", "lock": "encoder_stream"}[mode]
            assert lp["sample_sync"]["applied"] is (mode == "lock")
            assert 0.0 < lp["bus_load_total"] < 1.0
            d = lp["delay"]
            if per["period_s"] == 0.01:
                # 3 s: the robot moved, and its cycles were matched across the two logs (at 1 ms the
                # 0.3 s run may end before a loaded machine has even confirmed the arming)
                assert d["cycles_measured"] > 0
            if d.get("cycles_measured"):
                assert d["sensor_leg_p50_s"] >= 0.0 and d["total_p50_s"] <= d["total_p99_s"] <= d["total_max_s"]
                # the sample is at most one encoder period (10 ms) plus the bus old at the median
                assert d["sensor_leg_p50_s"] < 0.1
            m = per["median"][mode]
            assert m["lateness_p99_s"] == lp["lateness_p99_s"]  # the median of one run is that run
            assert m["delay_total_p50_s"] == d.get("total_p50_s")
            if have_ct and "error" not in r["cyclictest"]:
                ct = r["cyclictest"]
                assert "-l 300" in ct["command"] and "--laptop" in ct["command"] and "SCHED_OTHER" in ct["policy"]
                assert 0 < ct["cycles"] <= 300 and ct["p50_s"] <= ct["p99_s"] <= ct["max_s"]
                assert r["ratio_p99"][mode] == pytest.approx(lp["lateness_p99_s"] / ct["p99_s"])
                assert m["ratio_p99"] == pytest.approx(lp["lateness_p99_s"] / ct["p99_s"])
            else:
                assert r["ratio_p99"] == {} and m["ratio_p99"] is None
        names = [t["figure"] for t in per["targets"]]
        delay = ["sensor_age_p99_s", "delay_total_p50_s", "delay_total_p99_s"]
        assert names == (["ratio_p99", "overrun_pct", *delay] if per["period_s"] == 0.01 else ["overrun_pct", *delay])
        for t in per["targets"]:
            assert t["mode"] == "lock" and t["value"] == per["median"]["lock"][t["figure"]]
            assert t["others"] == {"grid": per["median"]["grid"][t["figure"]]}
            assert t["met"] is (None if t["value"] is None else t["value"] <= t["limit"] + 1e-9)


def test_bench_timing_without_install_says_how_and_never_runs_apt_get(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # A PATH with no cyclictest and an apt-get that leaves a mark when run:
    # without --install the mark must not appear, and the answer says how to install.
    from hil_sim.bench.timing_cyclictest import ensure_cyclictest

    mark = tmp_path / "apt-get-ran"
    apt = tmp_path / "apt-get"
    apt.write_text(f"#!/bin/sh\n: > {mark}\nexit 1\n")
    apt.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    exe, detail = ensure_cyclictest(install=False)
    assert exe is None and not mark.exists()
    assert "apt-get install rt-tests" in detail and "--install" in detail
    assert build_parser().parse_args(["timing"]).install is False
    assert build_parser().parse_args(["timing", "--install"]).install is True
    # With it, apt-get is what is tried (here it fails, softly).
    exe, detail = ensure_cyclictest(install=True)
    assert exe is None and mark.exists() and "could not install rt-tests" in detail


def test_inherited_fifo_off_leaves_the_policy_alone():
    before = os.sched_getscheduler(0)
    with inherited_fifo(None) as what:
        assert what == "off" and os.sched_getscheduler(0) == before


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no sched_setscheduler here")
def test_inherited_fifo_applies_for_the_block_and_restores_or_says_why_not():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    with inherited_fifo(10) as what:
        if what.startswith("not applied"):  # no privilege: the block ran as it was
            assert os.sched_getscheduler(0) == before[0]
        else:
            assert what == "SCHED_FIFO 10" and os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 10
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
