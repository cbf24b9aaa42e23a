"""``speed.md``: the tables of ``difftrack bench speed`` (see :mod:`hil_sim.bench.speed`).

Rendered from the results alone; :mod:`hil_sim.bench.speed` imports this
module, never the reverse.
"""

from __future__ import annotations

from typing import Any

from hil_sim.bench.speed_estimator import estimator_markdown
from hil_sim.bench.speed_families import family_markdown
from hil_sim.bench.speed_floor import floor_markdown


def _met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def _compute(doc: dict[str, Any]) -> list[str]:
    tgt = doc["meta"]["targets"]
    out = ["## Controller compute per step (closed loop with limiter and exact plant, T = 0.05 s, "
           "figure-eight)", "",
           "| controller | median (us) | p99 (us) | max (us) | lockstep with exact plant (cycles/s) |",
           "|---|---|---|---|---|"]
    for c in doc["controller_compute"]:
        out.append(f"| {c['controller']} | {c['compute_median_us']:.1f} | {c['compute_p99_us']:.1f} | "
                   f"{c['compute_max_us']:.0f} | {c['lockstep_exact_plant_cycles_per_s']:.0f} |")
    worst = max(doc["controller_compute"], key=lambda c: c["compute_median_us"])
    limit = tgt["controller_compute_median_us"]
    out += ["", f"Target: median below {limit:.0f} us for every controller: "
            f"{_met(worst['compute_median_us'] < limit)} (slowest median: {worst['controller']}, "
            f"{worst['compute_median_us']:.1f} us).", ""]
    return out


