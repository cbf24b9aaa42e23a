"""``difftrack bench faults``: a seeded fault campaign against a fault-free baseline, and fuzzing.

Every case of :mod:`hil_sim.campaign.cases` runs once through the real
harness (its bus and drive rows also on each other drive family of
``--drives``, :mod:`hil_sim.bench.faults_families`): the simulated-time cases in lockstep (bit-for-bit repeatable, on
the sweep engine, :mod:`hil_sim.sweep.engine`: ``--jobs`` worker processes,
or ``--scheduler``), each compared with the baseline of the same scenario;
then the process cases in wall time over the ``udp`` bus (one port each, two
at a time): processes killed and restarted
(:mod:`hil_sim.campaign.restart`), the deployed ``difftrack controller
--mavlink`` with the campaign as its ground station
(:mod:`hil_sim.campaign.gcs_cases`), and ``difftrack run`` killed or
signalled (:mod:`hil_sim.campaign.run_cases`).
Then the long fuzz runs of :mod:`hil_sim.bench.fuzz`. Results:
``faults.json`` and ``faults.md`` (:mod:`hil_sim.bench.faults_report`) in
``--out`` (``./bench-results/faults/`` by default); the runs themselves
(report, trace, logs of every case) under ``--runs``.

The exit status is 0 when every row passed its expectation and every fuzz
run saw no escaped exception, 1 otherwise.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime as _dt
import json
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil_sim.bench.faults_families import FAMILIES, family_cases
from hil_sim.bench.faults_report import markdown
from hil_sim.campaign.analysis import analyse
from hil_sim.campaign.cases import Case, process_cases, sim_cases
from hil_sim.campaign.jsonfile import load_json
from hil_sim.campaign.logcheck import read_trace
from hil_sim.campaign.outputs import read_truth
from hil_sim.run_config import load_config

#: ``--drives`` choices: the campaign's own family (its rows as written), then those of the family axis.
DRIVE_FAMILIES = ("odrive", *FAMILIES)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The campaign's own options (``--out``, ``--quick``, ``--no-progress`` are common to benches)."""
    parser.add_argument("--jobs", type=int, default=2, metavar="N",
                        help="worker processes for the simulated-time cases and the fuzz runs (default 2; "
                             "0: in this process)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run them on this Dask scheduler's workers instead (they must see --runs at the "
                             "same path)")
    parser.add_argument("--runs", type=Path, default=Path("runs") / "bench-faults", metavar="DIR",
                        help="where each case's run directory goes (default ./runs/bench-faults)")
    parser.add_argument("--only", action="append", default=[], metavar="CASE",
                        help="run only this case (repeatable; baselines are always run)")
    parser.add_argument("--drives", default=",".join(DRIVE_FAMILIES), metavar="FAMILY[,FAMILY]",
                        help="the drive families the bus and drive rows run on (default "
                             f"{','.join(DRIVE_FAMILIES)}; the other rows run on odrive)")
    parser.add_argument("--no-process", action="store_true", help="skip the wall-time process cases")
    parser.add_argument("--no-fuzz", action="store_true", help="skip the fuzz runs")
    parser.add_argument("--fuzz-inputs", type=int, default=None, metavar="N",
                        help="inputs per fuzz run (default 100000; 2000 with --quick)")


def _sim_task(name: str, case: Case | None, setup: tuple[str, ...], out_dir: str, quick: bool) -> dict[str, Any]:
    from hil_sim.campaign.simrun import run_sim

    return run_sim(name, case, setup, Path(out_dir), quick=quick)


def _fuzz_task(target: str, n: int, seed: int) -> dict[str, Any]:
    from hil_sim.bench.fuzz import run_target

    return run_target(target, n, seed)


#: One task of the campaign on the sweep engine: ``("sim", name, case, setup, out_dir, quick)`` or
#: ``("fuzz", target, inputs, seed)``.
Task = tuple[Any, ...]


