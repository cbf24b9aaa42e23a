"""``difftrack bench sweep``: what the sweep engine costs, how it scales, and what the client holds.

Three measurements, on the embedded cluster (``LocalCluster`` on 127.0.0.1,
one single-threaded worker process each):

1. **Overhead per run.** The same runs (realistic plant, a 10 s figure-eight,
   Monte-Carlo model error) done sequentially in this process (a plain loop
   over :func:`hil_sim.sweep.task.run_task`), and as a whole
   :func:`hil_sim.sweep.core.run_sweep` on one worker (plan, fan-out,
   ``results.csv``, summary; no plots). Both are warm (imports done, one run
   first), the cluster's start is timed apart. Overhead = engine / sequential
   - 1 (target at most 5 %), per run = their difference over the runs. Each
   is timed :data:`ROUNDS` times, alternating, and the medians compared.
2. **Speed-up** of two workers over one on the same sweep (target at least
   1.7x on this two-core machine): median of the 1-worker times over the
   median of the 2-worker times.
3. **Client memory** over a sweep of :data:`MEMORY_RUNS` short runs (ideal
   plant, 0.2 s): this process's resident set sampled every 0.2 s, with the
   number of rows written at the time. The client here also hosts the
   embedded scheduler. Bounded means the resident set at the end is the
   resident set after the first thousand runs, give or take a few MB.

Results: ``sweep.json`` and ``sweep.md`` in ``--out``.
"""

from __future__ import annotations

import argparse
import platform
import resource
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from hil_sim.sweep.core import run_sweep
from hil_sim.sweep.engine import Engine, EngineOptions
from hil_sim.sweep.plan import Plan, RunTask
from hil_sim.sweep.progress import format_duration
from hil_sim.sweep.spec import SweepSpec, spec_from_table
from hil_sim.sweep.task import RunOutcome, run_task
from link.runtime.report import write_json

ROUNDS = 3
OVERHEAD_SAMPLES = 40  # x 2 periods = 80 runs
MEMORY_RUNS = 10_000
TARGET_OVERHEAD = 0.05
TARGET_SPEEDUP = 1.7
QUICK = {"rounds": 1, "samples": 4, "memory_runs": 300}


def _spec(name: str, table: dict[str, Any]) -> SweepSpec:
    return spec_from_table(table, name=name)


def overhead_spec(samples: int) -> SweepSpec:
    """The runs of measurements 1 and 2: realistic plant, 10 s, model error, 2 periods."""
    return _spec("bench-overhead", {
        "seed": 1, "samples": samples, "plant": "realistic",
        "fields": ["tracking.rms_cross_track_error_m", "status.outcome"],
        "base": {"scenario": {"duration_s": 10.0}},
        "axes": [{"key": "controller.period_s", "grid": [0.05, 0.1]},
                 {"key": "emulator.wheel_radius_scale[0]", "normal": {"mean": 1.0, "std": 0.02}},
                 {"key": "emulator.slip_noise", "uniform": {"low": 0.0, "high": 0.03}}],
    })


def memory_spec(runs: int) -> SweepSpec:
    """Measurement 3: ``runs`` short runs (ideal plant, 0.2 s), a seed axis of ``runs`` samples."""
    return _spec("bench-memory", {
        "seed": 1, "samples": runs, "plant": "ideal",
        "fields": ["tracking.rms_cross_track_error_m", "status.outcome"],
        "pass": ["status.outcome == 'completed'"],
        "base": {"scenario": {"duration_s": 0.2}},
        "axes": [{"key": "scenario.initial_offset_x2_m", "uniform": {"low": 0.0, "high": 0.2}}],
    })


def _sequential(spec: SweepSpec) -> float:
    tasks = list(Plan(spec).tasks())
    t0 = time.perf_counter()
    for t in tasks:
        out = run_task(t)
        assert out["error"] is None, out["error"]
    return time.perf_counter() - t0


def _warm(engine: Engine[RunTask, RunOutcome], spec: SweepSpec) -> None:
    """One run per worker thread first: imports and caches are not the engine's cost."""
    first = list(Plan(spec).tasks())[: engine.threads()]
    for _task, out in engine.map_unordered(run_task, first, key=lambda t: f"warm-{t.id}",
                                           on_failure=lambda t, e: {"id": t.id, "values": [], "error": str(e),
                                                                    "wall_s": 0.0}):
        assert out["error"] is None, out["error"]


def _timed_sweep(engine: Engine[RunTask, RunOutcome], spec: SweepSpec) -> float:
    with tempfile.TemporaryDirectory(prefix="difftrack-bench-sweep-") as tmp:
        t0 = time.perf_counter()
        result = run_sweep(spec, Path(tmp), engine, progress=False, plots=False)
        wall = time.perf_counter() - t0
    assert result.summary["runs"]["errors"] == 0
    return wall


