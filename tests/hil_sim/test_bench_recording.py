"""The benches' recording rows (``bench speed``, ``bench timing --recording``): what they measure, never how fast.

Each compares the loop without a recording, with ``run.mcap`` and with
``run.mcap`` and the live view; the figures are checked for being there and
consistent with each other, the targets are reported, not asserted (timings
belong to the benches' own runs, on a machine left alone).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_sim.bench.speed_recording import CONTROL, VARIANTS, recording_cost, recording_markdown
from hil_sim.commands.bench import build_parser


def test_the_speed_rows_measure_each_way_against_no_recording() -> None:
    row = recording_cost(0.05, 1.0, 1)
    assert row["period_s"] == 0.05 and set(VARIANTS) == {"off", "mcap", "mcap+live"}
    assert set(row["variants"]) == {*VARIANTS, CONTROL}
    assert row["spread_pct"] == row["variants"][CONTROL]["cpu_change_pct"]
    for name, v in row["variants"].items():
        assert v["cpu_p50_us"] > 0.0 and v["compute_p50_us"] > 0.0 and v["per_cycle_us"] > 0.0
        # Each change is of this way's figure over the figures without a recording, of the same run.
        off = row["variants"]["off"]
        assert v["cpu_change_pct"] == pytest.approx(100.0 * (v["cpu_p50_us"] / off["cpu_p50_us"] - 1.0))
        assert (v["cpu_change_pct"] == 0.0) == (name == "off")
        # The recorder's own time on the cycle: timed only where there is a recorder. (How it compares with
        # the cycle is the bench's figure: a loaded machine can stretch any one call.)
        assert ("recorder_p50_us" in v) == (name in ("mcap", "mcap+live"))
        if "recorder_p50_us" in v:
            assert 0.0 < v["recorder_p50_us"] <= v["recorder_p99_us"]
            assert v["recorder_share_pct"] == pytest.approx(100.0 * v["recorder_p50_us"] / off["cpu_p50_us"])
    assert isinstance(row["met"], bool) and isinstance(row["recorder_met"], bool)
    table = recording_markdown([row])
    assert sum(line.startswith("| 0.05 s |") for line in table) == len(VARIANTS) + 1


@pytest.mark.wall
def test_bench_timing_recording_runs_the_lock_mode_three_ways(tmp_path: Path, free_udp_port: int) -> None:
    args = build_parser().parse_args(["timing", "--quick", "--recording", "--periods", "0.01", "--modes", "lock",
                                      "--cycles", "60", "--no-cyclictest", "--out", str(tmp_path),
                                      "--port", str(free_udp_port)])
    assert args.bench_run(args) == 0
    result = json.loads((tmp_path / "timing.json").read_text(encoding="utf-8"))
    [per] = result["recording"]
    assert per["period_s"] == 0.01 and set(per["median"]) == set(VARIANTS)
    for name, m in per["median"].items():
        # 60 slots of 10 ms: fewer cycles when a loaded machine made the loop skip slots.
        assert 0 < m["cycles"] <= 60 and m["compute_p50_s"] > 0.0
        assert (m["dropped"] is None) == (name == "off")  # a recording reports what it lost: nothing here
        assert m["dropped"] in (None, 0)
    assert per["median"]["off"]["compute_change_pct"] == 0.0
    assert "## Recording (run.mcap, live view): the wall-clock loop" in (tmp_path / "timing.md").read_text()
