"""The full stack's cost per cycle on each drive family, side by side (``difftrack bench speed``).

The same firmware loop against the same emulated wheels and robot, in
lockstep on the in-process bus, as :func:`hil_sim.bench.speed_loops.full_stack_loop`
runs it; only ``[drives] protocol`` differs: ODrive CANSimple (the drives
stream, the client decodes with the DBC codec) or CiA 402 over CANopen (one
SYNC per cycle, canopen's PDO maps, the emulated object dictionary, SDO at
bring-up). The families run interleaved, best of the repeats each; the
parts (emulator, port sense, loop step, port act) come from one more timed
run of each, the frames per cycle from its ``can.log``.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path
from typing import Any

from hil_sim.bench.speed_loops import StackTimers, full_stack_config, full_stack_loop, log_frames
from hil_sim.drive_families import FAMILIES

__all__ = ["family_costs", "family_markdown"]


def family_costs(period_s: float, duration_s: float, repeats: int) -> list[dict[str, Any]]:
    """One row per drive family at ``period_s``: the full stack's time per cycle, its parts, frames per cycle."""
    cfgs = {name: full_stack_config(period_s, duration_s, f"drives.protocol={name}") for name in FAMILIES}
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-families-"))
    best = dict.fromkeys(cfgs, math.inf)
    rows: list[dict[str, Any]] = []
    try:
        for i in range(repeats):
            for name, cfg in cfgs.items():
                cycles, wall = full_stack_loop(cfg, tmp / f"{name}{i}")
                best[name] = min(best[name], wall / cycles)
        for name, cfg in cfgs.items():
            timers = StackTimers()
            cycles, _ = full_stack_loop(cfg, tmp / f"{name}-parts", timers=timers)
            rows.append({"drives": name, "period_s": period_s, "cycles": cycles, "full_stack_us": best[name] * 1e6,
                         "can_frames_per_cycle": log_frames(tmp / f"{name}-parts" / "can.log") / cycles,
                         "parts_us": {"emulator": timers.emulator_s / cycles * 1e6,
                                      "drive port sense": timers.sense_s / cycles * 1e6,
                                      "firmware loop step": timers.step_s / cycles * 1e6,
                                      "drive port act": timers.act_s / cycles * 1e6}})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    first = float(rows[0]["full_stack_us"])
    for r in rows:
        r["over_odrive"] = float(r["full_stack_us"]) / first  # FAMILIES lists the ODrive family first
    return rows


def family_markdown(blocks: list[list[dict[str, Any]]]) -> list[str]:
    """The section of ``speed.md``: one table row per drive family and period."""
    out = ["## Full stack per drive family (lockstep, paper+improved, figure-eight)", "",
           "The same loop, wheels and robot; the drive port and the emulated drives of each family. Per cycle, "
           "best of the interleaved runs; the parts from one more timed run (the timers add their own cost). "
           "CiA 402's port sense includes its emulated drives answering the cycle's SYNC (the bench's settle "
           "hook): in lockstep the answer comes within the cycle.", "",
           "| drives | T (s) | full stack (us/cycle) | over odrive | emulator | port sense | loop step | port act "
           "| CAN frames/cycle |", "|---|---|---|---|---|---|---|---|---|"]
    for rows in blocks:
        for r in rows:
            p = r["parts_us"]
            out.append(f"| {r['drives']} | {r['period_s']:g} | {r['full_stack_us']:.0f} | {r['over_odrive']:.2f} | "
                       f"{p['emulator']:.0f} | {p['drive port sense']:.0f} | {p['firmware loop step']:.0f} | "
                       f"{p['drive port act']:.0f} | {r['can_frames_per_cycle']:.1f} |")
    return [*out, ""]
