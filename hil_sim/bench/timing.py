"""``difftrack bench timing``: the wall-clock loop at 10 ms and 1 ms, two samplings, against cyclictest.

For each period, three interleaved repetitions (``--runs``) of:

1. the loop as ``difftrack run --clock wall --bus udp:PORT`` runs it (the
   harness, the firmware loop, the drive client) for ``--cycles`` cycles,
   the emulator in its own process on the udp bus, once per sampling mode
   (:data:`MODES`): ``grid``, the grid keeping the phase it started with
   (``loop.sample_sync = "none"``), and ``lock``, the grid phase-locked to the
   drives' encoder stream (``"encoder_stream"``, the default). From each
   run's report: wake-up lateness, overruns, late cycles, compute time, the
   sensor age at compute, the sample-to-actuation delay (both CAN logs,
   :mod:`hil_sim.latency_probe`) and the bus load
   (:mod:`hil_sim.bench.timing_loop`);
2. Debian's ``cyclictest`` (rt-tests) for as many cycles at the same period
   under the same policy: ``-p PRIO`` when the loop runs SCHED_FIFO,
   ``--laptop`` unless the loop holds ``/dev/cpu_dma_latency`` (cyclictest
   holds it at 0 by default), ``-a CPU`` when the loop is pinned, ``-m``
   (:mod:`hil_sim.bench.timing_cyclictest`).

At 1 ms the emulator streams encoder estimates every 1 ms (and the loop is
told so); at 10 ms every 10 ms, the ODrive's default. In full runs the
emulator process runs SCHED_FIFO (``--emulator-fifo``, 70, below the
loop's 80), inherited from the bench: its stream then keeps time as the
drives' hardware does instead of queueing behind whatever else the machine
runs. Both modes get the same.

Targets, judged on the medians of the ``lock`` runs (the ``grid`` runs'
medians beside them): at T = 10 ms the loop's p99 lateness at most 2x
cyclictest's, overruns at most 0.05 % of cycles; at both periods the sensor
age at compute p99 at most 1 ms, the sample-to-actuation delay p50 at most
1 ms and p99 at most 2 ms; at T = 1 ms overruns at most 0.5 %
(:mod:`hil_sim.bench.timing_summary`). Results:
``timing.json`` and ``timing.md`` (:mod:`hil_sim.bench.timing_report`) in
``--out``. Without cyclictest (rt-tests) the loop's figures are reported
alone; ``--install`` installs it with apt-get.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil_sim.bench.machine import command_line, machine_info
from hil_sim.bench.timing_cyclictest import ensure_cyclictest, run_cyclictest
from hil_sim.bench.timing_loop import PERIOD_OVERRIDES, loop_config, run_loop
from hil_sim.bench.timing_summary import summarise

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

QUICK_BASE: tuple[str, ...] = ("failsafe.heartbeat_timeout_s=2.0", "failsafe.encoder_timeout_s=2.0")
"""Quick runs (the test suite's, on a machine shared with other work): a stall of the emulator process
of half a second must not fail the arming of a 0.3 s run; full runs keep the configured staleness limits."""

MODES: dict[str, tuple[str, ...]] = {
    "grid": ("loop.sample_sync=none",),
    "lock": ("loop.sample_sync=encoder_stream",),
}
"""The samplings run side by side: the free grid (``sample_sync = "none"``) and the phase lock."""

PERIODS_S = (0.01, 0.001)
DEFAULT_PORT = 43170
EMULATOR_FIFO = 70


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
    parser.add_argument("--modes", default=None, metavar="M[,M]",
                        help=f"sampling modes side by side (default {','.join(MODES)})")
    parser.add_argument("--emulator-fifo", default=None, metavar="PRIO|none",
                        help=f"SCHED_FIFO priority of the emulator process (default {EMULATOR_FIFO}; quick: none)")
    parser.add_argument("--keep-runs", type=Path, default=None, metavar="DIR",
                        help="keep each loop run's directory under DIR (default: a temporary one)")
    parser.add_argument("--recording", action="store_true",
                        help="also run the lock mode without a recording, with run.mcap, and with run.mcap and the "
                             "live view, interleaved, and compare the cycle's compute (hil_sim.bench.timing_recording)")


def _fmt_us(v: Any) -> str:
    return "–" if v is None else f"{1e6 * v:.0f}"


def _fmt(v: Any, spec: str) -> str:
    return "–" if v is None else format(v, spec)


def _options_words(loop: Any) -> str:
    words = [f"spin_s = {loop.spin_s}", f"sched_fifo_priority = {loop.sched_fifo_priority}",
             f"cpu_dma_latency_us = {loop.cpu_dma_latency_us}", f"cpu_affinity = {loop.cpu_affinity}",
             f"mlockall = {loop.mlockall}", f"gc_freeze = {loop.gc_freeze}",
             f"timer_slack_ns = {loop.timer_slack_ns}"]
    return ", ".join(words)


def _say(text: str) -> None:
    print(text, flush=True)


def _parse_fifo(text: str | None, quick: bool) -> int | None:
    if text is None:
        return None if quick else EMULATOR_FIFO
    if text.strip().lower() == "none":
        return None
    prio = int(text)
    if not 1 <= prio <= 99:
        raise ValueError(f"--emulator-fifo must be 1..99 or none, got {text!r}")
    return prio


class _UsageError(Exception):
    """The bench's options cannot be run: the lines that say why."""

    def __init__(self, *lines: str) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines


@dataclass(frozen=True, slots=True)
class _Plan:
    """What the bench runs: cycles per run, repetitions, periods, modes, and a configuration per (period, mode)."""

    quick: bool
    cycles: int
    runs: int
    periods: tuple[float, ...]
    modes: tuple[str, ...]
    emulator_fifo: int | None
    overrides: list[str]
    configs: dict[tuple[float, str], Any]
    port: int

    @property
    def first(self) -> Any:
        """The configuration of the first (period, mode)."""
        return next(iter(self.configs.values()))


def _listed(text: str) -> tuple[str, ...]:
    """The items of a comma-separated option."""
    return tuple(item.strip() for item in text.split(",") if item.strip())


def _sizes(args: argparse.Namespace, quick: bool) -> tuple[int, int, tuple[float, ...], tuple[str, ...]]:
    """Cycles per run, repetitions, periods and modes, as asked or by default (a quick run's smaller)."""
    cycles = args.cycles if args.cycles is not None else (300 if quick else 10_000)
    runs = args.runs if args.runs is not None else (1 if quick else 3)
    periods = PERIODS_S if args.periods is None else tuple(float(p) for p in _listed(str(args.periods)))
    modes = tuple(MODES) if args.modes is None else _listed(str(args.modes))
    return cycles, runs, periods, modes


def _plan(args: argparse.Namespace) -> _Plan:
    """The plan of the command line's options.

    Raises
    ------
    _UsageError
        An option out of range, or a configuration override the configuration refuses.
    """
    from firmware_model.errors import ParameterError

    quick = bool(args.quick)
    cycles, runs, periods, modes = _sizes(args, quick)
    try:
        emulator_fifo = _parse_fifo(args.emulator_fifo, quick)
    except ValueError as exc:
        raise _UsageError(str(exc)) from exc
    if cycles < 10 or runs < 1 or not periods or not modes or any(m not in MODES for m in modes):
        raise _UsageError(f"need --cycles >= 10, --runs >= 1, a period and modes among {list(MODES)}")
    overrides = [*BENCH_BASE, *(QUICK_BASE if quick else BENCH_LOOP), *args.overrides]
    try:
        configs = {(p, m): loop_config([*MODES[m], *overrides], p, cycles) for p in periods for m in modes}
    except ParameterError as exc:
        raise _UsageError(*(f"{key}: {msg}" for key, msg in exc.violations)) from exc
    return _Plan(quick, cycles, runs, periods, modes, emulator_fifo, overrides, configs, args.port)


def _header(plan: _Plan, exe: str | None, detail: str) -> dict[str, Any]:
    """The result's description of the run: when, where, what was asked, how the loop and emulator ran."""
    periods, modes = plan.periods, plan.modes
    return {
        "bench": "timing", "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": command_line("difftrack bench timing"),
        "machine": machine_info(), "quick": plan.quick, "cycles": plan.cycles, "runs": plan.runs,
        "modes": list(modes), "bus": f"udp:{plan.port}", "overrides": plan.overrides,
        "mode_overrides": {m: list(MODES[m]) for m in modes},
        "period_overrides": {str(p): list(PERIOD_OVERRIDES.get(p, ())) for p in periods},
        "loop_options_words": _options_words(plan.first.loop), "emulator_fifo": plan.emulator_fifo,
        "emulator_substep_s": plan.first.emulator.substep_s,
        "encoder_period_s": {str(p): plan.configs[(p, modes[0])].emulator.encoder_period_s for p in periods},
        "cyclictest": {"available": exe is not None, "detail": detail}, "periods": [],
    }


def _run_once(entry: dict[str, Any], mode: str, p: float, rep: int, config: Any, cycles: int, port: int,
              run_dir: Path, emulator_fifo: int | None) -> bool:
    loop = run_loop(config, cycles, port, run_dir, emulator_fifo=emulator_fifo)
    entry["loops"][mode] = loop
    where = f"  T = {1e3 * p:g} ms run {rep + 1} {mode}"
    if "error" in loop:
        _say(f"{where}: loop failed: {loop['error']}")
        return False
    _say(f"{where}: lateness p99 {_fmt_us(loop['lateness_p99_s'])} us, overruns {loop['overruns']}/{loop['cycles']}, "
         f"sensor age p50/p99 {_fmt_us(loop['sensor_age_p50_s'])}/{_fmt_us(loop['sensor_age_p99_s'])} us, "
         f"delay p50/p99 {_fmt_us(loop['delay'].get('total_p50_s'))}/{_fmt_us(loop['delay'].get('total_p99_s'))} us")
    return True


def _cyclictest_once(entry: dict[str, Any], exe: str, loop: Any, p: float, rep: int, cycles: int) -> None:
    """cyclictest after a period's loop runs, and each mode's p99 lateness over cyclictest's."""
    ct = run_cyclictest(exe, loop, p, cycles)
    entry["cyclictest"] = ct
    if "error" in ct:
        _say(f"  T = {1e3 * p:g} ms run {rep + 1}: cyclictest failed: {ct['error']}")
        return
    for mode, lp in entry["loops"].items():
        lp99 = lp.get("lateness_p99_s")
        if lp99 is not None and ct.get("p99_s"):
            entry["ratio_p99"][mode] = lp99 / ct["p99_s"]
    _say(f"  T = {1e3 * p:g} ms run {rep + 1}: cyclictest p99 {_fmt_us(ct.get('p99_s'))} us ({ct['policy']})")


def _run_all(plan: _Plan, exe: str | None, base: Path) -> tuple[dict[float, list[dict[str, Any]]], bool]:
    """Every repetition, interleaved (each mode, cyclictest, next period, ...): the runs per period, and
    whether a loop run failed."""
    per_runs: dict[float, list[dict[str, Any]]] = {p: [] for p in plan.periods}
    failed = False
    for rep in range(plan.runs):
        for p in plan.periods:
            entry: dict[str, Any] = {"loops": {}, "cyclictest": None, "ratio_p99": {}}
            for mode in plan.modes:
                run_dir = base / f"T{1e3 * p:g}ms-{mode}-run{rep + 1}"
                failed |= not _run_once(entry, mode, p, rep, plan.configs[(p, mode)], plan.cycles, plan.port,
                                        run_dir, plan.emulator_fifo)
            if exe is not None:
                _cyclictest_once(entry, exe, plan.configs[(p, plan.modes[0])].loop, p, rep, plan.cycles)
            per_runs[p].append(entry)
    return per_runs, failed


def _say_summary(result: dict[str, Any], modes: tuple[str, ...]) -> None:
    for per in result["periods"]:
        for mode in modes:
            m = per["median"][mode]
            _say(f"T = {1e3 * per['period_s']:g} ms {mode} (median of {len(per['runs'])}): lateness p99 "
                 f"{_fmt_us(m['lateness_p99_s'])} us (ratio {_fmt(m['ratio_p99'], '.2g')}), overruns "
                 f"{_fmt(m['overrun_pct'], '.3f')} %, sensor age p99 {_fmt_us(m['sensor_age_p99_s'])} us, "
                 f"sample-to-actuation p50/p99 {_fmt_us(m['delay_total_p50_s'])}/{_fmt_us(m['delay_total_p99_s'])} us")
        for tg in per["targets"]:
            _say(f"  target {tg['target']} ({tg['mode']}): {_fmt(tg['value'], '.4g')} (limit {tg['limit']:g}): "
                 f"{ {True: 'met', False: 'MISSED', None: 'not judged'}[tg['met']] }")


def run(args: argparse.Namespace) -> int:
    """Run the bench; 0 when every run completed (targets are reported, not enforced)."""
    from hil_sim.bench.timing_report import markdown

    try:
        plan = _plan(args)
    except _UsageError as exc:
        for line in exc.lines:
            print(f"difftrack bench timing: {line}", file=sys.stderr)
        return 2
    if args.no_cyclictest:
        exe, detail = None, "skipped (--no-cyclictest)"
    else:
        exe, detail = ensure_cyclictest(install=bool(args.install))
    _say(f"difftrack bench timing: {plan.cycles} cycles x {plan.runs} runs x {len(plan.modes)} modes "
         f"({', '.join(plan.modes)}) at T = {', '.join(f'{1e3 * p:g} ms' for p in plan.periods)}; "
         f"cyclictest: {detail}")
    result = _header(plan, exe, detail)
    with tempfile.TemporaryDirectory(prefix="difftrack-bench-timing-") as tmp:
        base = Path(args.keep_runs) if args.keep_runs is not None else Path(tmp)
        per_runs, failed = _run_all(plan, exe, base)
        if args.recording:
            from hil_sim.bench.timing_recording import recording_runs

            result["recording"] = recording_runs({p: plan.configs[(p, "lock")] for p in plan.periods if
                                                  (p, "lock") in plan.configs}, plan.cycles, plan.runs, plan.port,
                                                 base, plan.emulator_fifo, say=_say)
    for p in plan.periods:
        result["periods"].append({"period_s": p, "runs": per_runs[p], **summarise(p, per_runs[p], plan.modes)})
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "timing.json").write_text(json.dumps(result, indent=1, default=str) + "\n", encoding="utf-8")
    from hil_sim.bench.timing_recording import recording_markdown

    (out_dir / "timing.md").write_text(markdown(result) + recording_markdown(result.get("recording")),
                                       encoding="utf-8")
    _say_summary(result, plan.modes)
    _say(f"written: {out_dir / 'timing.json'}, {out_dir / 'timing.md'}")
    return 1 if failed else 0
