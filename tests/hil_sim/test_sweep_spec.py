"""Sweep specs and plans: every bad key named before anything runs; draws, seeds and ids as documented."""

from __future__ import annotations

import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil_sim.cli import main
from hil_sim.run_config import load_config
from hil_sim.sweep.plan import Plan, run_seed
from hil_sim.sweep.spec import SweepSpecError, load_spec, spec_from_table
from hil_sim.sweep.summary import percentiles, wilson


def spec(**table: Any) -> Any:
    return spec_from_table(table, name="t")


def keys_of(exc: pytest.ExceptionInfo[SweepSpecError]) -> list[str]:
    return [k for k, _ in exc.value.violations]


def test_spec_with_many_problems_names_every_key() -> None:
    with pytest.raises(SweepSpecError) as exc:
        spec(samples=0, plant="fast", colour="red", fields=["tracking.rms_cross_track_eror_m"],
             keep_worst=3, axes=[{"key": "controller.period_s"}])
    keys = keys_of(exc)
    for key in ("samples", "plant", "colour", "fields[0]", "worst_by", "axes[0]"):
        assert key in keys, (key, exc.value.violations)


def test_axis_on_an_unknown_config_key_is_refused_naming_the_axis_and_the_key() -> None:
    with pytest.raises(SweepSpecError) as exc:
        spec(axes=[{"key": "controller.period_ms", "grid": [10, 20]}])
    (key, msg), *_ = exc.value.violations
    assert key.startswith("axes[0]") and "controller.period_ms" in key + msg


def test_grid_value_out_of_range_is_refused_before_anything_runs() -> None:
    # The config's own validator checks each grid value: a negative period is not one.
    with pytest.raises(SweepSpecError) as exc:
        spec(axes=[{"key": "controller.period_s", "grid": [0.05, -0.1]}])
    assert any(k.startswith("axes[0] (controller.period_s = -0.1): controller.period_s") for k in keys_of(exc))


@pytest.mark.parametrize(("axis", "key"), [
    ({"key": "emulator.slip_noise", "normal": {"mean": 0.0, "std": 0.0}}, "axes[0].normal.std"),
    ({"key": "emulator.slip_noise", "uniform": {"low": 0.1, "high": 0.0}}, "axes[0].uniform"),
    ({"key": "emulator.track_width_scale", "log_uniform": {"low": 0.0, "high": 2.0}}, "axes[0].log_uniform.low"),
    ({"key": "emulator.slip_noise", "uniform": {"low": 0.0, "hi": 1.0}}, "axes[0].uniform.hi"),
    ({"key": "scenario.kind", "choice": {"values": ["circle", "line"], "weights": [1.0]}},
     "axes[0].choice.weights"),
    ({"key": "emulator.slip_noise", "grid": [0.0], "normal": {"mean": 0.0, "std": 1.0}}, "axes[0]"),
    ({"key": "emulator.track_width_scale[1]", "grid": [1.0]}, "axes[0].key"),
    ({"key": "controller.period_s", "grid": [0.05, 0.05]}, "axes[0].grid"),
])
def test_bad_axis_is_refused_naming_its_key(axis: dict[str, Any], key: str) -> None:
    with pytest.raises(SweepSpecError) as exc:
        spec(axes=[axis])
    assert key in keys_of(exc), exc.value.violations


@pytest.mark.parametrize(("criterion", "why"), [
    ("tracking.rms_cross_track_error_m < fast", "needs a number"),
    ("status.outcome < 3", "not a number"),
    ("tracking < 0.1", "section"),
    ("rms ~ 0.1", "FIELD OP VALUE"),
])
def test_bad_pass_criterion_is_refused(criterion: str, why: str) -> None:
    with pytest.raises(SweepSpecError) as exc:
        spec(**{"pass": [criterion]})
    ((key, msg),) = exc.value.violations
    assert key == "pass[0]" and why in msg


def test_base_keys_are_checked_and_the_seed_is_derived_not_set() -> None:
    with pytest.raises(SweepSpecError) as exc:
        spec(base={"scenario": {"knd": "circle"}, "seed": 4})
    keys = keys_of(exc)
    assert "base.seed" in keys and any(k.startswith("base.scenario.knd") for k in keys)


