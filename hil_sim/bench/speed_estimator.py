"""The estimator's compute per cycle beside the controller's (``difftrack bench speed``, issue 26).

The estimate phase (:meth:`firmware_model.estimate.EncoderEstimate.step`:
the encoder odometry, the fusion's prediction over the cycle's encoder
samples, the external poses fused at their stamps and replayed, the blend)
with ``[localisation]`` on and an external pose at 10 Hz (2 cm, 0.02 rad,
50 ms late, on a clock of its own: ``examples/configs/external-pose.toml``),
timed with ``time.perf_counter_ns`` around each call, as
:func:`~hil_sim.bench.speed_loops.controller_compute` times the controller's
``step`` + ``applied``; median and p99 in microseconds, and their ratio to
the controller's (``paper+improved``, the full stack's) measured in the
same rounds, interleaved (target: at most :data:`TARGET_ESTIMATOR_OVER_CONTROLLER`).

The inputs are those of a real cycle: one lockstep run of the firmware loop
against the emulated drives on the in-process bus (the encoder stream every
10 ms, a few samples a cycle at T = 0.05 s), the emulated companion
computer's ``ODOMETRY`` taken on the robot's companion link as ``difftrack
run`` takes it, each cycle's :class:`~firmware_model.loop.LoopInputs` kept.
Each round then hands those inputs to a fresh estimate phase built as the
loop builds its own (nothing else feeds the estimate, so it computes what
the loop's did: :func:`estimator_compute` checks the poses match) and times
every call; the wires and the emulator are not in the figure.
"""

from __future__ import annotations

import gc
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from firmware_model.estimate import EncoderEstimate, newest_encoder_time
from firmware_model.loop import LoopInputs
from firmware_model.supervisor_io import NO_REQUESTS
from hil_sim.bench.speed_loops import controller_samples, full_stack_config, percentile
from hil_sim.plants import EmulatedPlant
from hil_sim.pose_link import emulated_pose_sources
from hil_sim.run_config import RunConfig
from link.runtime.operator import START_REQUEST
from link.runtime.parts import build_loop, load_reference, start_pose

__all__ = ["ESTIMATOR_OVERRIDES", "TARGET_ESTIMATOR_OVER_CONTROLLER", "estimator_compute", "estimator_markdown"]

#: The estimate phase's median compute per cycle over the controller's, at most (issue 26).
TARGET_ESTIMATOR_OVER_CONTROLLER = 1.0
#: ``examples/configs/external-pose.toml``: the fusion on, the emulated source at 10 Hz, 2 cm, 50 ms late.
ESTIMATOR_OVERRIDES = ("localisation.enabled=true", "mavlink.pose_delay_s=0.05", "emulated_pose.enabled=true",
                       "emulated_pose.rate_hz=10.0", "emulated_pose.position_noise_m=0.02",
                       "emulated_pose.heading_noise_rad=0.02", "emulated_pose.latency_s=0.05",
                       "emulated_pose.clock_offset_s=1000.0")
_PERIOD_S = 0.05
Recorded = tuple[LoopInputs, tuple[float, float], tuple[float, float, float]]


def record_inputs(cfg: RunConfig, out_dir: Path) -> list[Recorded]:
    """One lockstep run of the loop against the emulated drives and pose source: each cycle's inputs,
    the wheel command in flight when it ran, and the estimate's pose after it."""
    reference = load_reference(cfg)
    loop = build_loop(cfg, reference)
    now = [0.0]
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = EmulatedPlant(cfg, "virtual", start_pose(cfg, reference), out_dir, lockstep=True, clock=lambda: now[0])
    sources, _ = emulated_pose_sources(cfg, plant, lambda: now[0], None)
    T = cfg.controller.period_s
    prev_cmd = (0.0, 0.0)
    recorded: list[Recorded] = []
    try:
        for k in range(reference.n_steps + int(2.0 / T)):
            t = k * T
            now[0] = t
            fb = plant.sense(t)
            poses = tuple(m for source in sources for m in source.drain(t))
            inp = LoopInputs(t, fb, 0, requests=START_REQUEST if k == 0 else NO_REQUESTS, external_poses=poses)
            out = loop.step(inp)
            plant.act(t, out.drive_action, out.wheel_cmd_radps)
            recorded.append((inp, prev_cmd, loop.estimate.pose))
            prev_cmd = (0.0, 0.0) if out.wheel_cmd_radps is None else out.wheel_cmd_radps
            if loop.reference_done:
                break
    finally:
        plant.close()
        for source in sources:
            source.close()
    return recorded


