"""``plot.png`` of a run: path against reference, errors, wheel speeds, timing.

Drawn with matplotlib's non-interactive Agg backend from the written
``trace.csv`` (so the picture shows exactly what the trace holds).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from firmware_model.reference import Reference
from link.runtime.timing import TimingLog
from link.runtime.trace import read_trace


def _col(rows: list[dict[str, str]], name: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(name, "")
        try:
            out.append(float(v))
        except ValueError:
            out.append(math.nan)
    return out


def _timing_panel(ax: Any, timing: TimingLog, period_s: float) -> None:
    """Lateness (and compute time) histograms on log-spaced bins against the period T.

    Log bins from 1 us to past T, so the bulk (microseconds) and the tail
    (milliseconds) both show and T is on the same axis; values at or below
    1 us land in the first bin. p50 / p99 of the lateness are marked.
    """
    from link.runtime.timing import percentile

    late_us = [1e6 * x for x in timing.series("lateness_s") if math.isfinite(x)]
    comp_us = [1e6 * x for x in timing.series("compute_s") if math.isfinite(x)]
    t_us = 1e6 * period_s
    lo = 1.0
    hi = max([2.0 * t_us, *late_us, *comp_us])
    n_bins = 60
    edges = [lo * (hi / lo) ** (i / n_bins) for i in range(n_bins + 1)]
    ax.hist([min(max(v, lo), hi) for v in late_us], bins=edges, color="C2", alpha=0.85,
            label="wake-up lateness")
    if comp_us:
        ax.hist([min(max(v, lo), hi) for v in comp_us], bins=edges, histtype="step", color="C4",
                lw=1.2, label="compute time")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axvline(t_us, color="k", ls="--", label=f"T = {t_us / 1e3:g} ms")
    p50, p99 = percentile(late_us, 50.0), percentile(late_us, 99.0)
    for value, style, name in ((p50, ":", "p50"), (p99, "-.", "p99")):
        if value is not None:
            ax.axvline(max(value, lo), color="C3", ls=style, lw=1.0,
                       label=f"lateness {name} = {value:.0f} us")
    ax.set_xlabel("time per cycle [us] (log)")
    ax.set_ylabel("cycles")
    pct = 100.0 * timing.overruns / timing.cycles if timing.cycles else 0.0
    ax.set_title(f"timing: {timing.cycles} cycles, {timing.overruns} overruns ({pct:.2g} %), "
                 f"{timing.skipped_slots} slots skipped")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="major")


def plot_run(trace_path: Path, png_path: Path, reference: Reference, timing: TimingLog | None,
             *, title: str) -> None:
    """Write a four-panel figure of one run to ``png_path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_trace(trace_path)
    t = _col(rows, "t_s")
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0][0]
    ax.plot(reference.x1d, reference.x2d, color="0.75", lw=4.0, label="reference path", zorder=1)
    ax.plot(_col(rows, "x1_m"), _col(rows, "x2_m"), color="C0", lw=1.3, label="robot (true)", zorder=3)
    ax.plot(_col(rows, "x1_est_m"), _col(rows, "x2_est_m"), color="C1", lw=0.9, ls="--",
            label="robot (odometry)", zorder=4)
    if rows:
        ax.plot([float(rows[0]["x1_m"])], [float(rows[0]["x2_m"])], "o", color="C0", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    ax.set_title("path")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[0][1]
    pos = _col(rows, "position_error_m")
    xte = _col(rows, "cross_track_error_m")
    ax.plot(t, pos, label="position error (vs time-parametrised reference)")
    ax.plot(t, xte, label="cross-track error (vs path)")
    finite = [v for v in pos + xte if math.isfinite(v) and v > 0]
    if finite and max(finite) / max(min(finite), 1e-300) > 1e3:
        ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.set_title("tracking errors")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="both")

    ax = axes[1][0]
    ax.plot(t, _col(rows, "wheel_left_cmd_radps"), color="C0", lw=1.0, label="left commanded")
    ax.plot(t, _col(rows, "wheel_left_actual_radps"), color="C0", lw=0.8, ls=":", label="left actual")
    ax.plot(t, _col(rows, "wheel_right_cmd_radps"), color="C3", lw=1.0, label="right commanded")
    ax.plot(t, _col(rows, "wheel_right_actual_radps"), color="C3", lw=0.8, ls=":", label="right actual")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wheel speed [rad/s]")
    ax.set_title("wheel speeds")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1][1]
    period = reference.period_s
    if timing is not None and timing.clock == "wall" and timing.recorded:
        _timing_panel(ax, timing, period)
    else:
        ax.text(0.5, 0.5, "simulated time (lockstep):\nno wall-clock lateness to show",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_title("timing")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=90)
    plt.close(fig)


def plot_run_dir(run_dir: Path, *, png_path: Path | None = None, timing: TimingLog | None = None,
                 reference: Reference | None = None) -> Path:
    """Draw ``plot.png`` of a finished run directory (``report.json`` and ``trace.csv``).

    The reference is rebuilt from the configuration the report recorded,
    and the timing panel from ``timing.csv`` (wall-clock runs), unless given.
    Returns the PNG's path.
    """
    from hil_sim.config import RunConfig, default_table
    from link.runtime.config import load_sections
    from link.runtime.parts import load_reference
    from link.runtime.report import read_report
    from link.runtime.timing import read_timing_csv

    run_dir = Path(run_dir)
    report = read_report(run_dir / "report.json")
    config = load_sections(RunConfig, [default_table(), report["config"]])
    if reference is None:
        reference = load_reference(config)
    t = report["timing"]
    if timing is None and (run_dir / "timing.csv").exists():
        timing = read_timing_csv(run_dir / "timing.csv", period_s=t["period_s"], clock=t["clock"],
                                 overruns=t["overruns"], skipped_slots=t["skipped_slots"])
    png = Path(png_path) if png_path is not None else run_dir / "plot.png"
    plot_run(run_dir / "trace.csv", png, reference, timing,
             title=f"{report['scenario']}, T = {report['period_s']} s, {report['plant']} plant, "
                   f"{report['clock']} clock")
    return png
