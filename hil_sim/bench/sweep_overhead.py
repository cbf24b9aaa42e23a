"""``difftrack bench sweep``: what the sweep engine costs, how it scales, and what the client holds.

Three measurements, on the embedded cluster (``LocalCluster`` on 127.0.0.1,
one single-threaded worker process each):

1. **Overhead per run.** The same runs (realistic plant, a 10 s figure-eight,
   Monte-Carlo model error) done sequentially in one process (a plain loop
   over :func:`hil_sim.sweep.task.run_task` in a fresh process, as clean as
   a worker's: this one hosts the embedded schedulers), and as a whole
   :func:`hil_sim.sweep.core.run_sweep` on one worker (plan, fan-out,
   ``results.csv``, summary; no plots). Both are warm (imports done, one run
   first), the cluster's start is timed apart. Overhead = engine / sequential
   - 1 (target at most 3 %), per run = their difference over the runs. Each
   is timed :data:`ROUNDS` times, alternating. The figures compare the best
   round of each (on a shared machine other processes only ever add time,
   and they hurt two workers more than one); the medians are reported beside.
2. **Speed-up** of two workers over one on the same sweep (target at least
   1.8x on this two-core machine): the best 1-worker time over the best
   2-worker time.
3. **Client memory** over a sweep of :data:`MEMORY_RUNS` short runs (ideal
   plant, 0.2 s) on a ``dask scheduler`` and two ``dask worker`` processes
   of its own (127.0.0.1), so that this process is the client alone: its
   resident set sampled every 0.2 s with the number of rows written at the
   time (and the scheduler's beside it). Bounded means the resident set at
   the end is the one after the first thousand runs, give or take a few MB.

Results: ``sweep.json`` and ``sweep.md`` in ``--out``. (The module is
``sweep_overhead``, not ``sweep``: :mod:`hil_sim.sweep` is the sweep engine
it measures; the command stays ``difftrack bench sweep``.)
"""

from __future__ import annotations

import argparse
import platform
import resource
import signal
import socket
import statistics
import subprocess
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

ROUNDS = 5
OVERHEAD_SAMPLES = 30  # x 2 periods = 60 runs
MEMORY_RUNS = 10_000
TARGET_OVERHEAD = 0.03  # issue 31 (was 5 %)
TARGET_SPEEDUP = 1.8  # issue 31 (was 1.7x)
#: ``--quick``: the bench's structure, not its figures (the test suite runs it). 40 memory runs are a few
#: seconds on the two workers and still sampled many times (every 0.2 s); 300 took half a minute.
QUICK = {"rounds": 1, "samples": 4, "memory_runs": 40}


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


def sequential_seconds(samples: int) -> float:
    """The runs of :func:`overhead_spec` one after the other in this process (warm: one run first)."""
    tasks = list(Plan(overhead_spec(samples)).tasks())
    run_task(tasks[0])
    t0 = time.perf_counter()
    for t in tasks:
        out = run_task(t)
        assert out["error"] is None, out["error"]
    return time.perf_counter() - t0


def _sequential(samples: int) -> float:
    """:func:`sequential_seconds` in a process of its own, as clean as a worker's.

    Not in this one: the embedded clusters' schedulers and clients live here,
    and their event loops would take the interpreter from the runs.
    """
    code = f"import hil_sim.bench.sweep_overhead as b; print(repr(b.sequential_seconds({samples})))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=3600)
    return float(done.stdout.strip().splitlines()[-1])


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
            times["sequential"].append(_sequential(samples))
            for label, engine in engines.items():
                times[label].append(_timed_sweep(engine, spec))
            say(f"  round {r + 1}/{rounds}: " + ", ".join(f"{k} {v[-1]:.2f} s" for k, v in times.items()))
    finally:
        for engine in engines.values():
            engine.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    best = {k: min(v) for k, v in times.items()}
    return {
        "runs": n, "rounds": rounds, "times_s": times, "median_s": med, "best_s": best, "cluster_start_s": starts,
        "overhead": best["1 worker"] / best["sequential"] - 1.0,
        "overhead_per_run_s": (best["1 worker"] - best["sequential"]) / n,
        "overhead_of_medians": med["1 worker"] / med["sequential"] - 1.0,
        "sequential_per_run_s": best["sequential"] / n,
        "speedup_2_over_1": best["1 worker"] / best["2 workers"],
        "speedup_of_medians": med["1 worker"] / med["2 workers"],
    }


