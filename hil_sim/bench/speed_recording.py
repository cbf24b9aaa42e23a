"""``difftrack bench speed``'s recording rows: what ``run.mcap`` and the live view cost a lockstep cycle.

The whole harness (:func:`hil_sim.harness.run`: the full stack with the
trace, the truth and the metrics) in lockstep, four ways interleaved
(:data:`VARIANTS`): no recording, ``run.mcap`` (the recorder on the
observer hook and the ``can.log`` tap, writing between cycles), ``run.mcap``
with the live view (the SDK's server on 127.0.0.1 at a port the system
picks, no client), and no recording again (:data:`CONTROL`: the same way
twice, so the table shows how far two runs of one way differ on this
machine, the floor under any difference it shows). Figures, the best of the
repetitions:

- the cycle's compute at the median, two ways: the thread's CPU time
  around each cycle (``time.thread_time_ns``: what the cycle itself did,
  whatever else the machine runs meanwhile) and the wall time (the lockstep
  scheduler's ``measure_compute``, ``time.perf_counter_ns``); what the
  recording adds to the cycle, queueing only (target: at most
  :data:`TARGET_COMPUTE_CHANGE_PCT` %, judged on the CPU time);
- the run's time per cycle, wall clock, the writing included: in simulated
  time nothing sleeps, so the writing between cycles is not hidden in any
  slack; this is what a lockstep run (a sweep's) pays for recording;
- the recorder's own time on the cycle, timed around its calls there (the
  observer's ``on_cycle`` and the ``can.log`` tap's per frame), each cycle's
  summed, at the median and the 99th percentile: the queueing the cycle
  pays, free of the run-to-run spread the first figure carries. Its timers
  (a call and two clock reads per frame) add about as much again as the
  tap they time, so they run in runs of their own, one per repetition and
  recording, not in the runs the first figure compares.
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

import can
import numpy as np

from hil_sim.bench.speed_loops import full_stack_config
from hil_sim.harness import RunOptions
from hil_sim.harness import run as harness_run
from hil_sim.plants import EmulatedPlant
from link.runtime.observer import CycleRecord
from link.runtime.os_options import OptionReport
from link.runtime.parts import build_loop, load_reference, start_pose
from link.runtime.recording.options import NO_RECORDING, RecordingOptions, open_recorder
from link.runtime.recording.recorder import Recorder
from link.runtime.scheduler import Cycle, Idle, LockstepScheduler
from link.runtime.timing import TimingLog
from link.runtime.trace import TruthColumns

VARIANTS: dict[str, RecordingOptions] = {
    "off": NO_RECORDING,
    "mcap": RecordingOptions(mcap=True),
    "mcap+live": RecordingOptions(mcap=True, live="127.0.0.1:0"),
}
#: No recording, run again: the control (its change is the two runs' spread).
CONTROL = "off, again"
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

    def run(self, cycle: Cycle, max_cycles: int | None = None, idle: Idle | None = None) -> TimingLog:
        cpu, samples = time.thread_time_ns, self.cpu_ns

        def timed(now_s: float, k: int) -> bool:
            t0 = cpu()
            keep = cycle(now_s, k)
            samples.append(cpu() - t0)
            return keep

        return self.inner.run(timed, max_cycles, idle)


class _RecorderTimer:
    """The recorder's calls on the cycle, timed: each cycle's ``on_cycle`` plus its frames' taps (ns).

    A :class:`~link.canlog.FrameTap` (``can.log``'s tap, each call passed on to the recorder's).
    """

    def __init__(self, recorder: Recorder) -> None:
        self.per_cycle_ns: list[int] = []
        self._frames_ns = 0
        self._recorder = recorder
        self._clock = clock = time.perf_counter_ns
        on_cycle = recorder.on_cycle

        def timed_cycle(cycle: CycleRecord) -> TruthColumns | None:
            t0 = clock()
            out = on_cycle(cycle)
            self.per_cycle_ns.append(clock() - t0 + self._frames_ns)
            self._frames_ns = 0
            return out

        recorder.on_cycle = timed_cycle  # type: ignore[method-assign]  # the instance's, for this run only

    def can_frame(self, msg: can.Message, timestamp_s: float, is_rx: bool) -> None:
        t0 = self._clock()
        self._recorder.can_frame(msg, timestamp_s, is_rx)
        self._frames_ns += self._clock() - t0

    def can_line(self, line: str, dlc: int) -> None:
        t0 = self._clock()
        self._recorder.can_line(line, dlc)
        self._frames_ns += self._clock() - t0


def _once(period_s: float, duration_s: float, recording: RecordingOptions, out_dir: Path, *,
          time_recorder: bool = False) -> tuple[float, float, float, list[int]]:
    """One lockstep harness run: median CPU and compute per cycle s, wall s per cycle, the recorder's ns per cycle.

    ``time_recorder``: time the recorder's calls on the cycle (:class:`_RecorderTimer`; its own calls
    then add to the cycle's figures, so a run that times them is not one of the compared ones).
    """
    cfg = full_stack_config(period_s, duration_s)
    reference = load_reference(cfg)
    loop = build_loop(cfg, reference)
    scheduler = _CpuTimed(LockstepScheduler(period_s, measure_compute=True))
    out_dir.mkdir(parents=True, exist_ok=True)
    recorder = open_recorder(cfg, out_dir, recording, wall=False, context={"command": "bench speed"})
    timer = _RecorderTimer(recorder) if recorder is not None and time_recorder else None
    plant = EmulatedPlant(cfg, "virtual", start_pose(cfg, reference), out_dir, lockstep=True, clock=scheduler.now_s,
                          frame_tap=timer if timer is not None else recorder)
    gc.collect()
    t0 = time.perf_counter()
    report = harness_run(cfg, RunOptions(plant="realistic", clock="sim", out_dir=out_dir, progress=False, plot=False),
                         port=plant, scheduler=scheduler, loop=loop, recorder=recorder).report
    wall = time.perf_counter() - t0
    timing = report["timing"]
    compute = timing["compute_p50_s"]
    assert compute is not None  # measured: the scheduler was asked to
    return (statistics.median(scheduler.cpu_ns) / 1e9, compute, wall / timing["cycles"],
            timer.per_cycle_ns if timer is not None else [])


def recording_cost(period_s: float, duration_s: float, repeats: int) -> dict[str, Any]:
    """The recording rows at one period (see the module docstring)."""
    ways = {**VARIANTS, CONTROL: NO_RECORDING}
    best = {name: [math.inf, math.inf, math.inf] for name in ways}
    own: dict[str, list[int]] = {name: [] for name in VARIANTS if name != "off"}
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-rec-"))
    try:
        for i in range(repeats):
            for name, recording in ways.items():
                figures = _once(period_s, duration_s, recording, tmp / f"run{i}")[:3]
                best[name] = [min(b, f) for b, f in zip(best[name], figures, strict=True)]
                shutil.rmtree(tmp / f"run{i}", ignore_errors=True)
            for name in own:  # the recorder's own calls timed in runs of their own (the timers cost the cycle too)
                own[name].extend(_once(period_s, duration_s, ways[name], tmp / f"run{i}", time_recorder=True)[3])
                shutil.rmtree(tmp / f"run{i}", ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    off = best["off"]

    def change(value: float, base: float) -> float:
        return 100.0 * (value / base - 1.0)

    rows = {name: {"cpu_p50_us": c * 1e6, "compute_p50_us": w * 1e6, "per_cycle_us": r * 1e6,
                   "cpu_change_pct": change(c, off[0]), "compute_change_pct": change(w, off[1]),
                   "per_cycle_change_pct": change(r, off[2])}
            for name, (c, w, r) in best.items()}
    for name, samples in own.items():
        p50, p99 = (float(x) for x in np.percentile(samples, [50, 99]) / 1e3)
        rows[name].update(recorder_p50_us=p50, recorder_p99_us=p99,
                          recorder_share_pct=100.0 * p50 / rows["off"]["cpu_p50_us"])
    worst = max(rows[name]["cpu_change_pct"] for name in own)
    return {"period_s": period_s, "repeats": repeats, "variants": rows, "spread_pct": rows[CONTROL]["cpu_change_pct"],
            "target_compute_change_pct": TARGET_COMPUTE_CHANGE_PCT, "met": worst <= TARGET_COMPUTE_CHANGE_PCT,
            "recorder_met": max(rows[name]["recorder_share_pct"] for name in own) <= TARGET_COMPUTE_CHANGE_PCT}


def recording_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The section of ``speed.md``: one line per period and variant."""
    lines = ["", "## Recording (run.mcap, live view): the harness in lockstep", "",
             "The cycle's compute at the median, as the thread's CPU time and as wall time (the cycle only "
             "queues; in lockstep the queue is written every few thousand cycles and at the end), and the run's "
             "wall time per cycle (the writing included), best of the repetitions; target: the cycle's CPU time "
             f"within {TARGET_COMPUTE_CHANGE_PCT:g} % of no recording. `{CONTROL}` is no recording run a second "
             "time: its change is how far two runs of one way differ here. The recorder's own time is timed "
             "around its calls on the cycle (queueing), each cycle's summed, over all repetitions; its share is "
             "of the CPU p50 without a recording.", "",
             "| T | recording | CPU p50 | change | compute p50 | change | wall per cycle | change "
             "| recorder p50 | p99 | share |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for per in rows:
        for name, v in per["variants"].items():
            own = (f"{v['recorder_p50_us']:.2f} us | {v['recorder_p99_us']:.2f} us | {v['recorder_share_pct']:.2f} %"
                   if "recorder_p50_us" in v else "- | - | -")
            lines.append(f"| {per['period_s']} s | {name} | {v['cpu_p50_us']:.1f} us | {v['cpu_change_pct']:+.1f} % | "
                         f"{v['compute_p50_us']:.1f} us | {v['compute_change_pct']:+.1f} % | "
                         f"{v['per_cycle_us']:.1f} us | {v['per_cycle_change_pct']:+.1f} % | {own} |")
    return lines