def _estimate_samples(cfg: RunConfig, recorded: list[Recorded], samples: list[int], pose_cycle: list[bool], *,
                      fusion: bool = True) -> bool:
    """One round: the recorded inputs through a fresh estimate phase, each call timed (ns, appended to
    ``samples``; ``pose_cycle``: whether a pose came with it). Returns whether every pose was the loop's.

    ``fusion`` false: the estimate phase with ``[localisation]`` off (the odometry alone; the poses
    are not looked at, and the poses are not compared).
    """
    reference = load_reference(cfg)
    est = (build_loop(cfg, reference).estimate if fusion else
           EncoderEstimate(cfg.robot, start_pose(cfg, reference), cfg.estimator, cfg.controller.period_s))
    robot = cfg.robot
    perf = time.perf_counter_ns
    prev_now: float | None = None
    same = True
    gc.collect()
    for inp, prev_cmd, loop_pose in recorded:
        now = inp.now_s
        dt = cfg.controller.period_s if prev_now is None else now - prev_now
        prev_now = now
        enc_t = newest_encoder_time(*inp.drives)
        t0 = perf()
        est.step(inp.drives, enc_t, now, dt, prev_cmd, robot, inp.external_poses, inp.yaw_rates)
        t1 = perf()
        samples.append(t1 - t0)
        pose_cycle.append(bool(inp.external_poses))
        same = same and (not fusion or est.pose == loop_pose)
    return same


def _stats(samples: list[int]) -> dict[str, float]:
    s = sorted(samples)
    return {"median_us": percentile(s, 50) / 1e3, "p99_us": percentile(s, 99) / 1e3, "max_us": s[-1] / 1e3}


def estimator_compute(*, steps: int, repeats: int) -> dict[str, Any]:
    """The estimate phase's compute per cycle and the controller's, interleaved over ``repeats`` rounds."""
    cfg = full_stack_config(_PERIOD_S, steps * _PERIOD_S, *ESTIMATOR_OVERRIDES)
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-est-"))
    try:
        recorded = record_inputs(cfg, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    est: list[int] = []
    ctrl: list[int] = []
    odometry: list[int] = []
    with_pose: list[bool] = []
    same = True
    for _ in range(repeats):
        ctrl.extend(controller_samples("paper+improved", steps=steps)[0])
        same = _estimate_samples(cfg, recorded, est, with_pose) and same
        _estimate_samples(cfg, recorded, odometry, [], fusion=False)
    e, c = _stats(est), _stats(ctrl)
    posed = [s for s, p in zip(est, with_pose, strict=True) if p]
    plain = [s for s, p in zip(est, with_pose, strict=True) if not p]
    ratio = e["median_us"] / c["median_us"]
    return {"controller": "paper+improved", "period_s": _PERIOD_S, "pose_rate_hz": 10.0, "repeats": repeats,
            "cycles": len(recorded), "cycles_with_pose": sum(1 for r in recorded if r[0].external_poses),
            "poses": sum(len(r[0].external_poses) for r in recorded),
            "estimate": e, "controller_compute": c, "odometry_alone": _stats(odometry),
            "estimate_with_pose_median_us": _stats(posed)["median_us"] if posed else None,
            "estimate_without_pose_median_us": _stats(plain)["median_us"] if plain else None,
            "estimator_over_controller": ratio, "target": TARGET_ESTIMATOR_OVER_CONTROLLER,
            "met": ratio <= TARGET_ESTIMATOR_OVER_CONTROLLER, "replay_matches_loop": same}


def estimator_markdown(row: dict[str, Any]) -> list[str]:
    """The section of ``speed.md``: the estimate phase beside the controller."""
    e, c, o = row["estimate"], row["controller_compute"], row["odometry_alone"]
    posed, plain = row["estimate_with_pose_median_us"], row["estimate_without_pose_median_us"]
    split = ("" if posed is None or plain is None else
             f" Median of the cycles a pose came with: {posed:.1f} us; of the others: {plain:.1f} us.")
    return ["## Estimator compute per cycle ([localisation] on, external pose at 10 Hz, T = 0.05 s, figure-eight)",
            "",
            "The estimate phase (odometry, the fusion's prediction over the cycle's encoder samples, the poses "
            "fused at their stamps and replayed, the blend) on the inputs of a lockstep run against the emulated "
            "drives and pose source, each call timed; the controller (step, limiter, applied, with the exact "
            f"plant) in the same rounds, interleaved ({row['repeats']} rounds of {row['cycles']} cycles, "
            f"{row['cycles_with_pose']} with a pose).", "",
            "| phase | median (us) | p99 (us) | max (us) |", "|---|---|---|---|",
            f"| estimate | {e['median_us']:.1f} | {e['p99_us']:.1f} | {e['max_us']:.0f} |",
            f"| controller ({row['controller']}) | {c['median_us']:.1f} | {c['p99_us']:.1f} | {c['max_us']:.0f} |",
            f"| estimate, [localisation] off (the odometry alone) | {o['median_us']:.1f} | {o['p99_us']:.1f} | "
            f"{o['max_us']:.0f} |",
            "", f"Target: the estimate's median at most {row['target']:g}x the controller's: "
            f"{'met' if row['met'] else 'MISSED'} ({row['estimator_over_controller']:.2f}x).{split}", ""]