def _rss_bytes(pid: int | str = "self") -> int:
    with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Cluster:
    """``dask scheduler`` and two single-threaded ``dask worker`` processes on 127.0.0.1 (a port of its own)."""

    def __init__(self, log_dir: Path) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen[bytes]] = []

    def __enter__(self) -> _Cluster:
        dask = str(Path(sys.executable).parent / "dask")
        loopback = ["--dashboard-address", "127.0.0.1:0", "--no-dashboard"]
        try:
            self._start([dask, "scheduler", "--host", "127.0.0.1", "--port", str(self.port), *loopback],
                        "scheduler", "Scheduler at")
            for i in range(2):
                self._start([dask, "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                             "--name", f"w{i}", *loopback], f"worker{i}", None)
        except BaseException:
            self.__exit__()
            raise
        return self

    def _start(self, cmd: list[str], name: str, ready: str | None) -> None:
        log = self.log_dir / f"{name}.log"
        with open(log, "wb") as fh:
            self.procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh))
        deadline = time.monotonic() + 60
        while ready is not None and ready not in log.read_text(errors="replace"):
            if time.monotonic() > deadline or self.procs[-1].poll() is not None:
                raise RuntimeError(f"{name} did not start: {log.read_text(errors='replace')[-2000:]}")
            time.sleep(0.1)

    def __exit__(self, *exc: object) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def measure_memory(*, runs: int, say: Any) -> dict[str, Any]:
    """Measurement 3: the client's resident set over a sweep of ``runs`` short runs on 2 workers.

    The cluster is a ``dask scheduler`` and two ``dask worker`` processes, so
    that the client's process holds the client alone; the scheduler's
    resident set is sampled too.
    """
    spec = memory_spec(runs)
    samples: list[tuple[float, int, int, int]] = []  # (t_s, rows written, client rss, scheduler rss)
    stop = threading.Event()
    with tempfile.TemporaryDirectory(prefix="difftrack-bench-memory-") as tmp, _Cluster(Path(tmp)) as cluster:
        results = Path(tmp) / "results.csv"
        scheduler_pid = cluster.procs[0].pid

        def sample() -> None:
            t0 = time.monotonic()
            while not stop.is_set():
                rows = max(0, results.read_bytes().count(b"\n") - 1) if results.exists() else 0
                samples.append((time.monotonic() - t0, rows, _rss_bytes(), _rss_bytes(scheduler_pid)))
                stop.wait(0.2)

        with Engine[RunTask, RunOutcome](EngineOptions(scheduler=cluster.address), label="bench-memory") as engine:
            engine.wait_for_workers(2)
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
            # The end, every row written and the summary made.
            samples.append((samples[-1][0] if samples else 0.0, runs, _rss_bytes(), _rss_bytes(scheduler_pid)))
    done = result.summary["runs"]
    mb = 2**20

    def at(k: int, col: int) -> float | None:
        return next((s[col] / mb for s in samples if s[1] >= k), None)

    marks = [k for k in (1_000, runs // 2, runs) if k <= runs]
    first = at(1_000, 2) if runs >= 1_000 else samples[0][2] / mb
    peak = max(s[2] for s in samples) / mb
    say(f"  {runs} runs in {wall:.0f} s; client RSS {before / mb:.0f} MB before, peak {peak:.0f} MB")
    return {
        "runs": runs, "recorded": done["recorded"], "errors": done["errors"], "wall_s": wall,
        "runs_per_s": runs / wall, "rss_before_mb": before / mb, "rss_peak_mb": peak,
        "rss_at_runs_mb": {str(k): at(k, 2) for k in marks},
        "scheduler_rss_at_runs_mb": {str(k): at(k, 3) for k in marks},
        "rss_end_mb": samples[-1][2] / mb,
        "growth_after_first_1000_mb": None if first is None else samples[-1][2] / mb - first,
        "samples": [[round(s[0], 2), s[1], round(s[2] / mb, 2), round(s[3] / mb, 2)]
                    for s in samples[:: max(1, len(samples) // 200)]],
    }


def _mb(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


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
        f"each sequentially), {o['rounds']} rounds alternating; load average "
        f"{doc['load_average'][0]:.1f} / {doc['load_average'][1]:.1f} at the start / end:", "",
        "| how | best s | median s | rounds s |", "|---|---|---|---|",
        *(f"| {k} | {o['best_s'][k]:.2f} | {med[k]:.2f} | {', '.join(f'{x:.2f}' for x in v)} |"
          for k, v in o["times_s"].items()),
        "",
        f"- **Overhead of the engine on one worker: {100 * o['overhead']:+.1f} %** "
        f"({1e3 * o['overhead_per_run_s']:+.1f} ms per run; of the medians {100 * o['overhead_of_medians']:+.1f} %; "
        f"target at most {100 * TARGET_OVERHEAD:.0f} %: {'met' if ok['overhead'] else 'MISSED'}). It includes the "
        "whole sweep: the plan and its ids, the fan-out, `results.csv`, the summary.",
        f"- **Speed-up of 2 workers over 1: {o['speedup_2_over_1']:.2f}x** (of the medians "
        f"{o['speedup_of_medians']:.2f}x; target at least {TARGET_SPEEDUP}x: {'met' if ok['speedup'] else 'MISSED'}).",
        "- Cluster start (not in the times above): " + ", ".join(
            f"{k} {v:.1f} s" for k, v in o["cluster_start_s"].items()) + ".",
        "", "## Client memory", "",
        f"{m['runs']:,} runs (ideal plant, 0.2 s each) on a `dask scheduler` and two `dask worker` processes "
        f"(127.0.0.1) in {format_duration(m['wall_s'])} ({m['runs_per_s']:.0f} runs/s), {m['errors']} errors. "
        "Resident set of the client's process (the sweep: plan, fan-out, `results.csv`, summary) and, for "
        "comparison, of the scheduler's:", "",
        "| when | client RSS MB | scheduler RSS MB |", "|---|---|---|",
        f"| before the sweep (connected) | {m['rss_before_mb']:.1f} | |",
        *(f"| after {int(k):,} runs | {_mb(v)} | {_mb(m['scheduler_rss_at_runs_mb'][k])} |"
          for k, v in m["rss_at_runs_mb"].items()),
        f"| peak | {m['rss_peak_mb']:.1f} | |", "",
    ]
    growth = m["growth_after_first_1000_mb"]
    if growth is not None:
        span = f"from run 1,000 to run {m['runs']:,}" if m["runs"] >= 1_000 else "over the sweep"
        lines += [f"- **Growth {span}: {growth:+.1f} MB** "
                  f"({'bounded' if ok['memory'] else 'NOT bounded'}: results are streamed to `results.csv` and "
                  "the client keeps only the futures in flight, twice the workers' threads, and a set of the "
                  "runs' ids).", ""]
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

    load_start = os.getloadavg()[0]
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
           "overhead": over, "memory": mem, "verdicts": verdicts,
           "load_average": [load_start, os.getloadavg()[0]]}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(doc, out / "sweep.json")
    (out / "sweep.md").write_text(markdown(doc), encoding="utf-8")
    print(f"bench sweep: overhead {100 * over['overhead']:+.1f} % ({1e3 * over['overhead_per_run_s']:+.1f} ms/run), "
          f"speed-up {over['speedup_2_over_1']:.2f}x, client RSS peak {mem['rss_peak_mb']:.0f} MB over "
          f"{runs:,} runs; results in {out}/sweep.md, sweep.json")
    return 0 if all(verdicts.values()) else 1

