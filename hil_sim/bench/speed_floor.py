"""The floor under the full stack's ratio target in ``difftrack bench speed``: what a cycle cannot do without.

The target (full stack at most ``TARGET_FULL_OVER_LOOP`` times the firmware
loop alone, :mod:`hil_sim.bench.speed`) leaves the full stack, beyond the
loop's own time, ``(target - 1)`` times that time per cycle for everything
the bus and the emulated drives do. Two parts of that have a floor this
bench measures, each in the same run:

- the frames: the frames a cycle carries (the full stack's ``can.log``) times
  the least one frame costs through python-can's ``Message`` and the
  lockstep bus, its log line included
  (:func:`hil_sim.bench.speed_plant.frame_floor`);
- the emulated wheels and robot: a setpoint pair, both wheels moved to each
  encoder frame event of the cycle (the drives stream on that grid; a
  setpoint off the grid adds events) and the robot moved once, with the
  exact integration and nothing else
  (:func:`hil_sim.bench.speed_plant.physics_per_cycle`).

Their sum against what the target allows says whether the target is
reachable at all with frames on a python-can bus and the emulated physics;
the rest (the drive client's and the emulator's own work per frame, the
loop's work on the stream's samples) is what a change can still cut.
"""

from __future__ import annotations

import math
from typing import Any

from hil_sim.bench.speed_loops import full_stack_config
from hil_sim.bench.speed_plant import frame_floor, physics_per_cycle

__all__ = ["floor_budget", "floor_markdown", "measure_floor"]


def measure_floor(stack: list[dict[str, Any]], periods: tuple[float, ...], duration_s: float, *, quick: bool,
                  target: float) -> dict[str, Any]:
    """The floor's measurements and its budget against ``stack``: ``speed.json``'s ``frame_floor``,
    ``physics_per_cycle`` (one per period; none without an encoder stream) and ``floor``."""
    frame = frame_floor(2_000 if quick else 50_000, 1 if quick else 5)
    encoder_period_s = full_stack_config(periods[0], duration_s).emulator.encoder_period_s
    physics = ([] if encoder_period_s is None else
               [physics_per_cycle(T, encoder_period_s, 50 if quick else 500) for T in periods])
    return {"frame_floor": frame, "physics_per_cycle": physics,
            "floor": floor_budget(stack, frame, physics, target)}


def floor_budget(stack: list[dict[str, Any]], floor: dict[str, float], physics: list[dict[str, Any]],
                 target: float) -> list[dict[str, Any]]:
    """Per period of ``stack`` (:func:`~hil_sim.bench.speed_loops.full_stack` results): the floor and the allowance.

    ``floor`` is :func:`~hil_sim.bench.speed_plant.frame_floor`'s result,
    ``physics`` :func:`~hil_sim.bench.speed_plant.physics_per_cycle`'s at
    each period of ``stack`` (a period without one counts no physics).
    """
    by_period = {p["period_s"]: p for p in physics}
    rows = []
    for s in stack:
        frames = float(s["can_frames_per_cycle"])
        frames_us = frames * floor["logged_us"]
        cycle = by_period.get(s["period_s"])
        physics_us = 0.0 if cycle is None else float(cycle["us_per_cycle"])
        loop_us = float(s["firmware_loop_exact_us"])
        allowed_us = (target - 1.0) * loop_us
        total = frames_us + physics_us
        rows.append({"period_s": s["period_s"], "frames_per_cycle": frames, "frame_floor_us": floor["frame_us"],
                     "frame_logged_floor_us": floor["logged_us"], "frames_floor_us": frames_us,
                     "physics_intervals": 0 if cycle is None else int(cycle["intervals"]),
                     "physics_floor_us": physics_us, "floor_us": total, "firmware_loop_us": loop_us,
                     "allowed_us": allowed_us, "beyond_loop_us": float(s["full_stack_us"]) - loop_us,
                     "floor_over_allowed": total / allowed_us if allowed_us > 0 else math.inf,
                     "target_below_floor": total > allowed_us})
    return rows


def floor_markdown(rows: list[dict[str, Any]], target: float) -> list[str]:
    """The section of ``speed.md``: the floor against what the target allows, per period."""
    if not rows:
        return []
    first = rows[0]
    out = [f"## The floor under the full stack / firmware loop target ({target:g}x)", "",
           f"The least one frame costs through python-can's `Message` and the lockstep bus (two float32 packed "
           f"into a fresh `Message`, `send`, `recv` on another handle, unpacked and checked): "
           f"{first['frame_floor_us']:.2f} us; with its `can.log` line kept for a batch: "
           f"{first['frame_logged_floor_us']:.2f} us (best of the runs). The emulated wheels and robot need, per "
           "cycle, a setpoint pair, both wheels moved to each encoder frame event (one per 10 ms stream period) and "
           "the robot moved once, with the exact integration and nothing else (timed alone, best of 3). The target "
           f"leaves the full stack, beyond the firmware loop's own time, {target - 1:g}x that time per cycle.", "",
           "| T (s) | frames / cycle | frames at the floor (us) | encoder intervals | physics at the floor (us) "
           "| floor (us) | firmware loop (us) | the target allows beyond it (us) | floor / allowance "
           "| the full stack adds now (us) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['period_s']} | {r['frames_per_cycle']:.1f} | {r['frames_floor_us']:.1f} | "
                   f"{r['physics_intervals']} | {r['physics_floor_us']:.1f} | {r['floor_us']:.1f} | "
                   f"{r['firmware_loop_us']:.1f} | {r['allowed_us']:.1f} | {r['floor_over_allowed']:.2f} | "
                   f"{r['beyond_loop_us']:.1f} |")
    out.append("")
    for r in rows:
        if r["target_below_floor"]:
            verdict = (f"the target is below this floor: frames and physics alone take {r['floor_us']:.1f} us, "
                       f"{r['floor_over_allowed']:.2f}x the {r['allowed_us']:.1f} us it allows")
        else:
            verdict = (f"the target is above this floor: frames and physics alone take "
                       f"{100 * r['floor_over_allowed']:.0f} % of the {r['allowed_us']:.1f} us it allows, which "
                       f"leaves {r['allowed_us'] - r['floor_us']:.1f} us for the drive client's and the emulator's "
                       f"own work and the loop's work on the stream's samples (they take "
                       f"{r['beyond_loop_us'] - r['floor_us']:.1f} us now)")
        plural = "" if r["physics_intervals"] == 1 else "s"
        out.append(f"- T = {r['period_s']} s: {r['frames_per_cycle']:.1f} frames x "
                   f"{r['frame_logged_floor_us']:.2f} us + {r['physics_floor_us']:.1f} us of physics "
                   f"({r['physics_intervals']} encoder interval{plural}); {verdict}.")
    return [*out, ""]
