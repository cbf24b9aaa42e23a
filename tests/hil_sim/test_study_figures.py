"""The bench's own report sections for the studies: ``commands`` and ``geometry_error`` (hil_sim/study_figures.py)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from hil_sim.cli import main
from link.runtime.timing import percentile


def _run(out: Path, *overrides: str) -> dict[str, object]:
    sets = [a for o in ("scenario.duration_s=12", *overrides) for a in ("--set", o)]
    assert main(["run", "--clock", "sim", "--plant", "ideal", "--no-progress", "--no-plot", "--out", str(out),
                 *sets]) == 0
    report: dict[str, object] = json.loads((out / "report.json").read_text())
    return report


def test_command_figures_are_the_traces_second_differences_after_5_s_split_by_law(tmp_path: Path) -> None:
    commands = _run(tmp_path / "run")["commands"]
    assert isinstance(commands, dict)
    # Recomputed from trace.csv: |c[k+1] - 2 c[k] + c[k-1]| per wheel over consecutive tracked rows from 5 s.
    rows = [r for r in csv.DictReader(open(tmp_path / "run" / "trace.csv", newline=""))
            if float(r["t_s"]) >= 5.0 and int(r["ref_k"]) >= 0]
    every, one_law = [], []
    for a, b, c in zip(rows, rows[1:], rows[2:], strict=False):
        d2 = [abs(float(a[w]) - 2.0 * float(b[w]) + float(c[w]))
              for w in ("wheel_left_cmd_radps", "wheel_right_cmd_radps")]
        every += d2
        if a["law"] == b["law"] == c["law"]:
            one_law += d2
    assert commands["second_differences"] == len(every) > 0
    assert commands["second_difference_p99_radps"] == pytest.approx(percentile(every, 99.0))
    assert commands["second_difference_p99_one_law_radps"] == pytest.approx(percentile(one_law, 99.0))
    assert commands["second_difference_max_radps"] == pytest.approx(max(every))


def test_geometry_error_only_with_fusion_and_against_the_nominal_geometry_on_the_exact_plant(tmp_path: Path) -> None:
    assert "geometry_error" not in _run(tmp_path / "odometry")
    fused = _run(tmp_path / "fused", "localisation.enabled=true")
    err = fused["geometry_error"]
    assert isinstance(err, dict)
    # No poses on the exact plant: the geometry stays the configured one, which is the plant's: errors 0.
    assert err == {"wheel_radius_left": 0.0, "wheel_radius_right": 0.0, "wheel_radius_worst": 0.0,
                   "track_width": 0.0, "track_width_abs": 0.0}
