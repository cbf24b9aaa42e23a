"""``difftrack bench timing --recording``: the wall-clock loop with and without ``run.mcap`` and the live view.

The loop of :mod:`hil_sim.bench.timing_loop` (``difftrack run --clock wall
--bus udp:PORT``, the emulator in its own process), in the default sampling
(``lock``), three ways interleaved in each repetition: no recording,
``run.mcap``, ``run.mcap`` and the live view (the SDK's server on 127.0.0.1
at a port the system picks, no client). From each run's report: the
cycle's compute at the median and p99, the wake-up lateness p99, the
overruns, and the records the recorder dropped. The figures of a period are
the medians over its repetitions; the target is the compute at the median
within :data:`~hil_sim.bench.speed_recording.TARGET_COMPUTE_CHANGE_PCT` %
of no recording.
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

from hil_sim.bench.speed_recording import TARGET_COMPUTE_CHANGE_PCT, VARIANTS
from hil_sim.bench.timing_loop import inherited_fifo

KEYS = ("compute_p50_s", "compute_p99_s", "lateness_p99_s", "overruns", "cycles")


def _run_once(config: Any, cycles: int, port: int, run_dir: Path, variant: str,
              emulator_fifo: int | None) -> dict[str, Any]:
    from hil_sim.errors import SimError
    from hil_sim.harness import RunOptions, run

    period = config.controller.period_s
    options = RunOptions(plant="realistic", clock="wall", bus=f"udp:{port}", out_dir=run_dir, progress=False,
                         plot=False, max_duration_s=(cycles - 0.5) * period, recording=VARIANTS[variant])
    with inherited_fifo(emulator_fifo):
        try:
            report = run(config, options).report
        except SimError as exc:
            return {"error": str(exc)}
    timing: dict[str, Any] = dict(report["timing"])
    out: dict[str, Any] = {k: timing.get(k) for k in KEYS}
    recording = report.get("recording")
    out["dropped"] = recording["dropped"] if recording else None
    return out


def _median(runs: list[dict[str, Any]], key: str) -> float | None:
    values = [r[key] for r in runs if r.get(key) is not None]
    return statistics.median(values) if values else None


def recording_runs(configs: dict[float, Any], cycles: int, runs: int, port: int, base: Path,
                   emulator_fifo: int | None, say: Any = print) -> list[dict[str, Any]]:
    """Per period (``configs``: period -> the ``lock`` mode's configuration), the three ways' figures."""
    out = []
    for p, config in configs.items():
        per: dict[str, list[dict[str, Any]]] = {name: [] for name in VARIANTS}
        for rep in range(runs):
            for name in VARIANTS:
                result = _run_once(config, cycles, port, base / f"rec-T{1e3 * p:g}ms-{name}-run{rep + 1}", name,
                                   emulator_fifo)
                per[name].append(result)
                say(f"  T = {1e3 * p:g} ms run {rep + 1} recording {name}: compute p50 "
                    f"{1e6 * (result.get('compute_p50_s') or float('nan')):.0f} us")
        medians = {name: {k: _median(rs, k) for k in (*KEYS, "dropped")} for name, rs in per.items()}
        off = medians["off"]["compute_p50_s"]
        for m in medians.values():
            m["compute_change_pct"] = (100.0 * (m["compute_p50_s"] / off - 1.0)
                                       if off and m["compute_p50_s"] is not None else None)
        changes = [c for n in VARIANTS if n != "off" and (c := medians[n]["compute_change_pct"]) is not None]
        out.append({"period_s": p, "runs": per, "median": medians,
                    "target_compute_change_pct": TARGET_COMPUTE_CHANGE_PCT,
                    "met": max(changes) <= TARGET_COMPUTE_CHANGE_PCT if len(changes) == len(VARIANTS) - 1 else None})
    return out


def recording_markdown(rows: list[dict[str, Any]] | None) -> str:
    """The section of ``timing.md`` (empty without ``--recording``)."""
    if not rows:
        return ""

    def us(v: float | None) -> str:
        return "–" if v is None else f"{1e6 * v:.0f} us"

    lines = ["", "## Recording (run.mcap, live view): the wall-clock loop", "",
             "Medians over the repetitions, the three ways interleaved; target: the compute at the median within "
             f"{TARGET_COMPUTE_CHANGE_PCT:g} % of no recording.", "",
             "| T | recording | compute p50 | change | compute p99 | lateness p99 | overruns | dropped |",
             "|---|---|---|---|---|---|---|---|"]
    for per in rows:
        for name, m in per["median"].items():
            change = "–" if m["compute_change_pct"] is None else f"{m['compute_change_pct']:+.1f} %"
            lines.append(f"| {1e3 * per['period_s']:g} ms | {name} | {us(m['compute_p50_s'])} | {change} | "
                         f"{us(m['compute_p99_s'])} | {us(m['lateness_p99_s'])} | {m['overruns']} | {m['dropped']} |")
    return "\n".join(lines) + "\n"
