"""``difftrack bench speed``'s recording rows: what ``run.mcap`` and the live view cost a lockstep cycle.

The whole harness (:func:`hil_sim.harness.run`: the full stack with the
trace, the truth and the metrics) in lockstep, three ways interleaved
(:data:`VARIANTS`): no recording, ``run.mcap`` (the recorder on the
observer hook and the ``can.log`` tap, its thread writing), and ``run.mcap``
with the live view (the SDK's server on 127.0.0.1 at a port the system
picks, no client). Two figures each, the best of the repetitions:

- the cycle's compute at the median, two ways: the thread's CPU time
  around each cycle (``time.thread_time_ns``: what the cycle itself did,
  whatever else the machine runs meanwhile) and the wall time (the lockstep
  scheduler's ``measure_compute``, ``time.perf_counter_ns``); what the
  recording adds to the cycle, queueing only (target: at most
  :data:`TARGET_COMPUTE_CHANGE_PCT` %, judged on the CPU time);
- the run's time per cycle, wall clock, the writer thread's work included:
  in simulated time nothing sleeps, so that work is not hidden in any
  slack; this is what a lockstep run (a sweep's) pays for recording.
"""

from __future__ import annotations

import gc
import math
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from hil_sim.bench.speed_loops import full_stack_config
from hil_sim.harness import RunOptions
from hil_sim.harness import run as harness_run
from hil_sim.plants import EmulatedPlant
from link.runtime.os_options import OptionReport
from link.runtime.parts import build_loop, load_reference, start_pose
from link.runtime.recording.options import NO_RECORDING, RecordingOptions, open_recorder
from link.runtime.scheduler import Cycle, LockstepScheduler
from link.runtime.timing import TimingLog

VARIANTS: dict[str, RecordingOptions] = {
    "off": NO_RECORDING,
    "mcap": RecordingOptions(mcap=True),
    "mcap+live": RecordingOptions(mcap=True, live="127.0.0.1:0"),
}
#: The cycle's compute at the median may change by at most this much with a recording (issue 32).
TARGET_COMPUTE_CHANGE_PCT = 3.0


class _CpuTimed:
    """The lockstep scheduler, each cycle's thread CPU time kept (a :class:`~link.runtime.scheduler.Scheduler`)."""

    clock_name = "sim"

    def __init__(self, inner: LockstepScheduler) -> None:
        self.inner = inner
        self.cpu_ns: list[int] = []

    @property
    def period_s(self) -> float:
        return self.inner.period_s

    @property
    def start_s(self) -> float | None:
        return self.inner.start_s

    @property
    def consecutive_overruns(self) -> int:
        return self.inner.consecutive_overruns

    @property
    def timing(self) -> TimingLog | None:
        return self.inner.timing

    @property
    def options_report(self) -> OptionReport:
        return self.inner.options_report

    def now_s(self) -> float:
        return self.inner.now_s()

    def run(self, cycle: Cycle, max_cycles: int | None = None) -> TimingLog:
        cpu, samples = time.thread_time_ns, self.cpu_ns

        def timed(now_s: float, k: int) -> bool:
            t0 = cpu()
            keep = cycle(now_s, k)
            samples.append(cpu() - t0)
            return keep

        return self.inner.run(timed, max_cycles)


def _once(period_s: float, duration_s: float, recording: RecordingOptions, out_dir: Path) -> tuple[float, float, float]:
    """One lockstep harness run: (median CPU per cycle s, median compute per cycle s, wall s per cycle)."""
    cfg = full_stack_config(period_s, duration_s)
    reference = load_reference(cfg)
    loop = build_loop(cfg, reference)
    scheduler = _CpuTimed(LockstepScheduler(period_s, measure_compute=True))
    out_dir.mkdir(parents=True, exist_ok=True)
    recorder = open_recorder(cfg, out_dir, recording, wall=False, context={"command": "bench speed"})
    plant = EmulatedPlant(cfg, "virtual", start_pose(cfg, reference), out_dir, lockstep=True, clock=scheduler.now_s,
                          frame_tap=recorder.can_frame if recorder is not None else None)
    gc.collect()
    t0 = time.perf_counter()
    report = harness_run(cfg, RunOptions(plant="realistic", clock="sim", out_dir=out_dir, progress=False, plot=False),
                         port=plant, scheduler=scheduler, loop=loop, recorder=recorder).report
    wall = time.perf_counter() - t0
    timing = report["timing"]
    compute = timing["compute_p50_s"]
    assert compute is not None  # measured: the scheduler was asked to
    return statistics.median(scheduler.cpu_ns) / 1e9, compute, wall / timing["cycles"]


def recording_cost(period_s: float, duration_s: float, repeats: int) -> dict[str, Any]:
    """The recording rows at one period (see the module docstring)."""
    best = {name: [math.inf, math.inf, math.inf] for name in VARIANTS}
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-rec-"))
    try:
        for i in range(repeats):
            for name, recording in VARIANTS.items():
                figures = _once(period_s, duration_s, recording, tmp / f"{name}{i}")
                best[name] = [min(b, f) for b, f in zip(best[name], figures, strict=True)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    off = best["off"]

    def change(value: float, base: float) -> float:
        return 100.0 * (value / base - 1.0)

    rows = {name: {"cpu_p50_us": c * 1e6, "compute_p50_us": w * 1e6, "per_cycle_us": r * 1e6,
                   "cpu_change_pct": change(c, off[0]), "compute_change_pct": change(w, off[1]),
                   "per_cycle_change_pct": change(r, off[2])}
            for name, (c, w, r) in best.items()}
    worst = max(rows[name]["cpu_change_pct"] for name in VARIANTS if name != "off")
    return {"period_s": period_s, "repeats": repeats, "variants": rows,
            "target_compute_change_pct": TARGET_COMPUTE_CHANGE_PCT, "met": worst <= TARGET_COMPUTE_CHANGE_PCT}


def recording_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The section of ``speed.md``: one line per period and variant."""
    lines = ["", "## Recording (run.mcap, live view): the harness in lockstep", "",
             "The cycle's compute at the median, as the thread's CPU time and as wall time (the cycle only "
             "queues; in lockstep the queue is written every few hundred cycles and at the end), and the run's "
             "wall time per cycle (the writing included), best of the repetitions; target: the cycle's CPU time "
             f"within {TARGET_COMPUTE_CHANGE_PCT:g} % of no recording.", "",
             "| T | recording | CPU p50 | change | compute p50 | change | wall per cycle | change |",
             "|---|---|---|---|---|---|---|---|"]
    for per in rows:
        for name, v in per["variants"].items():
            lines.append(f"| {per['period_s']} s | {name} | {v['cpu_p50_us']:.1f} us | {v['cpu_change_pct']:+.1f} % | "
                         f"{v['compute_p50_us']:.1f} us | {v['compute_change_pct']:+.1f} % | "
                         f"{v['per_cycle_us']:.1f} us | {v['per_cycle_change_pct']:+.1f} % |")
    return lines
