"""``difftrack bench mavlink --quick``: what the benchmark measures (never its timings)."""

from __future__ import annotations

import json
from pathlib import Path

from hil_sim.bench.mavlink import SinkGcs, summarise
from hil_sim.cli import main


def test_bench_mavlink_quick_measures_runs_with_and_without_the_endpoint(tmp_path: Path) -> None:
    assert main(["bench", "mavlink", "--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    doc = json.loads((tmp_path / "mavlink.json").read_text())
    assert doc["quick"] is True and doc["pairs"] == 1 and set(doc["settings"]) == {"in-process"}
    s = doc["settings"]["in-process"]
    for variant in ("without", "with"):
        # 6 s of simulated time at T = 0.05 s: 120 cycles, each timed
        assert s[variant]["samples"] == 120
        assert 0.0 < s[variant]["p50_s"] <= s[variant]["p99_s"]
    assert s["endpoint"]["samples"] == 120 and 0.0 < s["endpoint"]["p50_s"] <= s["endpoint"]["p99_s"]
    assert abs(s["difference_share_p50_s"] - (s["with"]["p50_s"] / s["without"]["p50_s"] - 1.0)) < 1e-9
    # the endpoint did stream: the telemetry left the vehicle
    assert s["runs"]["True"][0]["datagrams_received_by_gcs"] > 0
    assert "| in-process |" in (tmp_path / "mavlink.md").read_text()


def test_summary_compares_pairs_and_pools_the_cycles() -> None:
    # Hand-made runs of 100 cycles: without 100 us in both pairs, with 103 us and 102 us.
    us = 1e-6
    without = [{"compute_s": [100 * us] * 100, "cost_s": []} for _ in range(2)]
    with_ = [{"compute_s": [103 * us] * 100, "cost_s": [3 * us] * 100},
             {"compute_s": [102 * us] * 100, "cost_s": [2 * us] * 100}]
    s = summarise({False: without, True: with_})
    # pooled: the 100th of the 200 sorted samples (nearest rank) is the last 102 -> +2 %, met (<= 3 %)
    assert s["without"]["p50_s"] == 100 * us and s["with"]["p50_s"] == 102 * us
    assert abs(s["difference_share_p50_s"] - 0.02) < 1e-9 and s["met_p50_s"] is True
    # pair by pair: 3 and 2 us; the median (nearest rank of two: the smaller) 2 us of 100 us
    assert [round(d / us, 6) for d in s["pair_differences_p50_s"]] == [3.0, 2.0]
    assert abs(s["pair_difference_share_p50_s"] - 0.02) < 1e-9
    assert s["endpoint"]["p50_s"] == 2 * us and s["endpoint"]["samples"] == 200


def test_sink_gcs_process_starts_and_stops() -> None:
    sink = SinkGcs()
    try:
        assert 0 < sink.port < 65536
    finally:
        sink.close()
    assert sink.datagrams == 0
