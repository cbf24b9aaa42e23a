"""``difftrack sweep`` in this process: outputs, resuming, failed and timed-out runs, the worst runs kept.

The engine's in-process mode (``--workers 0``) runs the same task function
the Dask workers run (:func:`hil_sim.sweep.task.run_task`); the Dask paths
are in ``test_sweep_dask.py``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from PIL import Image

from hil_sim.cli import main
from hil_sim.sweep.core import run_sweep
from hil_sim.sweep.engine import EngineOptions
from hil_sim.sweep.plan import Plan
from hil_sim.sweep.results import ResultsError
from hil_sim.sweep.spec import load_spec

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_sweep_run")

HERE = EngineOptions(workers=0)

SMALL = """
seed = 11
samples = 3
plant = "{plant}"
timeout_s = 60
fields = ["tracking.rms_cross_track_error_m", "status.outcome", "limits.saturated_steps"]
pass = ["tracking.rms_cross_track_error_m < 0.0405"]
keep_worst = 2
worst_by = "tracking.rms_cross_track_error_m"
[base.scenario]
duration_s = 1.0
[[axes]]
key = "controller.period_s"
grid = [0.05, 0.1]
[[axes]]
key = "emulator.slip_noise"
uniform = {{ low = 0.0, high = 0.04 }}
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    tmp = tmp_path_factory.mktemp("sweep")
    spec_path = write(tmp, SMALL.format(plant="realistic"))
    result = run_sweep(load_spec(spec_path), tmp / "out", HERE, progress=False)
    return spec_path, tmp / "out", result


def test_sweep_writes_a_row_per_run_a_summary_and_readable_plots(small: tuple[Path, Path, object]) -> None:
    _, out, _ = small
    got = rows(out / "results.csv")
    # 2 periods x 3 samples; each row carries its axes, fields, pass and wall time.
    assert len(got) == 6 and len({r["id"] for r in got}) == 6
    assert list(got[0]) == ["id", "sample", "seed", "controller.period_s", "emulator.slip_noise",
                            "tracking.rms_cross_track_error_m", "status.outcome", "limits.saturated_steps",
                            "pass", "error", "wall_s"]
    for r in got:
        assert r["error"] == "" and r["status.outcome"] == "completed" and float(r["wall_s"]) > 0
        assert r["pass"] == ("true" if float(r["tracking.rms_cross_track_error_m"]) < 0.0405 else "false")
    doc = json.loads((out / "summary.json").read_text())
    k = sum(r["pass"] == "true" for r in got)
    assert doc["runs"]["recorded"] == 6 and doc["pass_rate"]["passed"] == k
    assert doc["pass_rate"]["interval"].startswith("Wilson")
    assert [a["value"] for a in doc["axes"]["controller.period_s"]] == [0.05, 0.1]
    md = (out / "summary.md").read_text()
    assert "Pass rate" in md and "--rerun ID" in md
    for png in doc["plots"]:
        with Image.open(out / png) as im:
            assert im.width >= 1200


def test_worst_runs_are_kept_in_full_and_reproduce_their_row(small: tuple[Path, Path, object]) -> None:
    _, out, _ = small
    doc = json.loads((out / "summary.json").read_text())
    got = sorted(rows(out / "results.csv"), key=lambda r: -float(r["tracking.rms_cross_track_error_m"]))
    assert [w["id"] for w in doc["worst"]] == [r["id"] for r in got[:2]]
    for w in doc["worst"]:
        kept = out / "worst" / w["id"]
        for name in ("trace.csv", "can.log", "plot.png", "run-config.toml", "report.json"):
            assert (kept / name).is_file(), name
        assert w["reproduced"] is True
        assert w["command"].startswith("difftrack run --clock sim --plant realistic --config ")


def test_the_kept_run_config_runs_alone_to_the_same_figures(small: tuple[Path, Path, object], tmp_path: Path) -> None:
    # The summary's command: difftrack run --clock sim --config worst/<id>/run-config.toml.
    _, out, _ = small
    w = json.loads((out / "summary.json").read_text())["worst"][0]
    rc = main(["run", "--clock", "sim", "--plant", "realistic", "--config", str(out / "worst" / w["id"] /
               "run-config.toml"), "--out", str(tmp_path / "again"), "--no-progress", "--no-plot"])
    assert rc == 0
    again = json.loads((tmp_path / "again" / "report.json").read_text())
    assert again["tracking"]["rms_cross_track_error_m"] == w["value"]


def test_rerun_of_any_id_runs_that_run_alone(small: tuple[Path, Path, object], tmp_path: Path) -> None:
    spec_path, out, _ = small
    row = rows(out / "results.csv")[3]
    assert main(["sweep", str(spec_path), "--rerun", row["id"], "--out", str(tmp_path / "one")]) == 0
    report = json.loads((tmp_path / "one" / "report.json").read_text())
    assert repr(report["tracking"]["rms_cross_track_error_m"]) == row["tracking.rms_cross_track_error_m"]
    assert main(["sweep", str(spec_path), "--rerun", "0000000000000000", "--out", str(tmp_path / "x")]) == 2


def test_sweep_run_again_skips_every_recorded_run(small: tuple[Path, Path, object]) -> None:
    spec_path, out, _ = small
    before = (out / "results.csv").read_text()
    result = run_sweep(load_spec(spec_path), out, HERE, progress=False, plots=False)
    assert (result.ran, result.skipped) == (0, 6)
    assert (out / "results.csv").read_text() == before


