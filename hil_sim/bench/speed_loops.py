"""The timed loops of ``difftrack bench speed``: a controller alone, the firmware loop, the full stack, the harness.

Each loop runs in lockstep in this process, timed with ``time.perf_counter``
around the whole run (and, for the full stack's breakdown, around each part
of every cycle: :class:`StackTimers`). :func:`full_stack` runs the four
interleaved at one period and keeps the best of each.
"""

from __future__ import annotations

import cProfile
import gc
import shutil
import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_model.controller_api import make_controller
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.loop import LoopInputs
from firmware_model.plant import exact_step
from firmware_model.reference import Reference
from firmware_model.supervisor_io import NO_REQUESTS
from hil_sim.harness import RunOptions
from hil_sim.harness import run as harness_run
from hil_sim.plants import EmulatedPlant, IdealPlant
from hil_sim.run_config import RunConfig, load_config
from link.runtime.operator import START_REQUEST
from link.runtime.parts import build_loop, load_reference, start_pose
from link.runtime.scheduler import LockstepScheduler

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
def percentile(sorted_values: Sequence[float], p: float) -> float:
    """Nearest-rank percentile of an ascending list."""
    n = len(sorted_values)
    i = min(n - 1, max(0, -(-int(p * n) // 100) - 1)) if p < 100 else n - 1
    return sorted_values[i]


def controller_samples(name: str, *, steps: int) -> tuple[list[int], int, int]:
    """One closed-loop run of a controller with the limiter and the exact plant at T = 0.05 s.

    Returns each step's compute (``step`` + limiter + ``applied``, ns), the
    run's wall time (ns) and its cycles.
    """
    cfg = load_config(None, [*CONTROLLERS[name], "controller.period_s=0.05",
                             f"scenario.duration_s={steps * 0.05}"])
    T = cfg.controller.period_s
    ref = load_reference(cfg)
    samples: list[int] = []
    perf = time.perf_counter_ns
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
    return samples, perf() - t_loop, ref.n_steps


def controller_compute(name: str, *, steps: int, repeats: int) -> dict[str, Any]:
    """Compute time per step of one controller, and its lockstep throughput with the exact plant."""
    samples: list[int] = []
    loop_ns = 0
    cycles = 0
    for _ in range(repeats):
        run, wall_ns, n = controller_samples(name, steps=steps)
        samples.extend(run)
        loop_ns += wall_ns
        cycles += n
    samples.sort()
    return {"controller": name, "steps": len(samples),
            "compute_median_us": percentile(samples, 50) / 1e3,
            "compute_p99_us": percentile(samples, 99) / 1e3,
            "compute_max_us": samples[-1] / 1e3,
            "lockstep_exact_plant_cycles_per_s": cycles / (loop_ns / 1e9)}


def full_stack_config(period_s: float, duration_s: float, *overrides: str) -> RunConfig:
    """The full stack's configuration: ``paper+improved`` at ``period_s`` for ``duration_s`` of reference."""
    return load_config(None, [*CONTROLLERS["paper+improved"], f"controller.period_s={period_s}",
                              f"scenario.duration_s={duration_s}", *overrides])


def controller_exact_loop(cfg: RunConfig) -> tuple[int, float]:
    """The controller alone (step, limiter, applied) against the exact plant (6), no timers.

    Returns (cycles, wall seconds): the denominator of the full stack's ratio.
    """
    T = cfg.controller.period_s
    ref = load_reference(cfg)
    ctrl = make_controller(cfg.controller, cfg.robot)
    limiter = WheelLimiter.from_robot(cfg.robot)
    pose = start_pose(cfg, ref)
    ctrl.reset(*pose)
    gc.collect()
    t0 = time.perf_counter()
    for k in range(ref.n_steps):
        out = ctrl.step(k, pose[0], pose[1], pose[2], ref)
        wl, wr = body_to_wheels(out.u1_mps, out.u2_radps, cfg.robot)
        lim = limiter.limit(wl, wr, T)
        u1, u2 = wheels_to_body(lim.left_radps, lim.right_radps, cfg.robot)
        ctrl.applied(u1, u2)
        pose = exact_step(pose[0], pose[1], pose[2], u1, u2, T)
    return ref.n_steps, time.perf_counter() - t0


def log_frames(log: Path) -> int:
    """Frames in a ``can.log`` (one record a line, both ways)."""
    with open(log, encoding="utf-8") as fh:
        return sum(1 for line in fh if line.strip())


@dataclass
class StackTimers:
    """Where a full-stack cycle's time goes, summed over a run (s): the emulator
    (``EmulatorNode.advance``), the drive port's ``sense`` (drain, decode, log,
    feedback), the firmware loop's ``step`` and the port's ``act`` (encode,
    send, log)."""

    emulator_s: float = 0.0
    sense_s: float = 0.0
    step_s: float = 0.0
    act_s: float = 0.0


def _loop_against(cfg: RunConfig, reference: Reference, plant: IdealPlant | EmulatedPlant, now: list[float], *,
                  timers: StackTimers | None = None, profiler: cProfile.Profile | None = None) -> tuple[int, float]:
    """The firmware loop against ``plant`` in lockstep: (cycles, wall seconds).

    ``timers``: also time each part of every cycle (an emulated plant only;
    the timer calls add their own cost). ``profiler``: enabled for the loop
    only.
    """
    T = cfg.controller.period_s
    loop = build_loop(cfg, reference)
    max_cycles = reference.n_steps + int(2.0 / T)
    cycles = 0
    perf = time.perf_counter
    emulated = plant if isinstance(plant, EmulatedPlant) else None
    gc.collect()
    if profiler is not None:
        profiler.enable()
    t0 = perf()
    try:
        for k in range(max_cycles):
            t = k * T
            now[0] = t
            inputs_requests = START_REQUEST if k == 0 else NO_REQUESTS
            if timers is not None and emulated is not None:
                t1 = perf()
                emulated.emulator.advance(t)
                t2 = perf()
                fb = emulated.port.sense(t)
                t3 = perf()
                out = loop.step(LoopInputs(t, fb, 0, requests=inputs_requests))
                t4 = perf()
                plant.act(t, out.drive_action, out.wheel_cmd_radps)
                t5 = perf()
                timers.emulator_s += t2 - t1
                timers.sense_s += t3 - t2
                timers.step_s += t4 - t3
                timers.act_s += t5 - t4
            else:
                fb = plant.sense(t)
                out = loop.step(LoopInputs(t, fb, 0, requests=inputs_requests))
                plant.act(t, out.drive_action, out.wheel_cmd_radps)
            cycles += 1
            if loop.reference_done:
                break
    finally:
        wall = perf() - t0
        if profiler is not None:
            profiler.disable()
        plant.close()
    return cycles, wall


def firmware_loop_exact(cfg: RunConfig) -> tuple[int, float]:
    """The firmware loop (odometry, supervisor, controller, limits) against the exact plant, no bus."""
    reference = load_reference(cfg)
    return _loop_against(cfg, reference, IdealPlant(cfg.robot, start_pose(cfg, reference)), [0.0])


def full_stack_loop(cfg: RunConfig, out_dir: Path, *, timers: StackTimers | None = None,
                    profiler: cProfile.Profile | None = None) -> tuple[int, float]:
    """The firmware loop against the emulated plant on the in-process bus, lockstep.

    Returns (cycles, wall seconds). No trace, no truth, no metrics: what a
    deployed loop and its drives do each period (the drive client, the
    codec, the bus, ``can.log``, the emulated drives and robot).
    """
    reference = load_reference(cfg)
    now = [0.0]
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = EmulatedPlant(cfg, "virtual", start_pose(cfg, reference), out_dir, lockstep=True, clock=lambda: now[0])
    return _loop_against(cfg, reference, plant, now, timers=timers, profiler=profiler)


def full_stack(period_s: float, duration_s: float, repeats: int) -> dict[str, Any]:
    """Per-cycle time of the controller, the firmware loop, the full stack and the harness at one period.

    The four run interleaved, ``repeats`` times each; each figure is the best
    run (the least disturbed by whatever else the machine is doing), and the
    ratios are of those figures, all from this one process. Beside them, for
    a loaded machine: each loop's median over the rounds, and the paired
    ratios (``paired``: the median over the rounds of one round's ratio, the
    two loops run one after the other). One more full-stack run, with a
    timer around each part of the cycle, says where its time goes, and its
    ``can.log`` how many frames a cycle carries.
    """
    cfg = full_stack_config(period_s, duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-"))
    rounds: dict[str, list[float]] = {k: [] for k in ("controller", "loop", "stack", "harness")}
    counts: dict[str, int] = {}
    timers = StackTimers()
    try:
        for i in range(repeats):
            for key, (cycles, wall) in (("controller", controller_exact_loop(cfg)),
                                        ("loop", firmware_loop_exact(cfg)),
                                        ("stack", full_stack_loop(cfg, tmp / f"loop{i}")),
                                        ("harness", _harness_once(cfg, tmp / f"harness{i}"))):
                counts[key] = cycles
                rounds[key].append(wall / cycles)
        parts_cycles, _ = full_stack_loop(cfg, tmp / "parts", timers=timers)
        frames = log_frames(tmp / "parts" / "can.log")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    best = {k: min(v) for k, v in rounds.items()}
    us = {k: v * 1e6 for k, v in best.items()}
    return {"period_s": period_s, "repeats": repeats, "cycles": counts["stack"],
            "wall_s": best["stack"] * counts["stack"], "cycles_per_s": 1.0 / best["stack"],
            "emulator_substeps_per_cycle": round(period_s / cfg.emulator.substep_s),
            "harness_cycles": counts["harness"], "harness_wall_s": best["harness"] * counts["harness"],
            "harness_cycles_per_s": 1.0 / best["harness"],
            "controller_exact_us": us["controller"], "firmware_loop_exact_us": us["loop"],
            "full_stack_us": us["stack"], "harness_us": us["harness"],
            "full_stack_over_controller": us["stack"] / us["controller"],
            "firmware_loop_over_controller": us["loop"] / us["controller"],
            "harness_over_full_stack": us["harness"] / us["stack"],
            "can_frames_per_cycle": frames / parts_cycles,
            "full_stack_over_firmware_loop": us["stack"] / us["loop"],
            "median_us": {k: statistics.median(v) * 1e6 for k, v in rounds.items()},
            "rounds_us": {k: [x * 1e6 for x in v] for k, v in rounds.items()},
            "paired": {"full_stack_over_firmware_loop": _paired(rounds["stack"], rounds["loop"]),
                       "firmware_loop_over_controller": _paired(rounds["loop"], rounds["controller"])},
            "parts_us": {"emulator": timers.emulator_s / parts_cycles * 1e6,
                         "drive port sense": timers.sense_s / parts_cycles * 1e6,
                         "firmware loop step": timers.step_s / parts_cycles * 1e6,
                         "drive port act": timers.act_s / parts_cycles * 1e6}}


def _paired(num: list[float], den: list[float]) -> float:
    """The median over the rounds of one round's ratio ``num / den`` (both measured in that round)."""
    return statistics.median(a / b for a, b in zip(num, den, strict=True))


def _harness_once(cfg: RunConfig, out_dir: Path) -> tuple[int, float]:
    """One run through the whole harness (the runner: trace, truth, metrics, its outputs written; no
    plot), its parts built beforehand as the full-stack loop's are: (cycles, wall s)."""
    reference = load_reference(cfg)
    loop = build_loop(cfg, reference)
    scheduler = LockstepScheduler(cfg.controller.period_s)
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = EmulatedPlant(cfg, "virtual", start_pose(cfg, reference), out_dir, lockstep=True, clock=scheduler.now_s)
    gc.collect()
    t0 = time.perf_counter()
    rep = harness_run(cfg, RunOptions(plant="realistic", clock="sim", out_dir=out_dir, progress=False, plot=False),
                      port=plant, scheduler=scheduler, loop=loop).report
    return rep["timing"]["cycles"], time.perf_counter() - t0
