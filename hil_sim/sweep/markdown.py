"""``summary.md``: the summary document as tables a person reads."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hil_sim.sweep.fields import format_value
from hil_sim.sweep.progress import format_duration

__all__ = ["summary_markdown"]


def _g(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def _rate(r: dict[str, Any]) -> str:
    if not r["n"]:
        return "-"
    lo, hi = r["ci95"]
    return f"{r['passed']}/{r['n']} = {100 * r['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _shorts(names: list[str]) -> list[str]:
    """Column heads: each field's last key, or the whole name where two fields share a last key."""
    last = [n.rsplit(".", 1)[-1] for n in names]
    return [s if last.count(s) == 1 else n for s, n in zip(last, names, strict=True)]


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _head(doc: dict[str, Any]) -> list[str]:
    """Title, what ran, and the pass rate."""
    runs, pr = doc["runs"], doc["pass_rate"]
    lines = [f"# Sweep `{doc['name']}`", ""]
    if doc.get("command"):
        lines += [f"`{doc['command']}`: {_g(runs['planned'])} runs planned, {_g(runs['recorded'])} recorded "
                  f"({_g(doc.get('ran_now', 0))} run by this invocation on {doc.get('engine', '?')}"
                  + (f" in {format_duration(doc['wall_time_s'])}" if doc.get("wall_time_s") is not None else "")
                  + f"), {_g(runs['errors'])} with an error ({_g(runs['timeouts'])} timeouts).", ""]
    crit = "; ".join(f"`{c}`" for c in doc["criteria"]) or "the run ran without an error"
    lines += [f"**Pass rate {_rate(pr)}** ({pr['interval']} interval in brackets). A run passes when {crit}.",
              ""]
    if doc.get("errors_seen"):
        lines += ["Errors: " + ", ".join(f"{k} x{v}" for k, v in doc["errors_seen"].items()) + ".", ""]
    return lines


def _fields(doc: dict[str, Any]) -> list[str]:
    """Percentiles of each numeric field, the values counted of each other one."""
    lines = ["## Fields", ""]
    num_rows, text_rows = [], []
    for f, s in doc["fields"].items():
        if "counts" in s:
            text_rows.append([f"`{f}`", ", ".join(f"{k or '(none)'}: {v}" for k, v in s["counts"].items())])
        else:
            num_rows.append([f"`{f}`", _g(s["n"]), *(_g(s[k]) for k in ("min", "p5", "p50", "p95", "max", "mean"))])
    if num_rows:
        lines += _table(["field", "n", "min", "p5", "p50", "p95", "max", "mean"], num_rows) + [""]
    if text_rows:
        lines += _table(["field", "values"], text_rows) + [""]
    return lines


def _axes(doc: dict[str, Any]) -> list[str]:
    """Per axis, per value (or bin of drawn values): the pass rate and each field's median."""
    lines = ["## Pass rate along each axis", "", "Median of each field in the last columns.", ""]
    for axis, rows in doc["axes"].items():
        numeric = list(rows[0]["p50"]) if rows else []
        table_rows = []
        for r in rows:
            label = (f"{r['bin'][0]:.4g} .. {r['bin'][1]:.4g}" if "bin" in r else format_value(r["value"]))
            table_rows.append([label, _rate(r), *(_g(r["p50"][f]) for f in numeric)])
        lines += [f"### `{axis}`", "", *_table(["value", "pass rate [95 % CI]", *_shorts(numeric)],
                                              table_rows), ""]
    return lines


def _groups(doc: dict[str, Any]) -> list[str]:
    """Per field, per combination of the group-by axes: pass rate and percentiles."""
    if not doc["groups"]:
        return []
    lines = ["## Groups", ""]
    names = list(doc["groups"][0]["values"])
    for f in doc["groups"][0]["fields"]:
        rows = [[*(format_value(g["values"][n]) for n in names), _rate(g),
                 *(_g(g["fields"][f][k]) for k in ("p5", "p50", "p95", "max"))] for g in doc["groups"]]
        lines += [f"### `{f}`", "", *_table([*names, "pass rate [95 % CI]", "p5", "p50", "p95", "max"], rows), ""]
    return lines


def _paired(doc: dict[str, Any]) -> list[str]:
    """Per field: the ratios of each run to its baseline twin (per baseline, when there are several)."""
    if not doc["paired"]:
        return []
    by_baseline: dict[str, list[dict[str, Any]]] = {}
    for p in doc["paired"]:
        b = p.get("baseline")
        by_baseline.setdefault("" if b is None else f" `{b['axis']} = {format_value(b['value'])}`", []).append(p)
    lines: list[str] = []
    for label, entries in by_baseline.items():
        lines += [f"## Against the baseline{label}, run by run", "",
                  "Each run's field over the same sample's run at the baseline value (the same seed and the same "
                  "other grid values): 1 is no change.", ""]
        names = list(entries[0]["values"])
        for f in entries[0]["ratios"]:
            rows = [[*(format_value(p["values"][n]) for n in names),
                     *(_g(p["ratios"][f][k]) for k in ("n", "p5", "p50", "p95", "max"))] for p in entries]
            lines += [f"### `{f}` ratio{label}", "", *_table([*names, "pairs", "p5", "p50", "p95", "max"], rows),
                      ""]
    return lines


def _reproduced(w: dict[str, Any]) -> str:
    return "yes" if w.get("reproduced") else ("no" if w.get("reproduced") is False else "-")


def _worst(doc: dict[str, Any]) -> list[str]:
    """The worst runs kept, and how to re-run each alone."""
    if not doc["worst"]:
        return []
    lines = [f"## The {len(doc['worst'])} worst runs by `{doc.get('worst_by')}`", "",
             "Kept in full (trace, can.log, plot, run-config.toml, report.json) under `worst/`.", ""]
    rows = [[f"`{w['id']}`", _g(w["value"]), ", ".join(f"{k}={format_value(v)}" for k, v in w["axes"].items()),
             _reproduced(w), f"`{w['command']}`" if w.get("command") else "-"] for w in doc["worst"]]
    return lines + _table(["id", "value", "axes", "reproduced", "re-run alone"], rows) + [""]


def _rerun_and_plots(doc: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    if doc.get("rerun_command"):
        lines += ["## Re-running one run", "", f"Any run of `results.csv`, alone, with all its outputs: "
                  f"`{doc['rerun_command']}`", ""]
    if doc.get("plots"):
        lines += ["## Plots", "", *(f"![{p}]({p})" for p in doc["plots"]), ""]
    return lines


def _wall(doc: dict[str, Any]) -> list[str]:
    w = doc["run_wall_s"]
    return [f"Wall time per run: median {_g(w['p50'])} s, p95 {_g(w['p95'])} s, max {_g(w['max'])} s.", ""]


#: The document's sections, in order (a section with nothing to say gives no lines).
_SECTIONS: tuple[Callable[[dict[str, Any]], list[str]], ...] = (
    _head, _fields, _axes, _groups, _paired, _worst, _rerun_and_plots, _wall)


def summary_markdown(doc: dict[str, Any]) -> str:
    """The Markdown of a ``summary.json`` document."""
    return "\n".join(line for section in _SECTIONS for line in section(doc))
