"""``difftrack bench speed``: controller compute time, lockstep throughput, peak memory.

Measured, on one core (one process, no workers), on the default scenario
(figure-eight at 0.3 m/s from the default 0.1 m offset):

- **controller compute**: each controller's ``step`` + ``applied`` per
  period (``time.perf_counter_ns``), in closed loop with the wheel limiter
  and the exact plant (6) at T = 0.05 s; median and p99 in microseconds;
- **controller + exact plant**: lockstep throughput of that loop (cycles/s);
- **full stack**: lockstep throughput of the firmware loop
  (:class:`firmware_model.loop.FirmwareLoop`: odometry, supervisor,
  controller, limits) against the emulated drives over the CAN codec on
  python-can's virtual bus (:class:`hil_sim.plants.EmulatedPlant`, lockstep,
  its ``can.log`` written), at T = 0.01 and 0.05 s; and the same through the
  whole harness (:func:`hil_sim.harness.run`: plus the trace, the truth and
  the metrics per cycle); best of 3 runs;
- **peak memory**: ``tracemalloc`` peak of a full-stack run, and the
  process's peak RSS (``resource.getrusage``);
- **profile**: ``cProfile`` of the full stack at T = 0.01 s, the functions
  with the most own time.

Results: ``speed.json`` and ``speed.md`` (in ``--out``). Timings vary with the
machine and its load; the test suite runs ``--quick`` and checks what is
measured, not how fast.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import json
import platform
import pstats
import resource
import shutil
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from firmware_model.controller_api import make_controller
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.loop import LoopInputs
from firmware_model.plant import exact_step
from firmware_model.supervisor import NO_REQUESTS
from hil_sim.config import RunConfig, load_config
from hil_sim.harness import RunOptions
from hil_sim.harness import run as harness_run
from hil_sim.plants import EmulatedPlant
from link.runtime.operator import START_REQUEST
from link.runtime.parts import build_loop, load_reference, start_pose

#: Controller rows of the compute table -> overrides.
CONTROLLERS: dict[str, tuple[str, ...]] = {
    "paper": ("controller.law=paper", "controller.local_origin=false", "controller.rejoin=false",
              "controller.time_scaling=false"),
    "paper+improved": ("controller.law=paper", "controller.local_origin=true", "controller.rejoin=true",
                       "controller.time_scaling=true"),
    "kanayama": ("controller.law=kanayama",),
    "pure_pursuit": ("controller.law=pure_pursuit",),
    "dfl": ("controller.law=dfl",),
}
FULL_STACK_PERIODS = (0.01, 0.05)
TARGET_FULL_STACK_CPS = 5000.0
TARGET_COMPUTE_MEDIAN_US = 50.0


def _percentile(sorted_values: Sequence[float], p: float) -> float:
    """Nearest-rank percentile of an ascending list."""
    n = len(sorted_values)
    i = min(n - 1, max(0, -(-int(p * n) // 100) - 1)) if p < 100 else n - 1
    return sorted_values[i]


def controller_compute(name: str, *, steps: int, repeats: int) -> dict[str, Any]:
    """Compute time per step of one controller, and its lockstep throughput with the exact plant."""
    cfg = load_config(None, [*CONTROLLERS[name], "controller.period_s=0.05",
                             f"scenario.duration_s={steps * 0.05}"])
    T = cfg.controller.period_s
    ref = load_reference(cfg)
    samples: list[int] = []
    loop_ns = 0
    cycles = 0
    perf = time.perf_counter_ns
    for _ in range(repeats):
        ctrl = make_controller(cfg.controller, cfg.robot)
        limiter = WheelLimiter.from_robot(cfg.robot)
        pose = start_pose(cfg, ref)
        ctrl.reset(*pose)
        gc.collect()
        t_loop = perf()
        for k in range(ref.n_steps):
            t0 = perf()
            out = ctrl.step(k, pose[0], pose[1], pose[2], ref)
            wl, wr = body_to_wheels(out.u1_mps, out.u2_radps, cfg.robot)
            lim = limiter.limit(wl, wr, T)
            u1, u2 = wheels_to_body(lim.left_radps, lim.right_radps, cfg.robot)
            t1 = perf()
            ctrl.applied(u1, u2)
            t2 = perf()
            samples.append((t1 - t0) - 0 + (t2 - t1))
            pose = exact_step(pose[0], pose[1], pose[2], u1, u2, T)
        loop_ns += perf() - t_loop
        cycles += ref.n_steps
    samples.sort()
    return {"controller": name, "steps": len(samples),
            "compute_median_us": _percentile(samples, 50) / 1e3,
            "compute_p99_us": _percentile(samples, 99) / 1e3,
            "compute_max_us": samples[-1] / 1e3,
            "lockstep_exact_plant_cycles_per_s": cycles / (loop_ns / 1e9)}


def _full_stack_config(period_s: float, duration_s: float) -> RunConfig:
    return load_config(None, [*CONTROLLERS["paper+improved"], f"controller.period_s={period_s}",
                              f"scenario.duration_s={duration_s}"])


def full_stack_loop(cfg: RunConfig, out_dir: Path) -> tuple[int, float]:
    """The firmware loop against the emulated plant on the virtual bus, lockstep.

    Returns (cycles, wall seconds). No trace, no truth, no metrics: what a
    deployed loop and its drives do each period.
    """
    T = cfg.controller.period_s
    reference = load_reference(cfg)
    start = start_pose(cfg, reference)
    loop = build_loop(cfg, reference)
    now = [0.0]
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = EmulatedPlant(cfg, "virtual", start, out_dir, lockstep=True, clock=lambda: now[0])
    max_cycles = reference.n_steps + int(2.0 / T)
    cycles = 0
    gc.collect()
    t0 = time.perf_counter()
    try:
        for k in range(max_cycles):
            t = k * T
            now[0] = t
            fb = plant.sense(t)
            out = loop.step(LoopInputs(t, fb, 0, requests=START_REQUEST if k == 0 else NO_REQUESTS))
            plant.act(t, out.drive_action, out.wheel_cmd_radps)
            cycles += 1
            if loop.reference_done:
                break
    finally:
        wall = time.perf_counter() - t0
        plant.close()
    return cycles, wall


def full_stack(period_s: float, duration_s: float, repeats: int) -> dict[str, Any]:
    """Throughput of the lean full stack and of the whole harness at one period.

    Each is the best of ``repeats`` runs (the least disturbed by whatever else
    the machine is doing).
    """
    cfg = _full_stack_config(period_s, duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-"))
    wall = h_wall = float("inf")
    try:
        for i in range(repeats):
            cycles, w = full_stack_loop(cfg, tmp / f"loop{i}")
            wall = min(wall, w)
            t0 = time.perf_counter()
            rep = harness_run(cfg, RunOptions(plant="realistic", clock="sim", out_dir=tmp / f"harness{i}",
                                              progress=False, plot=False)).report
            h_wall = min(h_wall, time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    h_cycles = rep["timing"]["cycles"]
    return {"period_s": period_s, "repeats": repeats, "cycles": cycles, "wall_s": wall,
            "cycles_per_s": cycles / wall,
            "emulator_substeps_per_cycle": round(period_s / cfg.emulator.substep_s),
            "harness_cycles": h_cycles, "harness_wall_s": h_wall,
            "harness_cycles_per_s": h_cycles / h_wall}


def peak_memory(duration_s: float) -> dict[str, Any]:
    """``tracemalloc`` peak over a full-stack run, and the process's peak RSS."""
    cfg = _full_stack_config(0.01, duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-"))
    try:
        tracemalloc.start()
        tracemalloc.reset_peak()
        full_stack_loop(cfg, tmp)
        current, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {"tracemalloc_peak_bytes": peak, "tracemalloc_end_bytes": current,
            "max_rss_bytes": rss_kib * 1024}


def profile_full_stack(duration_s: float, top: int) -> list[dict[str, Any]]:
    """cProfile of the lean full stack at T = 0.01 s: the ``top`` functions by own time."""
    cfg = _full_stack_config(0.01, duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-"))
    prof = cProfile.Profile()
    try:
        prof.enable()
        full_stack_loop(cfg, tmp)
        prof.disable()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    stats = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())  # type: ignore[attr-defined]
    rows = []
    for (filename, line, func), (_cc, nc, tt, ct, _) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append({"function": f"{_short(filename)}:{line}({func})", "calls": nc,
                     "own_s": tt, "own_share": tt / total if total else 0.0, "cumulative_s": ct})
    rows.sort(key=lambda r: r["own_s"], reverse=True)
    return rows[:top]


def _short(filename: str) -> str:
    for marker in ("/site-packages/", "/lib/python3"):
        if marker in filename:
            return filename.split(marker, 1)[1]
    for root in ("firmware_model/", "link/", "hil_sim/"):
        if root in filename:
            return root + filename.split(root, 1)[1]
    return filename


def run_bench(out_dir: Path, *, quick: bool, progress: bool) -> dict[str, Any]:
    """Every measurement; writes ``speed.json`` and ``speed.md`` to ``out_dir``."""
    steps, repeats = (60, 1) if quick else (400, 5)
    duration = 1.0 if quick else 20.0
    t0 = time.monotonic()

    def say(msg: str) -> None:
        if progress:
            sys.stderr.write(f"\rbench speed: {msg:<60}")
            sys.stderr.flush()

    compute = []
    for name in CONTROLLERS:
        say(f"controller compute: {name}")
        compute.append(controller_compute(name, steps=steps, repeats=repeats))
    stack = []
    for T in FULL_STACK_PERIODS:
        say(f"full stack, T = {T} s")
        stack.append(full_stack(T, duration, repeats=1 if quick else 3))
    say("peak memory")
    memory = peak_memory(duration)
    say("profile")
    prof = profile_full_stack(duration, 25)
    if progress:
        sys.stderr.write("\n")
    doc = {
        "meta": {"command": "difftrack bench speed" + (" --quick" if quick else ""), "quick": quick,
                 "wall_time_s": time.monotonic() - t0, "python": sys.version.split()[0],
                 "machine": platform.machine(), "processor": platform.processor() or None,
                 "steps_per_run": steps, "repeats": repeats, "full_stack_duration_s": duration,
                 "targets": {"full_stack_cycles_per_s": TARGET_FULL_STACK_CPS,
                             "controller_compute_median_us": TARGET_COMPUTE_MEDIAN_US}},
        "controller_compute": compute,
        "full_stack": stack,
        "memory": memory,
        "profile_full_stack_T0.01": prof,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "speed.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out_dir / "speed.md").write_text(markdown(doc), encoding="utf-8")
    return doc


def markdown(doc: dict[str, Any]) -> str:
    """``speed.md``: the tables and the targets."""
    m = doc["meta"]
    out = ["# Speed benchmark", "",
           f"`{m['command']}` ({m['wall_time_s']:.0f} s wall, Python {m['python']}, {m['machine']}; "
           "one process, one core; timings depend on the machine and its load).", "",
           "## Controller compute per step (closed loop with limiter and exact plant, T = 0.05 s, "
           "figure-eight)", "",
           "| controller | median (us) | p99 (us) | max (us) | lockstep with exact plant (cycles/s) |",
           "|---|---|---|---|---|"]
    for c in doc["controller_compute"]:
        out.append(f"| {c['controller']} | {c['compute_median_us']:.1f} | {c['compute_p99_us']:.1f} | "
                   f"{c['compute_max_us']:.0f} | {c['lockstep_exact_plant_cycles_per_s']:.0f} |")
    worst = max(doc["controller_compute"], key=lambda c: c["compute_median_us"])
    tgt = m["targets"]
    out += ["", f"Target: median below {tgt['controller_compute_median_us']:.0f} us for every controller: "
            f"{'met' if worst['compute_median_us'] < tgt['controller_compute_median_us'] else 'MISSED'} "
            f"(slowest median: {worst['controller']}, {worst['compute_median_us']:.1f} us).", "",
            "## Full stack, lockstep (paper+improved, emulated ODrives on the virtual CAN bus; "
            "best of 3 runs)", "",
            "| T (s) | emulator sub-steps / cycle | loop + plant (cycles/s) | whole harness, with trace "
            "and metrics (cycles/s) |", "|---|---|---|---|"]
    for s in doc["full_stack"]:
        out.append(f"| {s['period_s']} | {s['emulator_substeps_per_cycle']} | {s['cycles_per_s']:.0f} | "
                   f"{s['harness_cycles_per_s']:.0f} |")
    best = max(doc["full_stack"], key=lambda s: s["cycles_per_s"])
    ok = best["cycles_per_s"] >= tgt["full_stack_cycles_per_s"]
    out += ["", f"Target: at least {tgt['full_stack_cycles_per_s']:.0f} cycles/s on one core: "
            f"{'met' if ok else 'MISSED'} (best {best['cycles_per_s']:.0f} cycles/s at T = {best['period_s']} s"
            + ("" if ok else f", {tgt['full_stack_cycles_per_s'] / best['cycles_per_s']:.1f}x short") + ").",
            "", "## Peak memory (full stack, T = 0.01 s)", "",
            f"- tracemalloc peak: {doc['memory']['tracemalloc_peak_bytes'] / 1e6:.2f} MB "
            f"(allocated by Python during the run)",
            f"- peak RSS of the bench process: {doc['memory']['max_rss_bytes'] / 1e6:.1f} MB", "",
            "## Profile of the full stack (T = 0.01 s), by own time", "",
            "| function | calls | own (s) | share |", "|---|---|---|---|"]
    for r in doc["profile_full_stack_T0.01"]:
        out.append(f"| `{r['function']}` | {r['calls']} | {r['own_s']:.3f} | {100 * r['own_share']:.1f} % |")
    out.append("")
    return "\n".join(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options beyond ``--out``, ``--quick``, ``--no-progress``."""


def run(args: argparse.Namespace) -> int:
    """``difftrack bench speed``."""
    doc = run_bench(Path(args.out), quick=args.quick, progress=not args.no_progress)
    worst = max(doc["controller_compute"], key=lambda c: c["compute_median_us"])
    best = max(doc["full_stack"], key=lambda s: s["cycles_per_s"])
    print(f"bench speed: slowest controller median {worst['compute_median_us']:.1f} us ({worst['controller']}), "
          f"full stack {best['cycles_per_s']:.0f} cycles/s at T = {best['period_s']} s; "
          f"results in {args.out}/speed.md, speed.json")
    return 0
