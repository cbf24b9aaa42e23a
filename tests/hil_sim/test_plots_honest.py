"""Plots that cannot mislead: data that stopped is drawn as ended, maps north up, comparisons where runs differ.

The figures are inspected as matplotlib built them (:func:`hil_sim.plot.run_figure`,
:func:`hil_sim.compare_plot.compare_figure`): their lines' data, axis scales,
labels and legends.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from hil_sim.cli import main
from hil_sim.compare import load_run
from hil_sim.compare_plot import compare_figure
from hil_sim.plot import run_figure
from hil_sim.plot_marks import end_indices, is_geographic, path_xy
from hil_sim.trace_arrays import read_trace_arrays
from link.runtime.parts import load_reference
from link.runtime.report import read_report

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_plots_honest")

SHORT = ["--set", "scenario.duration_s=2.0"]


def _run(out: Path, *sets: str) -> Path:
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out), *SHORT,
                 *sets]) in (0, 1)
    return out


@pytest.fixture(scope="module")
def silent(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every frame lost from t = 1 s: the drives stop reporting, the controller holds in FAILSAFE."""
    return _run(tmp_path_factory.mktemp("silent") / "run", "--set", "faults.drop_window_start_s=1.0",
                "--duration", "3")


def test_a_drive_that_stopped_reporting_is_not_held_in_the_trace(silent: Path) -> None:
    tr = read_trace_arrays(silent / "trace.csv")
    t, reported = tr["t_s"], tr["wheel_left_reported_radps"]
    # The last frame came just before 1 s; stale once older than encoder_timeout_s = 0.1 s, and for
    # good (it once stayed at its last value for the rest of the run).
    assert np.isfinite(reported[t < 1.0]).all()
    assert np.isnan(reported[t > 1.15]).all() and (t > 2.0).any()


def test_the_wheel_panel_cuts_a_stopped_report_and_marks_where_it_stopped(silent: Path) -> None:
    from hil_sim.run_config import RunConfig
    from link.runtime.runtime_config import load_sections

    report = read_report(silent / "report.json")
    reference = load_reference(load_sections(RunConfig, [report["config"]]))
    fig = run_figure(silent / "trace.csv", reference, None, title="t")
    try:
        wheels = fig.axes[2]
        lines = {line.get_label(): line for line in wheels.get_lines()}
        held = np.asarray(lines["left reported by the drive"].get_ydata(), dtype=float)
        assert np.isnan(held[-1])
        mark = lines["a drive stopped reporting (x: its last report)"]
        assert mark.get_marker() == "x" and 0.9 < float(np.asarray(mark.get_xdata())[0]) < 1.15
        assert wheels.get_legend() is not None
    finally:
        plt.close(fig)


def test_end_indices_are_the_last_values_before_each_gap_not_the_series_end() -> None:
    nan = math.nan
    assert end_indices([1.0, 2.0, nan, nan, 3.0, nan, 4.0]) == [1, 4]
    assert end_indices([1.0, 2.0]) == [] and end_indices([nan, 1.0]) == []


def test_a_geographic_frame_is_drawn_east_across_and_north_up() -> None:
    assert path_xy([1.0], [2.0], True) == ([2.0], [1.0])  # (x2 east, x1 north)
    assert path_xy([1.0], [2.0], False) == ([1.0], [2.0])
    assert is_geographic({"reference": {"mission": True}})
    assert is_geographic({"reference": {"mission": False}, "config": {"scenario": {"kind": "mission_file"}}})
    assert is_geographic({"reference": {"mission": False}, "mavlink": {}})
    assert not is_geographic({"reference": {"mission": False}, "config": {"scenario": {"kind": "figure8"}}})


def test_compare_draws_errors_on_log_scales_and_each_run_less_the_first(tmp_path: Path) -> None:
    base = _run(tmp_path / "base")
    fast = _run(tmp_path / "fast", "--set", "controller.poles_full_1=[0.3,0.4]")
    runs = [load_run(base, "base"), load_run(fast, "fast")]
    fig = compare_figure(runs)
    try:
        path, xte, pos, wheels, xte_diff, pos_diff = fig.axes
        assert (xte.get_yscale(), pos.get_yscale()) == ("log", "log")
        assert xte_diff.get_lines()[0].get_label() == "fast - base"
        # The difference is the two traces' errors subtracted on the first run's grid (the same grid here).
        diff = np.asarray(xte_diff.get_lines()[0].get_ydata(), dtype=float)
        a, b = (read_trace_arrays(d / "trace.csv")["cross_track_error_m"] for d in (base, fast))
        np.testing.assert_allclose(diff, b - a, rtol=0, atol=1e-15, equal_nan=True)
        assert np.nanmax(np.abs(diff)) > 0  # the runs differ, and the panel shows by how much
        styles = {line.get_linestyle() for line in path.get_lines() if line.get_label().endswith("(true)")}
        assert len(styles) == 2  # overlaid paths in styles of their own
        for ax in (path, xte, pos, wheels):  # more than one line each; a difference panel of two runs has one
            assert ax.get_legend() is not None, ax.get_title()
        assert path.get_xlabel() == "x1 [m]"  # a figure-eight: the paper's frame, not a map
    finally:
        plt.close(fig)
