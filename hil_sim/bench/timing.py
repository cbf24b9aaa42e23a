"""``difftrack bench timing``: the wall-clock loop at 10 ms and 1 ms against cyclictest.

For each period, three interleaved repetitions (``--runs``) of:

1. the loop as ``difftrack run --clock wall --bus udp:PORT`` runs it (the
   harness, the firmware loop, the drive client) for ``--cycles`` cycles,
   the emulator in its own process on the udp bus; from its report the
   wake-up lateness, overruns and compute time, and from its two CAN logs
   the real sample-to-actuation delay (:mod:`hil_sim.bench.latency_probe`);
2. Debian's ``cyclictest`` (rt-tests) for as many cycles at the same period
   under the same policy: ``-p PRIO`` when the loop runs SCHED_FIFO,
   ``--laptop`` unless the loop holds ``/dev/cpu_dma_latency`` (cyclictest
   holds it at 0 by default), ``-a CPU`` when the loop is pinned, ``-m``.

Targets (issue 5), judged on the medians of the runs: at T = 10 ms the
loop's p99 lateness at most 2x cyclictest's and overruns at most 0.05 % of
cycles; at T = 1 ms overruns at most 0.5 %. Results: ``timing.json`` and
``timing.md`` in ``--out``. Without cyclictest (rt-tests) the loop's figures
are reported alone; ``--install`` installs it with apt-get.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from fractions import Fraction
from pathlib import Path
from typing import Any

BENCH_LOOP: tuple[str, ...] = (
    "loop.sched_fifo_priority=80",
    "loop.cpu_dma_latency_us=0",
    "loop.spin_s=0.0002",
    "loop.mlockall=true",
    "loop.gc_freeze=true",
    "loop.timer_slack_ns=1",
)
"""The [loop] options of a full run (we are root here); ``--set loop.KEY=...`` overrides them."""

BENCH_BASE: tuple[str, ...] = ("failsafe.max_consecutive_overruns=none",)
"""Every run: overruns are what the bench counts, so they must not end a run (by failing the
arming, for instance); every other failsafe stays as configured."""

PERIODS_S = (0.01, 0.001)
DEFAULT_PORT = 43170
HIST_US = 20_000  # cyclictest histogram: 1 us buckets up to 20 ms
TARGETS: dict[float, tuple[tuple[str, str, float], ...]] = {
    # period -> (name, figure, limit)
    0.01: (("p99 lateness <= 2x cyclictest p99", "ratio_p99", 2.0),
           ("overruns <= 0.05 % of cycles", "overrun_pct", 0.05)),
    0.001: (("overruns <= 0.5 % of cycles", "overrun_pct", 0.5),),
}
LOOP_KEYS = ("cycles", "overruns", "skipped_slots", "lateness_p50_s", "lateness_p99_s",
             "lateness_p999_s", "lateness_max_s", "compute_p50_s", "compute_p99_s",
             "sensor_age_p99_s", "command_interval_p50_s", "command_interval_p99_abs_error_s",
             "watchdog_trips")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's own options (``--out``, ``--quick``, ``--no-progress`` exist already)."""
    parser.add_argument("--cycles", type=int, default=None, help="cycles per run (default 10000; quick 300)")
    parser.add_argument("--runs", type=int, default=None, help="interleaved runs per period (default 3; quick 1)")
    parser.add_argument("--periods", default=None, metavar="S[,S]",
                        help="periods in s (default 0.01,0.001)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"udp port (default {DEFAULT_PORT})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="configuration override (repeatable); runs start from "
                             + ", ".join(BENCH_BASE) + " and full runs from " + ", ".join(BENCH_LOOP))
    parser.add_argument("--no-cyclictest", action="store_true", help="skip cyclictest")
    parser.add_argument("--install", action="store_true",
                        help="apt-get install rt-tests (cyclictest) when it is missing (needs root)")
    parser.add_argument("--keep-runs", type=Path, default=None, metavar="DIR",
                        help="keep each loop run's directory under DIR (default: a temporary one)")


# -- cyclictest ----------------------------------------------------------------------------