def _task(task: Task) -> dict[str, Any]:
    """Run one task on a worker (a simulated-time case, or a fuzz run)."""
    if task[0] == "sim":
        return _sim_task(*task[1:])
    return _fuzz_task(*task[1:])


def _task_key(task: Task) -> str:
    return f"{task[0]}-{task[1]}"


def _task_failed(task: Task, exc: BaseException) -> dict[str, Any]:
    """A task the engine could not run (its worker lost too often), reported as the crash it is."""
    error = f"{type(exc).__name__}: {exc}"
    if task[0] == "sim":
        return {"name": task[1], "out_dir": task[4], "overrides": [], "crashed": True, "error": error}
    return {"target": task[1], "inputs": 0, "rejected": 0, "accepted": 0, "escaped": 1, "ok": False,
            "failures": [error], "wall_s": 0.0}


def _say(enabled: bool, text: str) -> None:
    if enabled:
        print(text, file=sys.stderr, flush=True)


@dataclass(frozen=True, slots=True)
class _Plan:
    """What a campaign runs: the simulated-time cases, their baselines (one per setup), the process cases,
    and the tasks for the sweep engine (baselines, cases, fuzz runs)."""

    cases: list[Case]
    process_cases: list[Case]
    setups: list[tuple[str, ...]]
    baseline_name: dict[tuple[str, ...], str]
    tasks: list[Task]


def _baseline_name(setup: tuple[str, ...]) -> str:
    """``baseline``, or ``baseline_<key>_<key>`` for the baseline of a setup (its overrides' keys)."""
    return "baseline" if not setup else "baseline_" + "_".join(k.split("=")[0].split(".")[1] for k in setup)


def _drive_families(text: str) -> list[str]:
    """``--drives``: the families named, each known (``SystemExit`` with the choices otherwise)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in DRIVE_FAMILIES]
    if unknown or not names:
        raise SystemExit(f"difftrack bench faults: --drives {text!r}: choose from {', '.join(DRIVE_FAMILIES)}")
    return names


def _sim_cases(quick: bool, families: list[str]) -> list[Case]:
    """The campaign's rows (on its own family, when asked for), then the family axis's."""
    cases = sim_cases(quick=quick) if "odrive" in families else []
    for name in families:
        if name in FAMILIES:
            cases += family_cases(FAMILIES[name], quick=quick)
    return cases


def _plan(runs: Path, *, quick: bool, only: list[str], process: bool, fuzz_inputs: int | None,
          families: list[str]) -> _Plan:
    from hil_sim.bench.fuzz import TARGETS

    # --only NAME picks a row on every family asked for (NAME@FAMILY on one).
    cases = [c for c in _sim_cases(quick, families) if not only or c.name in only or c.name.split("@")[0] in only]
    proc_cases = [c for c in process_cases(quick=quick) if process and (not only or c.name in only)]
    setups = sorted({(), *(c.setup for c in cases)})
    baseline_name = {s: _baseline_name(s) for s in setups}
    n_fuzz = fuzz_inputs if fuzz_inputs is not None else (2_000 if quick else 100_000)
    tasks: list[Task] = [("sim", baseline_name[s], None, s, str((runs / baseline_name[s]).resolve()), quick)
                         for s in setups]
    tasks += [("sim", c.name, c, c.setup, str((runs / c.name).resolve()), quick) for c in cases]
    if fuzz_inputs != 0:
        tasks += [("fuzz", t, n_fuzz, 1) for t in TARGETS]
    return _Plan(cases, proc_cases, setups, baseline_name, tasks)


def _run_tasks(tasks: list[Task], *, jobs: int, scheduler: str | None, progress: bool) -> list[dict[str, Any]]:
    """The simulated-time cases and the fuzz runs on the sweep engine; their results in the tasks' order."""
    from hil_sim.sweep.engine import Engine, EngineOptions

    def said(_n: int, task: Task, res: dict[str, Any]) -> None:
        if task[0] == "sim":
            _say(progress, f"  {task[1]:<22} {'CRASH' if res['crashed'] else 'ran'}")
        else:
            _say(progress, f"  fuzz {task[1]:<17} {res['inputs']} inputs")

    with Engine[Task, dict[str, Any]](EngineOptions(scheduler=scheduler, workers=max(0, jobs)),
                                      label="bench-faults") as engine:
        return engine.map(_task, tasks, key=_task_key, on_failure=_task_failed, on_result=said)


