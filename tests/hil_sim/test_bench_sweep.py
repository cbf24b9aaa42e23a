"""``difftrack bench sweep --quick``: the benchmark's figures are computed from its own timings.

This checks what the benchmark reports, not how fast the engine is (that is
the benchmark's job, on an idle machine: bench/sweep.md).
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from hil_sim.bench.sweep_overhead import QUICK
from hil_sim.cli import main


def test_quick_bench_sweep_writes_its_figures_from_its_timings(tmp_path: Path) -> None:
    rc = main(["bench", "sweep", "--quick", "--out", str(tmp_path), "--no-progress"])
    doc = json.loads((tmp_path / "sweep.json").read_text())
    o, m = doc["overhead"], doc["memory"]
    # 4 samples x 2 periods, each way; the figures are the ratios of the best rounds (and of the medians).
    assert o["runs"] == 8 and all(len(v) == o["rounds"] == 1 for v in o["times_s"].values())
    best = {k: min(v) for k, v in o["times_s"].items()}
    med = {k: statistics.median(v) for k, v in o["times_s"].items()}
    assert o["overhead"] == best["1 worker"] / best["sequential"] - 1.0
    assert o["speedup_2_over_1"] == best["1 worker"] / best["2 workers"]
    assert o["speedup_of_medians"] == med["1 worker"] / med["2 workers"]
    # Every run of the memory sweep recorded, none failed; RSS sampled throughout.
    assert m["recorded"] == m["runs"] == QUICK["memory_runs"] and m["errors"] == 0
    assert m["rss_peak_mb"] >= m["rss_before_mb"] > 0 and len(m["samples"]) >= 2
    assert rc == (0 if all(doc["verdicts"].values()) else 1)
    md = (tmp_path / "sweep.md").read_text()
    assert "Overhead of the engine on one worker" in md and "Speed-up of 2 workers over 1" in md