def ensure_cyclictest(install: bool) -> tuple[str | None, str]:
    """The cyclictest path (installing rt-tests with apt-get if asked), and what happened."""
    found = shutil.which("cyclictest")
    if found:
        return found, f"{found} ({cyclictest_version(found)})"
    if not install:
        return None, ("cyclictest not installed: install rt-tests (sudo apt-get install rt-tests), "
                      "or run with --install")
    apt = shutil.which("apt-get")
    if apt is None:
        return None, "cyclictest not installed and no apt-get to install rt-tests"
    tried: list[str] = []
    for cmds in ([[apt, "install", "-y", "rt-tests"]],
                 [[apt, "update"], [apt, "install", "-y", "rt-tests"]]):
        ok = True
        for cmd in cmds:
            proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                                  env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"}, check=False)
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
                tried.append(f"{' '.join(cmd[1:])}: exit {proc.returncode} {tail[0]}")
                ok = False
                break
        found = shutil.which("cyclictest")
        if ok and found:
            return found, f"{found} ({cyclictest_version(found)}), installed now with apt-get (rt-tests)"
    return None, "could not install rt-tests: " + "; ".join(tried)


def cyclictest_version(exe: str) -> str:
    """The version line cyclictest prints (``cyclictest V 2.40``), or ``unknown version``."""
    try:
        proc = subprocess.run([exe, "--help"], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=10.0, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown version"
    for line in (proc.stdout + proc.stderr).splitlines():
        if line.startswith("cyclictest V"):
            return line.strip()
    return "unknown version"


def cyclictest_command(exe: str, loop: Any, period_s: float, cycles: int) -> tuple[list[str], str]:
    """cyclictest's arguments under the loop's policy, and the policy in words."""
    cmd = [exe, "-t1", "-q", "-i", str(round(period_s * 1e6)), "-l", str(cycles), "-h", str(HIST_US)]
    words = []
    if loop.mlockall:
        cmd.append("-m")
    if loop.sched_fifo_priority is not None:
        cmd += ["-p", str(loop.sched_fifo_priority)]
        words.append(f"SCHED_FIFO {loop.sched_fifo_priority}")
    else:
        words.append("SCHED_OTHER")
    if loop.cpu_dma_latency_us is None:
        cmd.append("--laptop")
        words.append("no PM QoS (--laptop)")
    else:
        words.append("PM QoS /dev/cpu_dma_latency = 0")
    if loop.cpu_affinity is not None:
        cmd += ["-a", ",".join(str(c) for c in loop.cpu_affinity)]
        words.append(f"CPUs {list(loop.cpu_affinity)}")
    words.append("mlockall" if loop.mlockall else "no mlockall")
    return cmd, ", ".join(words)


_HIST_LINE = re.compile(r"^(\d+)\s+(\d+)\s*$")
_SUMMARY = re.compile(r"^#\s*(Total|Min Latencies|Avg Latencies|Max Latencies|Histogram Overflows):\s*(\d+)")


def parse_cyclictest(text: str) -> dict[str, float | int | None]:
    """Figures of one thread's ``-q -h N`` output, in s (nearest-rank percentiles from the
    1 us histogram; a percentile beyond the histogram is the maximum, flagged).

    Raises
    ------
    ValueError
        The output has no histogram total.
    """
    buckets: list[tuple[int, int]] = []
    summary: dict[str, int] = {}
    for line in text.splitlines():
        m = _HIST_LINE.match(line)
        if m:
            buckets.append((int(m[1]), int(m[2])))
            continue
        s = _SUMMARY.match(line)
        if s:
            summary[s[1]] = int(s[2])
    if "Total" not in summary:
        raise ValueError("no '# Total:' line in cyclictest output")
    n = summary["Total"]
    max_us = summary.get("Max Latencies")

    def pct(p: float) -> tuple[float | None, bool]:
        if n == 0:
            return None, False
        rank = max(1, math.ceil(Fraction(str(p)) * n / 100))  # exact: no float rounding of p * n
        seen = 0
        for value, count in buckets:
            seen += count
            if seen >= rank:
                return value * 1e-6, False
        return (None if max_us is None else max_us * 1e-6), True

    p50, _ = pct(50.0)
    p99, over99 = pct(99.0)
    p999, _ = pct(99.9)
    return {"cycles": n, "min_s": _us(summary.get("Min Latencies")), "avg_s": _us(summary.get("Avg Latencies")),
            "p50_s": p50, "p99_s": p99, "p999_s": p999, "max_s": _us(max_us),
            "overflows": summary.get("Histogram Overflows", 0), "p99_beyond_histogram": over99}


def _us(v: int | None) -> float | None:
    return None if v is None else v * 1e-6


def run_cyclictest(exe: str, loop: Any, period_s: float, cycles: int) -> dict[str, Any]:
    """One cyclictest run; its figures, command and policy (``error`` when it failed)."""
    cmd, policy = cyclictest_command(exe, loop, period_s, cycles)
    out: dict[str, Any] = {"command": " ".join(["cyclictest", *cmd[1:]]), "policy": policy}
    timeout = 60.0 + 3.0 * cycles * period_s
    try:
        proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    if proc.returncode != 0:
        out["error"] = f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}"
        return out
    try:
        out.update(parse_cyclictest(proc.stdout))
    except ValueError as exc:
        out["error"] = str(exc)
    return out


