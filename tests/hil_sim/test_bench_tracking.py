"""``difftrack bench tracking --quick``: what the benchmark measures (not how fast)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from hil_sim.bench import _with_default_out, default_out_dir
from hil_sim.bench.tracking import QUICK_OUT_DIR, FullResultsError, out_dir_for, run_bench
from hil_sim.bench.tracking_cells import CONTROLLERS, PLANTS, QUICK_PERIODS, QUICK_SCENARIOS, REALISTIC_ONLY
from hil_sim.bench.tracking_plots import PLOT_DATA_FILE, QUICK_PLOT_CELLS
from hil_sim.cli import main
from hil_sim.commands.bench import build_parser

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_bench_tracking")

KEYS = ("rms_position_error_m", "max_position_error_m", "final_position_error_m",
        "rms_cross_track_error_m", "max_cross_track_error_m", "final_cross_track_error_m",
        "settling_time_s", "peak_wheel_speed_radps", "peak_demanded_wheel_speed_radps",
        "peak_actual_wheel_speed_radps", "saturated_steps", "clock_lag_s",
        "rms_cross_track_after_5s_m", "final_estimated_cross_track_error_m")


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("bench")
    doc = run_bench(out, quick=True, workers=0, progress=False, plots=False)
    return doc, out


def cell(doc: dict, controller: str, scenario: str, plant: str) -> dict:
    (c,) = [c for c in doc["cells"] if (c["controller"], c["scenario"], c["plant"]) == (controller, scenario, plant)]
    return c


def test_quick_bench_has_every_cell_with_every_figure(quick: tuple[dict, Path]) -> None:
    doc, out = quick
    # controllers x scenarios x periods x plants, each once (a row that
    # compensates the emulated drives' lag on the realistic plant only).
    n = (len(CONTROLLERS) * len(PLANTS) - len(REALISTIC_ONLY)) * len(QUICK_SCENARIOS) * len(QUICK_PERIODS)
    assert len(doc["cells"]) == n == doc["meta"]["cells"]
    assert len({(c["controller"], c["scenario"], c["period_s"], c["plant"]) for c in doc["cells"]}) == n
    for c in doc["cells"]:
        assert "error" not in c, c
        for k in KEYS:
            assert k in c
        # A re-timed reference (time scaling) is driven to its end: at least the nominal steps.
        assert c["completed"] and c["steps"] >= round(5.0 / c["period_s"])
        # The firmware's limiter bounds what is commanded, whatever was demanded.
        assert c["peak_wheel_speed_radps"] <= c["max_wheel_speed_radps"] + 1e-9
        assert c["peak_demanded_wheel_speed_radps"] >= c["peak_wheel_speed_radps"] - 1e-9
        assert 0 <= c["saturated_steps"] <= c["steps"]
        assert c["rms_cross_track_error_m"] <= c["max_cross_track_error_m"] + 1e-12
    on_disk = json.loads((out / "tracking.json").read_text())
    assert on_disk["meta"]["quick"] is True and len(on_disk["cells"]) == n


def test_quick_bench_shows_the_line_offset_kept_by_the_paper_and_removed_by_the_rejoin(
        quick: tuple[dict, Path]) -> None:
    doc, _ = quick
    # Theorem 4.7 case 1: w_tilde on a line leaves the 0.3 m sideways offset as
    # it is (ideal plant: to rounding); the re-join plan removes it.
    paper = cell(doc, "paper", "line", "ideal")
    assert paper["final_cross_track_error_m"] == pytest.approx(0.3, abs=1e-6)
    assert paper["settling_time_s"] is None
    improved = cell(doc, "paper+improved", "line", "ideal")
    assert improved["final_cross_track_error_m"] < 1e-3
    assert improved["settling_time_s"] is not None
    # The position error is against the reference the controller was given:
    # without time scaling its clock is time itself.
    assert paper["clock_lag_s"] == pytest.approx(0.0, abs=1e-9)  # t_s and k T differ by rounding only


def test_quick_bench_markdown_has_targets_tables_and_every_cell(quick: tuple[dict, Path]) -> None:
    _, out = quick
    md = (out / "tracking.md").read_text()
    assert "## Targets" in md
    assert "## Compute per step" in md
    for plant in PLANTS:
        assert f"## The fair table, {plant} plant" in md
        assert f"## Head to head, {plant} plant" in md
        assert f"## What each improvement changes, {plant} plant" in md
    rows = [line for line in md.splitlines() if line.startswith("| ideal |") or line.startswith("| realistic |")]
    assert len(rows) == ((len(CONTROLLERS) * len(PLANTS) - len(REALISTIC_ONLY))
                         * len(QUICK_SCENARIOS) * len(QUICK_PERIODS))
    assert "as the firmware sees it" in md


def test_quick_bench_times_every_controller_and_measures_the_effort(quick: tuple[dict, Path]) -> None:
    doc, _ = quick
    # One compute row per controller at the quick period, p99 never below the median.
    assert [c["controller"] for c in doc["compute"]] == list(CONTROLLERS)
    for c in doc["compute"]:
        assert 0.0 < c["median_us"] <= c["p99_us"] and c["steps"] == round(5.0 / 0.1)
    # Effort: from 0.3 m and 0.1 m offsets every controller accelerates its wheels.
    for c in doc["cells"]:
        assert c["rms_wheel_accel_radps2"] > 0.0
        # The firmware's limiter holds each command change to 60 rad/s^2 (+ rounding).
        assert c["rms_wheel_accel_radps2"] <= 60.0 * (1 + 1e-9)


def test_bench_tracking_cli_with_workers_writes_results_and_a_plot(tmp_path: Path) -> None:
    rc = main(["bench", "tracking", "--quick", "--out", str(tmp_path), "--no-progress", "--workers", "2"])
    assert rc == 0
    doc = json.loads((tmp_path / "tracking.json").read_text())
    assert doc["meta"]["workers"] == 2
    pngs = list(tmp_path.glob("*.png"))
    assert len(pngs) == 1 and 0 < pngs[0].stat().st_size < 200_000
    assert f"]({pngs[0].name})" in (tmp_path / "tracking.md").read_text()
    # Readable: at least 1400 px wide (11 in at 150 dpi: 1650 px).
    with Image.open(pngs[0]) as im:
        assert im.width >= 1400
    # The plot was drawn from the series the sweep kept, written beside the
    # results: one plot, every controller, and nothing of it in tracking.json.
    (plot,) = json.loads((tmp_path / PLOT_DATA_FILE).read_text())["plots"]
    (want,) = QUICK_PLOT_CELLS
    assert (plot["scenario"], plot["plant"], plot["period_s"]) == (want.scenario, want.plant, want.period_s)
    assert list(plot["series"]) == list(CONTROLLERS)
    for series in plot["series"].values():
        # 5 s at T = 0.1 s: at least one finite cross-track error per step.
        assert len(series["t_s"]) == len(series["cross_track_error_m"]) >= round(5.0 / 0.1)
    assert all("xte_series" not in c for c in doc["cells"])


def test_bench_results_default_to_bench_results_and_never_to_the_committed_bench() -> None:
    # Without --out: ./bench-results/tracking/ (quick: its quick/ below); the
    # committed bench/ only when asked for by name.
    parser = build_parser()
    quick = parser.parse_args(["tracking", "--quick"])
    full = parser.parse_args(["tracking"])
    given = parser.parse_args(["tracking", "--quick", "--out", "elsewhere"])
    assert out_dir_for(quick.out, quick=quick.quick) == QUICK_OUT_DIR == Path("bench-results/tracking/quick")
    assert out_dir_for(full.out, quick=full.quick) == Path("bench-results/tracking")
    assert out_dir_for(given.out, quick=given.quick) == Path("elsewhere")
    committed = parser.parse_args(["tracking", "--out", "bench"])
    assert out_dir_for(committed.out, quick=committed.quick) == Path("bench")


@pytest.mark.parametrize("name", ["speed", "timing", "faults", "tracking", "sweep"])
def test_every_bench_fills_in_its_default_results_directory(name: str) -> None:
    seen: list[Path] = []
    args = build_parser().parse_args([name, "--quick"])
    assert args.out is None  # filled in when the bench runs, from its name and --quick

    def record(ns: argparse.Namespace) -> int:
        seen.append(ns.out)
        return 0

    assert _with_default_out(name, record)(args) == 0
    assert seen == [default_out_dir(name, quick=True)] == [Path("bench-results") / name / "quick"]


def test_quick_bench_refuses_a_directory_holding_full_results(tmp_path: Path) -> None:
    # A full sweep's results (meta.quick false) are not replaced by a quick one;
    # the check comes before any cell runs.
    full = {"meta": {"quick": False}, "cells": []}
    (tmp_path / "tracking.json").write_text(json.dumps(full))
    with pytest.raises(FullResultsError):
        run_bench(tmp_path, quick=True, workers=0, progress=False, plots=False)
    assert main(["bench", "tracking", "--quick", "--out", str(tmp_path), "--no-progress"]) == 2
    assert json.loads((tmp_path / "tracking.json").read_text()) == full


def test_tracking_report_imports_nothing_of_the_bench_that_runs_cells() -> None:
    # Imports point one way (tracking -> tracking_report): the report renders from data.
    code = ("import sys, hil_sim.bench.tracking_report, hil_sim.bench.tracking_plots; "
            "sys.exit('hil_sim.bench.tracking' in sys.modules or 'hil_sim.harness' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
