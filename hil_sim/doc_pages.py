"""The producers of the figures each page quotes (:mod:`hil_sim.doc_figures`), page by page.

Every command line here is the one the page shows (the check also finds it
in the page), run in lockstep: the figures are the same bytes on every run
on one machine. :data:`PAGES` is the table ``difftrack docs`` checks and
rewrites.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hil_sim.doc_figures import Figure, Session, block, claim, summary_lines, table_rows

# ------------------------------------------------------------------ README.md: a failsafe's status

#: The right drive falls silent 2 s into a 4 s figure-eight (lockstep): a heartbeat failsafe.
README_FAILSAFE = ("difftrack run --clock sim --no-plot --out runs/failsafe --set scenario.duration_s=4 "
                   "--set faults.heartbeat_stop_start_s=2 --set faults.heartbeat_stop_wheel=right")


def _readme_status(s: Session) -> str:
    status = s.report(README_FAILSAFE, "runs/failsafe", expect=1)["status"]
    keys = ("outcome", "reason", "triggers", "exit_code")
    return block('"status": {\n' + ",\n".join(f'  "{k}": {json.dumps(status[k])}' for k in keys) + "\n}", "json")


README: dict[str, Figure] = {"readme/failsafe-status": _readme_status}

# ------------------------------------------------------------------ docs/first-hour.md

BASE = "difftrack run --clock sim --out runs/baseline"
FAST = "difftrack run --clock sim --out runs/fast-heading --set 'controller.poles_full_1=[0.3,0.4]'"
SLOW = "difftrack run --clock sim --out runs/slow-heading --set 'controller.poles_full_1=[0.7,0.8]'"
COMPARE = "difftrack compare runs/baseline runs/fast-heading runs/slow-heading --out runs/compare"
EXPLAIN = "difftrack config --explain controller.poles_full_1"
_RUNS = {"baseline": BASE, "fast-heading": FAST, "slow-heading": SLOW}


def _reports(s: Session) -> dict[str, dict[str, Any]]:
    return {name: s.report(line, f"runs/{name}") for name, line in _RUNS.items()}


def _compared(s: Session) -> str:
    """What ``difftrack compare`` of the three runs prints (the runs first)."""
    _reports(s)
    return s.run(COMPARE).stdout


def _spread_pct(s: Session) -> float:
    """How far apart the three runs' RMS position errors are: (max - min) / min, in %."""
    rms = [r["tracking"]["rms_position_error_m"] for r in _reports(s).values()]
    return float(100.0 * (max(rms) - min(rms)) / min(rms))


def _poles_verdict(s: Session) -> str:
    """What the three runs say of the heading poles (the figures, and the claim checked)."""
    r = _reports(s)
    base, fast, slow = r["baseline"], r["fast-heading"], r["slow-heading"]

    def peak(x: dict[str, Any]) -> str:
        return f"{x['limits']['peak_wheel_speed_radps']:.4g}"

    def settle(x: dict[str, Any]) -> str:
        return f"{x['tracking']['settling_time_s']:.3g}"

    sat = {name: x["limits"]["saturated_steps"] for name, x in r.items()}
    claim(sat["baseline"] == sat["fast-heading"] == 0 < sat["slow-heading"],
          "first-hour.md: the saturated steps no longer read 0 / 0 / some (baseline / fast / slow): "
          "rewrite the paragraph on the poles")
    claim(fast["tracking"]["settling_time_s"] <= base["tracking"]["settling_time_s"],
          "first-hour.md: the fast heading poles no longer settle first: rewrite the paragraph on the poles")
    return (f"Faster heading poles settled in {settle(fast)} s against {settle(base)} s, with a peak wheel "
            f"command of {peak(fast)} rad/s against {peak(base)} and no command clipped by the wheel limiter; "
            f"the slower ones' was clipped on {sat['slow-heading']} steps (peak {peak(slow)} rad/s).")