# -- the loop ------------------------------------------------------------------------------


def loop_config(overrides: list[str], period_s: float, cycles: int) -> Any:
    """The run configuration of one loop run: the period, a reference outlasting the run."""
    from hil_sim.config import load_config

    return load_config(None, [*overrides, f"controller.period_s={period_s!r}",
                              f"scenario.duration_s={cycles * period_s + 5.0!r}"])


def run_loop(config: Any, cycles: int, port: int, run_dir: Path) -> dict[str, Any]:
    """One wall-clock loop run against the emulator in its own process; its figures."""
    from hil_sim.bench.latency_probe import measure_run
    from hil_sim.errors import SimError
    from hil_sim.harness import RunOptions, run

    period = config.controller.period_s
    options = RunOptions(plant="realistic", clock="wall", bus=f"udp:{port}", out_dir=run_dir,
                         progress=False, plot=False, max_duration_s=(cycles - 0.5) * period)
    try:
        result = run(config, options)
    except SimError as exc:
        return {"error": str(exc)}
    t = result.report["timing"]
    out: dict[str, Any] = {k: t.get(k) for k in LOOP_KEYS}
    out["overrun_pct"] = 100.0 * t["overruns"] / t["cycles"] if t["cycles"] else None
    out["options"] = t.get("options", {})
    out["delay"] = measure_run(run_dir, config.drives.node_ids, config.emulator.substep_s)
    out["emulator_exit_code"] = result.report.get("emulator_exit_code")
    # Why a run ended before its cycles (a disarm, an estop): the supervisor's transitions.
    out["events"] = [f"{e['time_s']:.3f} s {e['from']} -> {e['to']}: {e['reason']}"
                     for e in result.report.get("events", [])[:20]]
    return out


# -- summary ---------------------------------------------------------------------------------