def measure_overhead(*, samples: int, rounds: int, say: Any) -> dict[str, Any]:
    """Measurements 1 and 2 (see the module docstring)."""
    spec = overhead_spec(samples)
    n = len(Plan(spec))
    run_task(next(iter(Plan(spec).tasks())))  # warm this process too
    times: dict[str, list[float]] = {"sequential": [], "1 worker": [], "2 workers": []}
    starts: dict[str, float] = {}
    engines: dict[str, Engine[RunTask, RunOutcome]] = {}
    try:
        for label, workers in (("1 worker", 1), ("2 workers", 2)):
            t0 = time.perf_counter()
            engines[label] = Engine[RunTask, RunOutcome](EngineOptions(workers=workers), label="bench-sweep")
            engines[label].start()
            starts[label] = time.perf_counter() - t0
            _warm(engines[label], spec)
        for r in range(rounds):
            times["sequential"].append(_sequential(spec))
            for label, engine in engines.items():
                times[label].append(_timed_sweep(engine, spec))
            say(f"  round {r + 1}/{rounds}: " + ", ".join(f"{k} {v[-1]:.2f} s" for k, v in times.items()))
    finally:
        for engine in engines.values():
            engine.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "runs": n, "rounds": rounds, "times_s": times, "median_s": med, "cluster_start_s": starts,
        "overhead": med["1 worker"] / med["sequential"] - 1.0,
        "overhead_per_run_s": (med["1 worker"] - med["sequential"]) / n,
        "sequential_per_run_s": med["sequential"] / n,
        "speedup_2_over_1": med["1 worker"] / med["2 workers"],
    }


def _rss_bytes() -> int:
    with open("/proc/self/statm", encoding="ascii") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize()