def _after_first_second(s: Session) -> str:
    """The largest true position and cross-track errors of the baseline after its first second."""
    from hil_sim.trace_arrays import read_trace_arrays

    _reports(s)
    tr = read_trace_arrays(s.scratch / "runs/baseline/trace.csv")
    late = tr["t_s"].astype(float) > 1.0
    pos, xte = (float(np.nanmax(tr[c][late])) for c in ("position_error_m", "cross_track_error_m"))
    return f"{1e3 * pos:.2g} mm (position) and {1e3 * xte:.2g} mm (cross-track)"


FIRST_HOUR: dict[str, Figure] = {
    "first-hour/baseline-summary": lambda s: block(summary_lines(
        s.run(BASE).stdout, "status", "position error rms / max / final  ", "law switches", "saturated steps")),
    "first-hour/explain": lambda s: block(s.run(EXPLAIN).stdout),
    "first-hour/compare-table": lambda s: "\n\n" + table_rows(
        _compared(s), "position error rms / max / final [m]", "cross-track error rms / max / final [m]",
        "settling time [s]", "law switches (full / comp steps)", "saturated steps",
        "peak wheel command [rad/s]") + "\n\n",
    "first-hour/spread": lambda s: f"{_spread_pct(s):.1g}",
    "first-hour/after-1s": _after_first_second,
    "first-hour/verdict": _poles_verdict,
}

# ------------------------------------------------------------------ docs/benchmarks.md: the main job

MAIN = "difftrack run --clock sim"
_PAPER_SETS = ("--set controller.local_origin=false --set controller.rejoin=false "
               "--set controller.time_scaling=false")
PAPER = f"difftrack run --clock sim {_PAPER_SETS}"
PAPER_IDEAL = (f"{PAPER} --plant ideal --set robot.max_wheel_speed_radps=none "
               "--set robot.max_wheel_accel_radps2=none")


def _out(line: str, name: str) -> str:
    """The page's command with its run directory (the page does not say where the run goes).

    The main job is first-hour.md's baseline (the same command with ``--out runs/baseline``): run once.
    """
    return BASE if line == MAIN else f"{line} --no-plot --out runs/{name}"


def _main(s: Session) -> dict[str, Any]:
    return s.report(BASE, "runs/baseline")


def _fig(line: str, name: str, path: str, fmt: str | Callable[[Any], str]) -> Figure:
    """A figure of ``report.json``, by its path (``tracking.rms_position_error_m``), formatted."""
    def produce(s: Session) -> str:
        value: Any = s.report(_out(line, name), "runs/baseline" if line == MAIN else f"runs/{name}")
        for key in path.split("."):
            value = value[key]
        return fmt(value) if callable(fmt) else format(value, fmt)
    return produce


def _estimate_agrees_mm(s: Session) -> str:
    """How far the firmware's own final error is from the true one, rounded up to 0.01 mm."""
    r = _main(s)
    diff_mm = 1e3 * abs(r["tracking"]["final_position_error_m"] - r["estimated_tracking"]["final_position_error_m"])
    claim(diff_mm < 0.05, "benchmarks.md: the odometry no longer agrees with the truth to a few hundredths of a mm")
    return f"{max(0.01, round(diff_mm + 0.005, 2)):.2f}"


BENCHMARKS: dict[str, Figure] = {
    "main/steps": _fig(MAIN, "main", "steps", "d"),
    "main/settling": _fig(MAIN, "main", "tracking.settling_time_s", ".2g"),
    "main/rms": _fig(MAIN, "main", "tracking.rms_position_error_m", ".4f"),
    "main/max": _fig(MAIN, "main", "tracking.max_position_error_m", ".3f"),
    "main/final": _fig(MAIN, "main", "tracking.final_position_error_m", ".5f"),
    "main/xte": _fig(MAIN, "main", "tracking.rms_cross_track_error_m", ".4f"),
    "main/saturated": _fig(MAIN, "main", "limits.saturated_steps", "d"),
    "main/tx": _fig(MAIN, "main", "can.frames_tx", ","),
    "main/rx": _fig(MAIN, "main", "can.frames_rx", ","),
    "main/rejected": _fig(MAIN, "main", "can.frames_rejected", "d"),
    "main/estimate": _estimate_agrees_mm,
    "paper/rms": _fig(PAPER, "paper", "tracking.rms_position_error_m", ".3f"),
    "paper/max": _fig(PAPER, "paper", "tracking.max_position_error_m", ".3f"),
    "paper/saturated": _fig(PAPER, "paper", "limits.saturated_steps", "d"),
    "paper-ideal/final": _fig(PAPER_IDEAL, "paper-ideal", "tracking.final_position_error_m", ".0e"),
    "paper-ideal/peak": _fig(PAPER_IDEAL, "paper-ideal", "limits.peak_wheel_speed_radps",
                             lambda v: f"{float(f'{v:.2g}'):,.0f}"),
}