def _stack(doc: dict[str, Any]) -> list[str]:
    tgt = doc["meta"]["targets"]
    runs = doc["meta"]["repeats"] if doc["meta"]["quick"] else 3
    out = [f"## Full stack, lockstep (paper+improved, figure-eight; best of {min(runs, 3)} interleaved runs)", "",
           "Per cycle: the controller alone with the exact plant (6) (step, limiter, applied: the "
           "denominator of the target); the firmware loop (odometry, supervisor, controller, limits) "
           "with the exact plant, no bus; the full stack (that loop, the drive client, the CANSimple "
           "codec, the in-process bus, `can.log`, the emulated drives and robot); the whole harness "
           "(plus the trace, the truth, the metrics and the report).", "",
           "| T (s) | emulator sub-steps / cycle | controller + exact plant (us) | firmware loop + exact plant "
           "(us) | full stack (us) | whole harness (us) | full stack / firmware loop | firmware loop / controller "
           "| full stack / controller | harness / full stack | full stack (cycles/s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in doc["full_stack"]:
        out.append(f"| {s['period_s']} | {s['emulator_substeps_per_cycle']} | {s['controller_exact_us']:.1f} | "
                   f"{s['firmware_loop_exact_us']:.1f} | {s['full_stack_us']:.1f} | {s['harness_us']:.1f} | "
                   f"**{s['full_stack_over_firmware_loop']:.2f}x** | **{s['firmware_loop_over_controller']:.2f}x** | "
                   f"{s['full_stack_over_controller']:.2f}x | {s['harness_over_full_stack']:.2f}x | "
                   f"{s['cycles_per_s']:.0f} |")
    out += _medians(doc)
    out += ["", "Where a full-stack cycle's time goes (one more run, a timer around each part; us per cycle):", "",
            "| T (s) | " + " | ".join(doc["full_stack"][0]["parts_us"]) + " |",
            "|---|" + "---|" * len(doc["full_stack"][0]["parts_us"])]
    for s in doc["full_stack"]:
        out.append(f"| {s['period_s']} | " + " | ".join(f"{v:.1f}" for v in s["parts_us"].values()) + " |")
    for key, what in (("full_stack_over_firmware_loop", "full stack at most {:g}x the firmware loop alone"),
                      ("firmware_loop_over_controller", "firmware loop at most {:g}x the controller alone")):
        limit = tgt[key]
        ok = all(s[key] <= limit for s in doc["full_stack"])
        ratios = ", ".join(f"{s[key]:.2f}x at T = {s['period_s']} s (paired {s['paired'][key]:.2f}x)"
                           for s in doc["full_stack"])
        out += ["", f"Target: {what.format(limit)} with the exact plant per cycle, at every period "
                f"(best of the rounds): {_met(ok)} ({ratios})."]
    best = max(doc["full_stack"], key=lambda s: s["cycles_per_s"])
    cps = tgt["full_stack_cycles_per_s"]
    ok = best["cycles_per_s"] >= cps
    out += ["", f"Target: at least {cps:.0f} cycles/s on one core: {_met(ok)} (best {best['cycles_per_s']:.0f} "
            f"cycles/s at T = {best['period_s']} s" + ("" if ok else f", {cps / best['cycles_per_s']:.1f}x short")
            + ").", ""]
    return out


def _medians(doc: dict[str, Any]) -> list[str]:
    """Each loop's median over the rounds and the paired ratios (one round's two loops side by side)."""
    out = ["", "The same rounds on a loaded machine: each loop's median over the rounds (us per cycle), and the "
           "paired ratios (the median over the rounds of one round's ratio, its two loops run one after the "
           "other):", "",
           "| T (s) | controller | firmware loop | full stack | harness | full stack / firmware loop (paired) "
           "| firmware loop / controller (paired) |", "|---|---|---|---|---|---|---|"]
    for s in doc["full_stack"]:
        m, p = s["median_us"], s["paired"]
        out.append(f"| {s['period_s']} | {m['controller']:.1f} | {m['loop']:.1f} | {m['stack']:.1f} | "
                   f"{m['harness']:.1f} | {p['full_stack_over_firmware_loop']:.2f}x | "
                   f"{p['firmware_loop_over_controller']:.2f}x |")
    return out


def _buses(doc: dict[str, Any]) -> list[str]:
    out = ["## The in-process bus, per frame (best of the runs)", "",
           "`send` on one handle and `recv(timeout=0)` on another, and a `recv` that finds nothing (each "
           "drain ends with one). Lockstep runs use the `LockstepBus` (a `can.BusABC`: the same delivery as "
           "`virtual`, a copy per receiver, without `deepcopy`, queue locks and wall-clock stamps); wall-time "
           "runs and users' buses are python-can's own.", "",
           "| bus | send + recv (us) | empty recv (us) |", "|---|---|---|"]
    for b in doc["bus_per_frame"]:
        out.append(f"| {b['bus']} | {b['send_recv_us']:.2f} | {b['recv_empty_us']:.2f} |")
    return [*out, ""]


def _integration(doc: dict[str, Any]) -> list[str]:
    out = ["## The emulator's integration", "",
           "One lockstep run of the whole harness per integration (`[emulator] integration`, `substep_s`); "
           "the true position of every trace row against the run with 0.1 ms sub-steps, and the "
           "emulator's own time per cycle (`EmulatorNode.advance`, from a full-stack run).", "",
           "| T (s) | integration | max position difference to 0.1 ms (m) | final (m) | emulator (us / cycle) |",
           "|---|---|---|---|---|"]
    for block in doc["emulator_integration"]:
        for r in block["rows"]:
            out.append(f"| {block['period_s']} | {r['integration']} | {r['max_position_difference_m']:.2e} | "
                       f"{r['final_position_difference_m']:.2e} | {r['emulator_us_per_cycle']:.1f} |")
    out.append("")
    for block in doc["emulator_integration"]:
        out.append(f"- T = {block['period_s']} s: exact against 1 ms sub-steps, max position difference "
                   f"{block['exact_vs_substeps_1ms_max_m']:.2e} m.")
    rows = doc["physics_per_interval"]
    lengths = sorted({r["interval_s"] for r in rows})
    out += ["", "The physics alone, per interval between two events (a new setpoint pair, then both wheels and "
            "the robot moved to the next event; us):", "",
            "| integration | " + " | ".join(f"{1000 * x:g} ms" for x in lengths) + " |",
            "|---|" + "---|" * len(lengths)]
    for integration in dict.fromkeys(r["integration"] for r in rows):
        by = {r["interval_s"]: r["us_per_interval"] for r in rows if r["integration"] == integration}
        out.append(f"| {integration} | " + " | ".join(f"{by[x]:.1f}" for x in lengths) + " |")
    return [*out, ""]


def _profiles(doc: dict[str, Any]) -> list[str]:
    out = ["## Where the time goes (cProfile of the full stack, own time; cProfile's cost per call "
           "inflates small functions: a map, not a measurement)", "",
           "| component | " + " | ".join(f"T = {p['period_s']} s" for p in doc["profiles"]) + " |",
           "|---|" + "---|" * len(doc["profiles"])]
    names = [g["component"] for g in doc["profiles"][0]["by_component"]]
    for i, name in enumerate(names):
        out.append(f"| {name} | " + " | ".join(f"{100 * p['by_component'][i]['own_share']:.1f} %"
                                              for p in doc["profiles"]) + " |")
    first = doc["profiles"][0]
    out += ["", f"### The functions with the most own time (T = {first['period_s']} s)", "",
            "| function | calls | own (s) | share |", "|---|---|---|---|"]
    for r in first["top"]:
        out.append(f"| `{r['function']}` | {r['calls']} | {r['own_s']:.3f} | {100 * r['own_share']:.1f} % |")
    return [*out, ""]


def markdown(doc: dict[str, Any]) -> str:
    """``speed.md``: the tables and the targets."""
    m = doc["meta"]
    out = ["# Speed benchmark", "",
           f"`{m['command']}` ({m['wall_time_s']:.0f} s wall, Python {m['python']}, {m['machine']}; "
           "one process, one core; timings depend on the machine and its load, ratios measured in one run "
           "carry over).", ""]
    out += _compute(doc)
    if "estimator_compute" in doc:
        out += estimator_markdown(doc["estimator_compute"])
    out += _stack(doc)
    out += family_markdown(doc.get("drive_families", []))
    out += _buses(doc)
    out += _integration(doc)
    out += floor_markdown(doc.get("floor", []), doc["meta"]["targets"]["full_stack_over_firmware_loop"])
    out += ["## Peak memory (full stack, T = 0.01 s)", "",
            f"- tracemalloc peak: {doc['memory']['tracemalloc_peak_bytes'] / 1e6:.2f} MB "
            f"(allocated by Python during the run)",
            f"- peak RSS of the bench process: {doc['memory']['max_rss_bytes'] / 1e6:.1f} MB", ""]
    out += _profiles(doc)
    return "\n".join(out)