def measure_memory(*, runs: int, say: Any) -> dict[str, Any]:
    """Measurement 3: the client's resident set over a sweep of ``runs`` short runs on 2 workers."""
    spec = memory_spec(runs)
    samples: list[tuple[float, int, int]] = []  # (t_s, rows written, rss bytes)
    stop = threading.Event()
    with tempfile.TemporaryDirectory(prefix="difftrack-bench-memory-") as tmp:
        results = Path(tmp) / "results.csv"

        def sample() -> None:
            t0 = time.monotonic()
            while not stop.is_set():
                rows = max(0, results.read_bytes().count(b"\n") - 1) if results.exists() else 0
                samples.append((time.monotonic() - t0, rows, _rss_bytes()))
                stop.wait(0.2)

        with Engine[RunTask, RunOutcome](EngineOptions(workers=2), label="bench-memory") as engine:
            before = _rss_bytes()
            sampler = threading.Thread(target=sample, name="bench-sweep-rss", daemon=True)
            sampler.start()
            t0 = time.perf_counter()
            try:
                result = run_sweep(spec, Path(tmp), engine, progress=False, plots=False)
            finally:
                stop.set()
                sampler.join()
            wall = time.perf_counter() - t0
            samples.append((samples[-1][0] if samples else 0.0, runs, _rss_bytes()))  # the end, all rows written
    done = result.summary["runs"]
    at = {k: next((rss for _t, rows, rss in samples if rows >= k), None) for k in (1_000, runs // 2, runs)}
    peak = max(rss for _t, _rows, rss in samples)
    first = at[1_000] if runs >= 1_000 else samples[0][2]
    after = samples[-1][2]
    say(f"  {runs} runs in {wall:.0f} s; client RSS {before / 2**20:.0f} MB before, peak {peak / 2**20:.0f} MB")
    return {
        "runs": runs, "recorded": done["recorded"], "errors": done["errors"], "wall_s": wall,
        "runs_per_s": runs / wall, "rss_before_mb": before / 2**20, "rss_peak_mb": peak / 2**20,
        "rss_at_runs_mb": {str(k): (None if v is None else v / 2**20) for k, v in at.items()},
        "rss_end_mb": after / 2**20,
        "growth_after_first_1000_mb": (after - first) / 2**20 if first is not None else None,
        "samples": [[round(t, 2), rows, round(rss / 2**20, 2)] for t, rows, rss in samples[:: max(1, len(samples)
                                                                                              // 200)]],
    }


def markdown(doc: dict[str, Any]) -> str:
    """``sweep.md``."""
    o, m = doc["overhead"], doc["memory"]
    ok = doc["verdicts"]
    med = o["median_s"]
    lines = [
        "# Sweep engine", "",
        f"`{doc['command']}` on {doc['date']} (Python {doc['python']}, {doc['cpus']} CPUs); the embedded "
        "cluster (LocalCluster on 127.0.0.1, single-threaded worker processes).", "",
        "## Overhead and speed-up", "",
        f"{o['runs']} runs (realistic plant, 10 s figure-eight, model error; {1e3 * o['sequential_per_run_s']:.0f} ms "
        f"each sequentially), {o['rounds']} rounds alternating, medians:", "",
        "| how | median s | rounds s |", "|---|---|---|",
        *(f"| {k} | {med[k]:.2f} | {', '.join(f'{x:.2f}' for x in v)} |" for k, v in o["times_s"].items()),
        "",
        f"- **Overhead of the engine on one worker: {100 * o['overhead']:+.1f} %** "
        f"({1e3 * o['overhead_per_run_s']:+.1f} ms per run; target at most {100 * TARGET_OVERHEAD:.0f} %: "
        f"{'met' if ok['overhead'] else 'MISSED'}). It includes the whole sweep: the plan and its ids, the "
        "fan-out, `results.csv`, the summary.",
        f"- **Speed-up of 2 workers over 1: {o['speedup_2_over_1']:.2f}x** (target at least {TARGET_SPEEDUP}x: "
        f"{'met' if ok['speedup'] else 'MISSED'}).",
        "- Cluster start (not in the times above): " + ", ".join(
            f"{k} {v:.1f} s" for k, v in o["cluster_start_s"].items()) + ".",
        "", "## Client memory", "",
        f"{m['runs']:,} runs (ideal plant, 0.2 s each) on 2 workers in {format_duration(m['wall_s'])} "
        f"({m['runs_per_s']:.0f} runs/s), {m['errors']} errors. Resident set of the client process (which also "
        "hosts the embedded scheduler):", "",
        "| when | RSS MB |", "|---|---|",
        f"| before the sweep (cluster started) | {m['rss_before_mb']:.0f} |",
        *(f"| after {int(k):,} runs | {'-' if v is None else f'{v:.0f}'} |" for k, v in m["rss_at_runs_mb"].items()),
        f"| peak | {m['rss_peak_mb']:.0f} |", "",
    ]
    growth = m["growth_after_first_1000_mb"]
    if growth is not None:
        span = f"from run 1,000 to run {m['runs']:,}" if m["runs"] >= 1_000 else "over the sweep"
        lines += [f"- **Growth {span}: {growth:+.1f} MB** "
                  f"({'bounded' if ok['memory'] else 'NOT bounded'}: results are streamed to `results.csv` and "
                  "the client keeps only the futures in flight, twice the workers' threads).", ""]
    lines += ["See `sweep.json` for every sample.", ""]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's own options (``--out``, ``--quick``, ``--no-progress`` exist already)."""
    parser.add_argument("--memory-runs", type=int, default=None, metavar="N",
                        help=f"runs of the memory measurement (default {MEMORY_RUNS:,}; "
                             f"{QUICK['memory_runs']} with --quick)")


def run(args: argparse.Namespace) -> int:
    """``difftrack bench sweep``: measure, write ``sweep.json`` / ``sweep.md``; 0 when every target is met."""
    import datetime as _dt
    import os

    quick = bool(args.quick)

    def say(text: str) -> None:
        if not args.no_progress:
            sys.stderr.write(text + "\n")
            sys.stderr.flush()

    say("bench sweep: overhead and speed-up")
    over = measure_overhead(samples=QUICK["samples"] if quick else OVERHEAD_SAMPLES,
                            rounds=QUICK["rounds"] if quick else ROUNDS, say=say)
    runs = args.memory_runs or (QUICK["memory_runs"] if quick else MEMORY_RUNS)
    say(f"bench sweep: client memory over {runs} runs")
    mem = measure_memory(runs=runs, say=say)
    growth = mem["growth_after_first_1000_mb"]
    verdicts = {"overhead": over["overhead"] <= TARGET_OVERHEAD, "speedup": over["speedup_2_over_1"] >= TARGET_SPEEDUP,
                "memory": growth is not None and growth < 20.0}
    doc = {"command": "difftrack bench sweep" + (" --quick" if quick else ""), "quick": quick,
           "date": _dt.datetime.now().isoformat(timespec="seconds"), "python": platform.python_version(),
           "cpus": os.cpu_count(), "targets": {"overhead": TARGET_OVERHEAD, "speedup": TARGET_SPEEDUP,
                                               "memory_growth_mb_below": 20.0},
           "overhead": over, "memory": mem, "verdicts": verdicts}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(doc, out / "sweep.json")
    (out / "sweep.md").write_text(markdown(doc), encoding="utf-8")
    print(f"bench sweep: overhead {100 * over['overhead']:+.1f} % ({1e3 * over['overhead_per_run_s']:+.1f} ms/run), "
          f"speed-up {over['speedup_2_over_1']:.2f}x, client RSS peak {mem['rss_peak_mb']:.0f} MB over "
          f"{runs:,} runs; results in {out}/sweep.md, sweep.json")
    return 0 if all(verdicts.values()) else 1