def _run_process_cases(cases: list[Case], runs: Path, *, quick: bool, progress: bool) -> list[dict[str, Any]]:
    """The wall-time process cases, two at a time, then those judged alone one by one; their rows in order.

    Each runs on a udp port of its own.
    """
    from hil_sim.campaign.process_run import run_process_case
    from hil_sim.campaign.procs import free_udp_ports

    if not cases:
        return []
    ports = dict(zip((c.name for c in cases), free_udp_ports(len(cases)), strict=True))
    done: dict[str, dict[str, Any]] = {}

    def run(case: Case) -> None:
        done[case.name] = row = run_process_case(case, runs / case.name, quick=quick, port=ports[case.name])
        _say(progress, f"  {row['name']:<22} {'pass' if row['pass'] else 'FAIL'}")

    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as threads:
        for fut in [threads.submit(run, c) for c in cases if not c.alone]:
            fut.result()
    for c in cases:
        if c.alone:
            run(c)
    return [done[c.name] for c in cases]


def _read_run(res: dict[str, Any]) -> dict[str, Any]:
    """A simulated-time run's report, trace (empty when it wrote none) and truth, from its directory."""
    d = Path(res["out_dir"])
    trace = read_trace(d / "trace.csv") if (d / "trace.csv").exists() else []
    return {"report": load_json(d / "report.json"), "trace": trace, "truth": read_truth(str(d / "truth.csv"))}