def _median(values: list[Any]) -> float | None:
    vals = [float(v) for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return statistics.median(vals) if vals else None


def summarise(period_s: float, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over the runs, the p99 ratio to cyclictest, and the issue's targets."""
    loops = [r["loop"] for r in runs if "error" not in r["loop"]]
    cts = [r["cyclictest"] for r in runs if r.get("cyclictest") and "error" not in r["cyclictest"]]
    med: dict[str, Any] = {k: _median([lp.get(k) for lp in loops])
                           for k in ("lateness_p50_s", "lateness_p99_s", "lateness_p999_s", "lateness_max_s",
                                     "overrun_pct", "compute_p50_s", "compute_p99_s", "sensor_age_p99_s")}
    for k in ("sensor_leg_p50_s", "actuation_leg_p50_s", "total_p50_s", "total_p99_s"):
        med[f"delay_{k}"] = _median([lp["delay"].get(k) for lp in loops])
    med["cyclictest_p99_s"] = _median([c.get("p99_s") for c in cts])
    med["cyclictest_max_s"] = _median([c.get("max_s") for c in cts])
    lp99, cp99 = med["lateness_p99_s"], med["cyclictest_p99_s"]
    med["ratio_p99"] = lp99 / cp99 if lp99 is not None and cp99 else None
    med["ratio_p99_per_run"] = [r.get("ratio_p99") for r in runs]
    targets = []
    for name, key, limit in TARGETS.get(period_s, ()):
        value = med.get(key)
        targets.append({"target": name, "figure": key, "limit": limit, "value": value,
                        "met": None if value is None else value <= limit})
    return {"median": med, "targets": targets}


def _fmt_us(v: Any) -> str:
    return "–" if v is None else f"{1e6 * v:.0f}"


def _fmt(v: Any, spec: str) -> str:
    return "–" if v is None else format(v, spec)


def markdown(result: dict[str, Any]) -> str:
    """``timing.md``: the figures, the ratios and the targets."""
    lines = ["# difftrack bench timing", "",
             f"Run {result['date']} on {result['machine']['summary']}: `{result['command']}`.", "",
             f"Loop: `difftrack run --clock wall --bus {result['bus']}` (the harness, the firmware loop "
             "and the drive client; the emulator in its own process), "
             f"{result['cycles']} cycles per run, {result['runs']} interleaved runs per period. "
             f"[loop] options: {result['loop_options_words']}.", "",
             f"cyclictest: {result['cyclictest']['detail']}.", ""]
    for per in result["periods"]:
        t_ms = 1e3 * per["period_s"]
        lines += [f"## T = {t_ms:g} ms", "",
                  "| run | lateness p50 / p99 / p99.9 / max (µs) | overruns (% of cycles) | compute p50 / p99 (µs) "
                  "| cyclictest p99 / max (µs) | p99 ratio "
                  "| delay: sensor leg p50, actuation leg p50, total p50 / p99 (µs) |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for i, r in enumerate(per["runs"], 1):
            lp, ct = r["loop"], r.get("cyclictest") or {}
            if "error" in lp:
                lines.append(f"| {i} | loop failed: {lp['error']} | | | | | |")
                continue
            d = lp["delay"]
            lines.append(
                f"| {i} | {_fmt_us(lp['lateness_p50_s'])} / {_fmt_us(lp['lateness_p99_s'])} / "
                f"{_fmt_us(lp['lateness_p999_s'])} / {_fmt_us(lp['lateness_max_s'])} | "
                f"{lp['overruns']} ({_fmt(lp['overrun_pct'], '.3f')}) | "
                f"{_fmt_us(lp['compute_p50_s'])} / {_fmt_us(lp['compute_p99_s'])} | "
                f"{_fmt_us(ct.get('p99_s'))} / {_fmt_us(ct.get('max_s'))} | {_fmt(r.get('ratio_p99'), '.2g')} | "
                f"{_fmt_us(d['sensor_leg_p50_s'])}, {_fmt_us(d['actuation_leg_p50_s'])}, "
                f"{_fmt_us(d['total_p50_s'])} / {_fmt_us(d['total_p99_s'])} |")
        m = per["median"]
        lines += [f"| **median** | {_fmt_us(m['lateness_p50_s'])} / **{_fmt_us(m['lateness_p99_s'])}** / "
                  f"{_fmt_us(m['lateness_p999_s'])} / {_fmt_us(m['lateness_max_s'])} | "
                  f"**{_fmt(m['overrun_pct'], '.3f')}** | "
                  f"{_fmt_us(m['compute_p50_s'])} / {_fmt_us(m['compute_p99_s'])} | "
                  f"**{_fmt_us(m['cyclictest_p99_s'])}** / {_fmt_us(m['cyclictest_max_s'])} | "
                  f"**{_fmt(m['ratio_p99'], '.2g')}** | "
                  f"{_fmt_us(m['delay_sensor_leg_p50_s'])}, {_fmt_us(m['delay_actuation_leg_p50_s'])}, "
                  f"{_fmt_us(m['delay_total_p50_s'])} / {_fmt_us(m['delay_total_p99_s'])} |", ""]
        if per["runs"] and per["runs"][0].get("cyclictest"):
            lines += [f"cyclictest policy: {per['runs'][0]['cyclictest'].get('policy')}; "
                      f"`{per['runs'][0]['cyclictest'].get('command')}`.", ""]
        for tg in per["targets"]:
            verdict = {True: "**met**", False: "**missed**", None: "not judged (no figure)"}[tg["met"]]
            lines.append(f"- target {tg['target']}: {_fmt(tg['value'], '.3f')} against {tg['limit']:g}: {verdict}")
        lines.append("")
    lines += ["The p99 ratio of a median row is the median loop p99 over the median cyclictest p99. "
              "Lateness is wake-up time minus the deadline on CLOCK_MONOTONIC, as cyclictest measures it; "
              "p99.9 and max belong to the hypervisor (cyclictest shows them too).", "",
              "Delay: from the encoder sample to the emulated drive applying the setpoint computed from it, "
              "matched across the emulator's and the firmware's CAN logs (hil_sim/bench/latency_probe.py). "
              f"Resolution: the emulator's sub-step ({1e3 * result.get('emulator_substep_s', 0.001):g} ms). "
              "The total is exact in the emulator's own time; the split at the cycle's start is not: the "
              "emulated drive applies a setpoint from the sub-step boundary before it arrived, so the "
              "actuation leg reads up to one sub-step short (it can be negative) and the sensor leg as "
              "much long. The sensor leg is the phase of the loop's grid against the drives' 10 ms "
              "encoder stream: fixed within a run, anywhere in 0-10 ms between runs.", ""]
    return "\n".join(lines)


def _machine() -> dict[str, Any]:
    info: dict[str, Any] = {"kernel": platform.release(), "cpus": os.cpu_count(), "python": platform.python_version()}
    try:
        flags = Path("/proc/cpuinfo").read_text(encoding="utf-8")
        info["hypervisor"] = " hypervisor" in flags
        model = re.search(r"model name\s*:\s*(.*)", flags)
        info["cpu"] = model[1].strip() if model else None
    except OSError:
        pass
    try:
        info["loadavg_at_start"] = Path("/proc/loadavg").read_text(encoding="utf-8").split()[:3]
    except OSError:
        pass
    vm = " (VM)" if info.get("hypervisor") else ""
    info["summary"] = f"{info.get('cpus')} CPUs{vm}, Linux {info['kernel']}, CPython {info['python']}"
    return info


def _options_words(loop: Any) -> str:
    words = [f"spin_s = {loop.spin_s}", f"sched_fifo_priority = {loop.sched_fifo_priority}",
             f"cpu_dma_latency_us = {loop.cpu_dma_latency_us}", f"cpu_affinity = {loop.cpu_affinity}",
             f"mlockall = {loop.mlockall}", f"gc_freeze = {loop.gc_freeze}",
             f"timer_slack_ns = {loop.timer_slack_ns}"]
    return ", ".join(words)


def _say(text: str) -> None:
    print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the bench; 0 when every run completed (targets are reported, not enforced)."""
    from firmware_model.errors import ParameterError

    quick = bool(args.quick)
    cycles = args.cycles if args.cycles is not None else (300 if quick else 10_000)
    runs = args.runs if args.runs is not None else (1 if quick else 3)
    periods = (PERIODS_S if args.periods is None
               else tuple(float(p) for p in str(args.periods).split(",") if p.strip()))
    if cycles < 10 or runs < 1 or not periods:
        print("difftrack bench timing: need --cycles >= 10, --runs >= 1 and a period", file=sys.stderr)
        return 2
    overrides = [*BENCH_BASE, *(() if quick else BENCH_LOOP), *args.overrides]
    try:
        configs = {p: loop_config(overrides, p, cycles) for p in periods}
    except ParameterError as exc:
        for key, msg in exc.violations:
            print(f"difftrack bench timing: {key}: {msg}", file=sys.stderr)
        return 2
    loop_opts = next(iter(configs.values())).loop
    if args.no_cyclictest:
        exe, detail = None, "skipped (--no-cyclictest)"
    else:
        exe, detail = ensure_cyclictest(install=bool(args.install))
    _say(f"difftrack bench timing: {cycles} cycles x {runs} runs at T = "
         f"{', '.join(f'{1e3 * p:g} ms' for p in periods)}; cyclictest: {detail}")
    argv = " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith(("difftrack", "cli.py")) else ""
    result: dict[str, Any] = {
        "bench": "timing", "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": f"difftrack {argv}".strip() if argv else "difftrack bench timing",
        "machine": _machine(), "quick": quick, "cycles": cycles, "runs": runs, "bus": f"udp:{args.port}",
        "overrides": overrides, "loop_options_words": _options_words(loop_opts),
        "emulator_substep_s": next(iter(configs.values())).emulator.substep_s,
        "cyclictest": {"available": exe is not None, "detail": detail}, "periods": [],
    }
    per_runs: dict[float, list[dict[str, Any]]] = {p: [] for p in periods}
    failed = False
    with tempfile.TemporaryDirectory(prefix="difftrack-bench-timing-") as tmp:
        base = Path(args.keep_runs) if args.keep_runs is not None else Path(tmp)
        for rep in range(runs):  # interleaved: loop, cyclictest, next period, ...
            for p in periods:
                run_dir = base / f"T{1e3 * p:g}ms-run{rep + 1}"
                loop = run_loop(configs[p], cycles, args.port, run_dir)
                entry: dict[str, Any] = {"loop": loop, "cyclictest": None, "ratio_p99": None}
                if "error" in loop:
                    failed = True
                    _say(f"  T = {1e3 * p:g} ms run {rep + 1}: loop failed: {loop['error']}")
                else:
                    _say(f"  T = {1e3 * p:g} ms run {rep + 1}: loop lateness p99 {_fmt_us(loop['lateness_p99_s'])} us, "
                         f"overruns {loop['overruns']}/{loop['cycles']}, delay total p50 "
                         f"{_fmt_us(loop['delay']['total_p50_s'])} us")
                if exe is not None:
                    ct = run_cyclictest(exe, configs[p].loop, p, cycles)
                    entry["cyclictest"] = ct
                    if "error" in ct:
                        _say(f"  T = {1e3 * p:g} ms run {rep + 1}: cyclictest failed: {ct['error']}")
                    else:
                        lp99 = loop.get("lateness_p99_s")
                        if lp99 is not None and ct.get("p99_s"):
                            entry["ratio_p99"] = lp99 / ct["p99_s"]
                        _say(f"  T = {1e3 * p:g} ms run {rep + 1}: cyclictest p99 {_fmt_us(ct.get('p99_s'))} us "
                             f"({ct['policy']}); ratio {_fmt(entry['ratio_p99'], '.2g')}")
                per_runs[p].append(entry)
    for p in periods:
        result["periods"].append({"period_s": p, "runs": per_runs[p], **summarise(p, per_runs[p])})
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "timing.json").write_text(json.dumps(result, indent=1, default=str) + "\n", encoding="utf-8")
    md = markdown(result)
    (out_dir / "timing.md").write_text(md, encoding="utf-8")
    for per in result["periods"]:
        m = per["median"]
        _say(f"T = {1e3 * per['period_s']:g} ms (median of {len(per['runs'])}): lateness p99 "
             f"{_fmt_us(m['lateness_p99_s'])} us, overruns {_fmt(m['overrun_pct'], '.3f')} %, cyclictest p99 "
             f"{_fmt_us(m['cyclictest_p99_s'])} us, ratio {_fmt(m['ratio_p99'], '.2g')}, "
             f"sample-to-actuation p50 {_fmt_us(m['delay_total_p50_s'])} us")
        for tg in per["targets"]:
            _say(f"  target {tg['target']}: {_fmt(tg['value'], '.3f')} (limit {tg['limit']:g}): "
                 f"{ {True: 'met', False: 'MISSED', None: 'not judged'}[tg['met']] }")
    _say(f"written: {out_dir / 'timing.json'}, {out_dir / 'timing.md'}")
    return 1 if failed else 0