def _bench(page: str, path: str, fmt: str | Callable[[Any], str]) -> Figure:
    """A figure of a committed bench result (``bench/NAME.json``, written by ``difftrack bench NAME --out bench``)."""
    def produce(s: Session) -> str:
        value: Any = json.loads((s.root / "bench" / f"{page}.json").read_text(encoding="utf-8"))
        for key in path.split("."):
            value = value[key]
        return fmt(value) if callable(fmt) else format(value, fmt)
    return produce


def _sweep_growth(per_run: bool) -> Figure:
    """The client's growth after its first 1,000 runs, as the bench computes it (its last sample less that)."""
    def produce(s: Session) -> str:
        mem = json.loads((s.root / "bench" / "sweep.json").read_text(encoding="utf-8"))["memory"]
        growth_mb = mem["growth_after_first_1000_mb"]
        return f"{1e3 * growth_mb / (mem['runs'] - 1000):.1f} KB" if per_run else f"{growth_mb:.1f} MB"
    return produce


def _sweep_verdict(s: Session) -> str:
    """``met`` or ``missed``: the engine's overhead against its target, and the speed-up against its."""
    sweep = json.loads((s.root / "bench" / "sweep.json").read_text(encoding="utf-8"))
    over = "met" if sweep["overhead"]["overhead"] <= sweep["targets"]["overhead"] else "missed"
    speed = "met" if sweep["overhead"]["speedup_2_over_1"] >= sweep["targets"]["speedup"] else "missed"
    return f"{over}; {speed}"


_PCT: Callable[[Any], str] = lambda v: f"{100 * v:.1f} %"  # noqa: E731 - a format, as the others
BENCHMARKS.update({
    "faults/passed": lambda s: "{passed} of {rows}".format(**json.loads(
        (s.root / "bench" / "faults.json").read_text(encoding="utf-8"))["summary"]),
    "faults/crashes": _bench("faults", "summary.crashes", "d"),
    "faults/escaped": _bench("faults", "summary.escaped_exceptions", "d"),
    "faults/lost": _bench("faults", "summary.log_records_lost_or_duplicated", "d"),
    "faults/fuzz": _bench("faults", "summary.fuzz_inputs", ","),
    "fuzz/cases": _bench("config_fuzz", "summary.cases", ","),
    "fuzz/keys": _bench("config_fuzz", "summary.keys", "d"),
    "fuzz/tracebacks": _bench("config_fuzz", "summary.tracebacks", "d"),
    "fuzz/hangs": _bench("config_fuzz", "summary.hangs", "d"),
    "sweep/overhead": _bench("sweep", "overhead.overhead", _PCT),
    "sweep/overhead-ms": _bench("sweep", "overhead.overhead_per_run_s", lambda v: f"{1e3 * v:.1f} ms"),
    "sweep/overhead-target": _bench("sweep", "targets.overhead", lambda v: f"{100 * v:g} %"),
    "sweep/speedup": _bench("sweep", "overhead.speedup_2_over_1", lambda v: f"{v:.2f}x"),
    "sweep/speedup-target": _bench("sweep", "targets.speedup", lambda v: f"{v:g}x"),
    "sweep/verdict": _sweep_verdict,
    "sweep/memory-runs": _bench("sweep", "memory.runs", ","),
    "sweep/growth": _sweep_growth(per_run=False),
    "sweep/per-run": _sweep_growth(per_run=True),
})

#: Every page with marked figures, and the producer of each of its figures.
PAGES: Mapping[str, Mapping[str, Figure]] = {
    "README.md": README,
    "docs/first-hour.md": FIRST_HOUR,
    "docs/benchmarks.md": BENCHMARKS,
}