def _analyse_rows(plan: _Plan, results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """A row per baseline, then per case (each judged against its setup's baseline)."""
    rows: list[dict[str, Any]] = []
    base_data: dict[tuple[str, ...], dict[str, Any]] = {}
    for s in plan.setups:
        res = results[plan.baseline_name[s]]
        run = base_data[s] = _read_run(res)
        rows.append(analyse(None, load_config(None, res["overrides"]), res, run["report"], run["trace"],
                            run["truth"], None))
    for c in plan.cases:
        res = results[c.name]
        run = _read_run(res)
        rows.append(analyse(c, load_config(None, res["overrides"]), res, run["report"], run["trace"],
                            run["truth"], base_data[c.setup]))
    return rows


def _summary(rows: list[dict[str, Any]], fuzz: list[dict[str, Any]], *, quick: bool,
             wall_time_s: dict[str, float]) -> dict[str, Any]:
    """The campaign's totals (``faults.json``'s ``summary``)."""
    stopped = [r for r in rows if r.get("stop")]
    return {
        "command": "difftrack bench faults" + (" --quick" if quick else ""),
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "python": platform.python_version(), "machine": platform.machine(),
        "wall_time_s": wall_time_s,
        "rows": len(rows), "passed": sum(1 for r in rows if r["pass"]),
        "crashes": sum(1 for r in rows if r["crashed"]),
        "escaped_exceptions": sum(1 for r in rows if r["crashed"]) + sum(f["escaped"] for f in fuzz),
        "log_records_lost_or_duplicated": sum(_log_faults(r) for r in rows),
        "fuzz_frames_not_logged": sum(int(f.get("counters", {}).get("frames_echo", 0)) for f in fuzz),
        "issue_bound_met": [r["name"] for r in stopped if r["stop"]["within_issue_bound"]],
        "issue_bound_missed": [r["name"] for r in stopped if not r["stop"]["within_issue_bound"]],
        "fuzz_inputs": sum(f["inputs"] for f in fuzz),
    }


def run_campaign(out: Path, runs: Path, *, quick: bool, jobs: int, only: list[str], process: bool,
                 fuzz_inputs: int | None, progress: bool, scheduler: str | None = None,
                 families: tuple[str, ...] = DRIVE_FAMILIES) -> dict[str, Any]:
    """Run the campaign and write ``faults.json`` / ``faults.md`` into ``out``; return the results.

    The simulated-time cases and the fuzz runs go to the sweep engine: an
    embedded Dask cluster of ``jobs`` worker processes (0: in this process),
    or the cluster of ``scheduler``, whose workers must then see ``runs`` at
    the same path (a shared file system): the analysis reads each case's
    run directory.
    """
    t_start = time.monotonic()
    plan = _plan(runs, quick=quick, only=only, process=process, fuzz_inputs=fuzz_inputs, families=list(families))
    runs.mkdir(parents=True, exist_ok=True)
    done = _run_tasks(plan.tasks, jobs=jobs, scheduler=scheduler, progress=progress)
    results = {task[1]: res for task, res in zip(plan.tasks, done, strict=True) if task[0] == "sim"}
    fuzz = [res for task, res in zip(plan.tasks, done, strict=True) if task[0] == "fuzz"]
    t_sim = time.monotonic()
    proc_rows = _run_process_cases(plan.process_cases, runs, quick=quick, progress=progress)
    t_proc = time.monotonic()
    rows = [*_analyse_rows(plan, results), *proc_rows]
    wall = {"sim_and_fuzz": t_sim - t_start, "process": t_proc - t_sim, "total": time.monotonic() - t_start}
    data = {"summary": _summary(rows, fuzz, quick=quick, wall_time_s=wall), "cases": rows, "fuzz": fuzz}
    out.mkdir(parents=True, exist_ok=True)
    data = {k: _relative_to(v, Path.cwd().resolve()) for k, v in data.items()}
    (out / "faults.json").write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    (out / "faults.md").write_text(markdown(data), encoding="utf-8")
    return data


def _relative_to(value: Any, base: Path) -> Any:
    """``value`` with every path string under ``base`` (the working directory) written relative to it.

    Results committed to a repository name no directory of the machine that ran them.
    """
    if isinstance(value, dict):
        return {k: _relative_to(v, base) for k, v in value.items()}
    if isinstance(value, list):
        return [_relative_to(v, base) for v in value]
    if isinstance(value, str) and value.startswith(f"{base}/"):
        return value[len(str(base)) + 1:]
    return value


def _log_faults(row: dict[str, Any]) -> int:
    n = 0
    for check in (row.get("log_check") or {}).values():
        if isinstance(check, dict):
            n += int(check.get("missing") or 0) + int(check.get("extra") or 0) + int(check.get("lost_tail") or 0)
    return n


def run(args: argparse.Namespace) -> int:
    """Run the campaign from the command line; 0 when everything passed."""
    data = run_campaign(args.out, args.runs, quick=args.quick, jobs=args.jobs, only=args.only,
                        process=not args.no_process, fuzz_inputs=0 if args.no_fuzz else args.fuzz_inputs,
                        progress=not args.no_progress, scheduler=args.scheduler,
                        families=tuple(_drive_families(args.drives)))
    s = data["summary"]
    print(f"difftrack bench faults: {s['passed']}/{s['rows']} rows passed, {s['crashes']} crashes, "
          f"{s['escaped_exceptions']} escaped exceptions, {s['log_records_lost_or_duplicated']} log records "
          f"lost or duplicated (+{s['fuzz_frames_not_logged']} fuzz frames not logged), {s['fuzz_inputs']} fuzz "
          f"inputs; {s['wall_time_s']['total']:.0f} s")
    print(f"  results: {args.out / 'faults.json'}, {args.out / 'faults.md'}")
    fuzz_ok = all(f["escaped"] == 0 and f["ok"] for f in data["fuzz"])
    return 0 if s["passed"] == s["rows"] and fuzz_ok else 1