def test_a_top_level_bench_setting_in_base_reaches_every_run_and_an_unknown_one_is_refused() -> None:
    # calibration_fit is a RunConfig setting outside any section (sweeps/calibration.toml sets it).
    task = next(iter(Plan(spec(base={"calibration_fit": True, "scenario": {"duration_s": 1.0}})).tasks()))
    assert load_config(None, task.overrides).calibration_fit is True
    with pytest.raises(SweepSpecError) as exc:
        spec(base={"calibration_fitt": True})
    assert keys_of(exc) == ["base.calibration_fitt"]


def test_criteria_and_worst_by_fields_are_collected_after_the_listed_ones() -> None:
    s = spec(fields=["status.outcome"], keep_worst=1, worst_by="limits.saturated_steps",
             **{"pass": ["tracking.rms_cross_track_error_m <= 0.1"]})
    assert s.fields == ("status.outcome", "tracking.rms_cross_track_error_m", "limits.saturated_steps")
    (c,) = s.criteria
    assert c.holds(0.1) and not c.holds(0.1000001) and not c.holds(None) and not c.holds(math.nan)


def test_cli_exits_2_and_names_the_key_of_a_bad_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('samples = 2\n[[axes]]\nkey = "emulator.slip_noise"\nnormal = { mean = 0.0, std = -1.0 }\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "axes[0].normal.std: must be > 0" in err
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


SPEC = """
seed = 5
samples = 3
plant = "ideal"
fields = ["tracking.rms_cross_track_error_m"]
[base.scenario]
duration_s = 1.0
[[axes]]
key = "controller.period_s"
grid = [0.05, 0.1]
[[axes]]
key = "emulator.wheel_radius_scale[1]"
normal = { mean = 1.0, std = 0.02 }
[[axes]]
name = "law"
sets.paper = { "controller.law" = "paper" }
sets.dfl = { "controller.law" = "dfl" }
"""


def test_plan_is_grid_times_samples_with_common_draws_and_seeds_per_sample(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    plan = Plan(load_spec(path))
    tasks = list(plan.tasks())
    # 2 periods x 2 laws x 3 samples, sample by sample.
    assert len(tasks) == len(plan) == 12
    assert [t.sample for t in tasks] == [0] * 4 + [1] * 4 + [2] * 4
    for sample in range(3):
        # The documented generators: default_rng([seed, sample, crc32(axis name)]), u then z.
        rng = np.random.default_rng([5, sample, zlib.crc32(b"emulator.wheel_radius_scale[1]")])
        rng.random()
        want = 1.0 + 0.02 * float(rng.standard_normal())
        here = [t for t in tasks if t.sample == sample]
        assert {t.axis_values[1] for t in here} == {want}  # every grid point sees the same draw
        assert {t.seed for t in here} == {run_seed(5, sample)}
        # The indexed key replaced element 1 of the base's [1.0, 1.0].
        assert f"emulator.wheel_radius_scale=[1.0, {want!r}]" in here[0].overrides
    assert len({t.id for t in tasks}) == 12
    assert len({t.bus for t in tasks}) == 12


def test_run_overrides_build_the_configuration_the_plan_describes(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    task = list(Plan(load_spec(path)).tasks())[5]
    cfg = load_config(None, task.overrides)
    period, radius, law = task.axis_values
    assert cfg.controller.period_s == period and cfg.emulator.wheel_radius_scale[1] == radius
    assert cfg.controller.law == law and cfg.seed == task.seed and cfg.scenario.duration_s == 1.0


def test_run_id_is_the_hash_of_the_effective_config_whatever_the_spelling(tmp_path: Path) -> None:
    # 1 and 1.0 are the same duration once validated: the same id. A different value: another id.
    ids = []
    for value in ("1", "1.0", "2.0"):
        s = spec(plant="ideal", base={"scenario": {"duration_s": float(value) if "." in value else int(value)}})
        (task,) = Plan(s).tasks()
        ids.append(task.id)
    assert ids[0] == ids[1] != ids[2]


def test_two_runs_with_one_configuration_are_refused() -> None:
    # The second axis sets the law whatever the first chose: runs 0 and 1 would be one run.
    s = spec(axes=[{"name": "a", "sets": {"x": {"controller.law": "paper"}, "y": {"controller.law": "dfl"}}},
                   {"name": "b", "sets": {"z": {"controller.law": "kanayama"}}}])
    with pytest.raises(SweepSpecError, match="same effective configuration"):
        Plan(s).ids()


def test_wilson_interval_matches_its_closed_forms() -> None:
    # k = 0: [0, z^2 / (n + z^2)]; n = 10, z = 1.96: 3.8415 / 13.8415 = 0.2775.
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.8415 / 13.8415, rel=1e-4)
    # k = n mirrors k = 0.
    lo, hi = wilson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(1 - 3.8415 / 13.8415, rel=1e-4)
    # k = n / 2: centred on 0.5.
    lo, hi = wilson(50, 100)
    assert (lo + hi) / 2 == pytest.approx(0.5) and 0.39 < lo < 0.41


def test_percentiles_skip_missing_values() -> None:
    p = percentiles([1.0, 2.0, 3.0, 4.0, 5.0, math.nan])
    # numpy's linear interpolation: p50 of 1..5 is 3, p25 is 2.
    assert p["n"] == 5 and p["p50"] == 3.0 and p["p25"] == 2.0 and p["max"] == 5.0


def test_summary_baseline_may_list_several_and_a_bad_one_is_named_by_its_index() -> None:
    axes = [{"name": "model", "sets": {"nominal": {}, "perturbed": {}}},
            {"name": "pose", "sets": {"off": {}, "on": {}}}]
    s = spec(axes=axes, summary={"baseline": [{"axis": "model", "value": "nominal"},
                                              {"axis": "pose", "value": "off"}]})
    assert s.baselines == (("model", "nominal"), ("pose", "off")) and s.baseline == ("model", "nominal")
    with pytest.raises(SweepSpecError) as exc:
        spec(axes=axes, summary={"baseline": [{"axis": "model", "value": "nominal"},
                                              {"axis": "pose", "value": "sideways"}]})
    assert keys_of(exc) == ["summary.baseline[1].value"]


def test_paired_ratios_are_taken_against_each_baseline_in_turn() -> None:
    from hil_sim.sweep.summary import Table, summarise

    axes = [{"name": "model", "sets": {"nominal": {}, "perturbed": {}}},
            {"name": "pose", "sets": {"off": {}, "on": {}}}]
    s = spec(axes=axes, fields=["tracking.rms_cross_track_error_m"],
             summary={"baseline": [{"axis": "model", "value": "nominal"}, {"axis": "pose", "value": "off"}]})
    # One sample, four runs: nominal/off 1, perturbed/off 8, nominal/on 1, perturbed/on 2.
    cells = [("nominal", "off", 1.0), ("perturbed", "off", 8.0), ("nominal", "on", 1.0), ("perturbed", "on", 2.0)]
    t = Table(ids=[str(i) for i in range(4)], samples=[0] * 4,
              axes={"model": [m for m, _, _ in cells], "pose": [p for _, p, _ in cells]},
              fields={"tracking.rms_cross_track_error_m": [v for _, _, v in cells]},
              passed=[True] * 4, errors=[""] * 4, wall_s=[1.0] * 4)
    paired = summarise(s, t, planned=4)["paired"]
    got = {(p["baseline"]["axis"], tuple(p["values"].items())): p["ratios"]["tracking.rms_cross_track_error_m"]["p50"]
           for p in paired}
    # Against the nominal twin: perturbed/off 8/1, perturbed/on 2/1; against odometry only: nominal/on 1/1,
    # perturbed/on 2/8.
    assert got == {("model", (("pose", "off"), ("model", "perturbed"))): 8.0,
                   ("model", (("pose", "on"), ("model", "perturbed"))): 2.0,
                   ("pose", (("model", "nominal"), ("pose", "on"))): 1.0,
                   ("pose", (("model", "perturbed"), ("pose", "on"))): 0.25}