def test_resume_after_a_stop_runs_only_the_missing_runs_and_drops_a_cut_line(tmp_path: Path) -> None:
    spec_path = write(tmp_path, SMALL.format(plant="ideal"))
    spec = load_spec(spec_path)
    full = run_sweep(spec, tmp_path / "a", HERE, progress=False, plots=False)
    assert full.ran == 6
    lines = (tmp_path / "a" / "results.csv").read_text().splitlines(keepends=True)
    # A sweep stopped after 3 runs, killed while writing the 4th row.
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "results.csv").write_text("".join(lines[:4]) + lines[4][:10])
    resumed = run_sweep(spec, tmp_path / "b", HERE, progress=False, plots=False)
    assert (resumed.ran, resumed.skipped) == (3, 3)
    strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows(tmp_path / "b" / "results.csv")]
    want = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows(tmp_path / "a" / "results.csv")]
    assert sorted(strip, key=lambda r: r["id"]) == sorted(want, key=lambda r: r["id"])


def test_results_of_another_sweep_are_not_appended_to(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.csv").write_text("id,other\n")
    spec_path = write(tmp_path, SMALL.format(plant="ideal"))
    with pytest.raises(ResultsError):
        run_sweep(load_spec(spec_path), tmp_path / "out", HERE, progress=False)
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    assert "columns of another sweep" in capsys.readouterr().err


def test_runs_that_raise_or_time_out_are_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    # slip_noise ~ N(0, 0.02): a negative draw is refused by the emulator's validator when the
    # run builds its configuration (a ParameterError in that run only). The 200 s figure-eight
    # at T = 0.01 s on the realistic plant takes far longer than its 0.5 s deadline.
    spec_path = write(tmp_path, """
seed = 3
samples = 8
plant = "realistic"
timeout_s = 0.5
fields = ["tracking.rms_cross_track_error_m"]
[base.scenario]
duration_s = 0.5
[[axes]]
name = "length"
sets.short = {}
sets.long = { "scenario.duration_s" = 200.0, "controller.period_s" = 0.01 }
[[axes]]
key = "emulator.slip_noise"
normal = { mean = 0.0, std = 0.02 }
""")
    spec = load_spec(spec_path)
    result = run_sweep(spec, tmp_path / "out", HERE, progress=False, plots=False)
    got = rows(tmp_path / "out" / "results.csv")
    assert len(got) == result.ran == 16
    negative = {t.sample for t in Plan(spec).tasks() if t.axis_values[1] < 0}
    assert 0 < len(negative) < 8  # the seed gives both kinds of sample
    for r in got:
        if int(r["sample"]) in negative:
            assert r["error"].startswith("ParameterError: emulator.slip_noise"), r
        elif r["length"] == "long":
            assert r["error"] == "timeout: still running after 0.5 s", r
            assert float(r["wall_s"]) < 30.0
        else:
            assert r["error"] == "" and r["pass"] == "true"
        assert (r["pass"] == "true") == (r["error"] == "")
    doc = result.summary
    assert doc["runs"]["errors"] == len(negative) * 2 + (8 - len(negative))
    assert doc["runs"]["timeouts"] == 8 - len(negative)
    # --retry-errors runs the failed runs again (they fail the same way), one row per run still.
    again = run_sweep(spec, tmp_path / "out", HERE, progress=False, plots=False, retry_errors=True)
    assert again.ran == doc["runs"]["errors"]
    assert len(rows(tmp_path / "out" / "results.csv")) == 16


def test_a_worker_importing_the_run_code_opens_no_bus() -> None:
    # What a Dask worker imports to run a task: nothing of it may open a CAN bus at import time.
    import subprocess
    import sys

    code = ("import can; opened = []; orig = can.BusABC.__init__\n"
            "def init(self, *a, **k):\n    opened.append(type(self).__name__); orig(self, *a, **k)\n"
            "can.BusABC.__init__ = init\n"
            "import hil_sim.sweep.task, hil_sim.sweep.engine, hil_sim.harness, hil_sim.bench.tracking\n"
            "import hil_sim.bench.faults, hil_sim.campaign.simrun\n"
            "raise SystemExit(1 if opened else 0)")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0


def test_a_run_stopped_at_its_deadline_leaves_nothing_pending_and_a_profiled_call_returns() -> None:
    # A deadline that fired used to be taken back with SetAsyncExc(thread, NULL), which on CPython 3.11
    # leaves the interpreter's pending flag set: a later sys.setprofile'd call (the call counts of the
    # MAVLink parameter tests) then never returned in the test process that had timed a run out. In a
    # process of its own so that the old behaviour fails by its time-out here instead of hanging the suite.
    import subprocess
    import sys

    code = ("import sys\nfrom hil_sim.sweep.task import RunTimeout, deadline\n"
            "try:\n    with deadline(0.05):\n        while True:\n            pass\n"
            "except RunTimeout:\n    pass\nelse:\n    raise SystemExit(2)\n"
            "def f():\n    return 1\n"
            "sys.setprofile(lambda *a: None)\nf()\nsys.setprofile(None)\nprint('returned')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "returned", done.stderr
