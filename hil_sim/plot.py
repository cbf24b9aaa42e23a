"""``plot.png`` of a run: path against reference, errors, wheel speeds, timing.

Drawn with matplotlib's non-interactive Agg backend from the written
``trace.csv`` (so the picture shows exactly what the trace holds), by the
rules of :mod:`hil_sim.plot_marks`: a map's orientation where the frame is
geographic, data that stopped arriving drawn as ended (a gap, and an ``x``
where it stopped), a legend wherever a panel has more than one line. The
path panel's series are one table (:data:`PATH_SERIES`): a pose the trace
gains is drawn by adding its row there.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from firmware_model.reference import Reference
from hil_sim.plot_marks import is_geographic, label_path_axes, legend, mark_ends, path_xy
from link.runtime.report import RunReport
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
    legend(ax)
    ax.grid(alpha=0.3, which="major")


def _any_finite(values: list[float]) -> bool:
    return any(math.isfinite(v) for v in values)


def plot_run(trace_path: Path, png_path: Path, reference: Reference, timing: TimingLog | None,
             *, title: str, wheel_limit_radps: float | None = None, geographic: bool = False) -> None:
    """Write a four-panel figure of one run to ``png_path``.

    What the firmware estimated (odometry, its own errors, the speeds the
    drives report) is always drawn, labelled "estimated"/"reported"; the
    truth (true path, true errors, actual wheel speeds) where the trace has
    it (bench runs), never as an empty legend entry on a robot's run.
    ``geographic``: the path is drawn as a map, east across and north up
    (:func:`hil_sim.plot_marks.is_geographic` of the run's report).
    """
    import matplotlib.pyplot as plt

    fig = run_figure(trace_path, reference, timing, title=title, wheel_limit_radps=wheel_limit_radps,
                     geographic=geographic)
    fig.savefig(png_path, dpi=90)
    plt.close(fig)


def run_figure(trace_path: Path, reference: Reference, timing: TimingLog | None, *, title: str,
               wheel_limit_radps: float | None = None, geographic: bool = False) -> Any:
    """The figure :func:`plot_run` writes (matplotlib's ``Figure``: the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_trace(trace_path)
    t = _col(rows, "t_s")
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    _path_panel(axes[0][0], rows, reference, geographic)
    _errors_panel(axes[0][1], rows, t)
    _wheels_panel(axes[1][0], rows, t, wheel_limit_radps)
    ax = axes[1][1]
    if timing is not None and timing.clock == "wall" and timing.recorded:
        _timing_panel(ax, timing, reference.period_s)
    else:
        _no_timing_panel(ax)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


#: The path panel's poses from the trace: (x1 column, x2 column, label, colour, line style, width, needed).
#: ``needed``: drawn even where the trace has no value (the firmware's estimate: a robot has nothing else);
#: any other row only where its columns hold values (the truth: bench runs).
PATH_SERIES: tuple[tuple[str, str, str, str, str, float, bool], ...] = (
    ("x1_m", "x2_m", "robot (true)", "C0", "-", 1.3, False),
    ("x1_est_m", "x2_est_m", "robot (estimated: {estimate})", "C1", "--", 0.9, True),
    # With [localisation] on the estimate is the fused pose, and the wheel odometry goes on beside it.
    ("x1_odom_m", "x2_odom_m", "robot (wheel odometry alone)", "C2", ":", 0.8, False),
)
#: The rows of :data:`PATH_SERIES` drawn only when the estimate is fused (else they repeat the estimate).
FUSED_ONLY = frozenset({"x1_odom_m"})


def _path_panel(ax: Any, rows: list[dict[str, str]], reference: Reference, geographic: bool) -> None:
    """The reference path, the part of it tracked (a mission), each pose of :data:`PATH_SERIES`, the start."""
    ax.plot(*path_xy(reference.x1d, reference.x2d, geographic), color="0.75", lw=4.0, label="reference path",
            zorder=1)
    x1d, x2d = _col(rows, "x1d_m"), _col(rows, "x2d_m")
    tracked_x = [v for v in x1d if math.isfinite(v)]
    if tracked_x and (min(tracked_x) < min(reference.x1d) - 1e-6 or max(tracked_x) > max(reference.x1d) + 1e-6):
        ax.plot(*path_xy(x1d, x2d, geographic), color="0.5", lw=1.0, ls=(0, (4, 2)),
                label="reference tracked (mission)", zorder=2)
    start: tuple[float, float] | None = None
    fused = _any_finite(_col(rows, "position_sigma_m"))  # [localisation] on: the estimate is the fused pose
    for z, (c1, c2, label, color, style, width, needed) in enumerate(PATH_SERIES, start=3):
        a, b = _col(rows, c1), _col(rows, c2)
        if not (needed or _any_finite(a)) or (c1 in FUSED_ONLY and not fused):
            continue
        ax.plot(*path_xy(a, b, geographic), color=color, lw=width, ls=style, zorder=z,
                label=label.format(estimate="fused" if fused else "odometry"))
        if start is None:
            start = next(((x, y) for x, y in zip(a, b, strict=True) if math.isfinite(x)), None)
    if start is not None:
        ax.plot(*path_xy([start[0]], [start[1]], geographic), "o", color="C0", label="start", zorder=10)
    label_path_axes(ax, geographic)
    ax.set_title("path" + (" (a map: north up)" if geographic else ""))
    legend(ax)
    ax.grid(alpha=0.3)


#: The tracking-error panel's series: (trace column, label, colour, line style).
_ERROR_SERIES = (("position_error_m", "position error (true, vs time-parametrised reference)", "C0", "-"),
                 ("cross_track_error_m", "cross-track error (true, vs path)", "C1", "-"),
                 ("position_error_est_m", "position error (estimated: odometry)", "C0", "--"),
                 ("cross_track_error_est_m", "cross-track error (estimated: odometry)", "C1", "--"))


def _errors_panel(ax: Any, rows: list[dict[str, str]], t: list[float]) -> None:
    """The tracking errors the trace has (log scale when they span three decades), over the time tracked."""
    finite: list[float] = []
    tracked_t: list[float] = []
    for column, label, color, style in _ERROR_SERIES:
        values = _col(rows, column)
        if not _any_finite(values):
            continue
        ax.plot(t, values, color=color, ls=style, lw=1.0, label=label)
        finite += [v for v in values if math.isfinite(v) and v > 0]
        tracked_t += [ti for ti, v in zip(t, values, strict=True) if math.isfinite(v)]
    if finite and max(finite) / max(min(finite), 1e-300) > 1e3:
        ax.set_yscale("log")
    if tracked_t:
        ax.set_xlim(min(tracked_t), max(tracked_t))
    else:
        ax.text(0.5, 0.5, "nothing was tracked", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.set_title("tracking errors")
    legend(ax)
    ax.grid(alpha=0.3, which="both")


def _wheels_panel(ax: Any, rows: list[dict[str, str]], t: list[float], wheel_limit_radps: float | None) -> None:
    """Commanded, actual (true) and reported wheel speeds, (left, right), and the limit.

    A series that stops (no setpoint sent, a drive that stopped reporting)
    is cut there, with an ``x`` where it stopped: never its last value held.
    """
    ended = False
    for side, color in (("left", "C0"), ("right", "C3")):
        cmd = _col(rows, f"wheel_{side}_cmd_radps")
        ax.plot(t, cmd, color=color, lw=1.0, label=f"{side} commanded")
        actual = _col(rows, f"wheel_{side}_actual_radps")
        if _any_finite(actual):
            ax.plot(t, actual, color=color, lw=0.8, ls=":", label=f"{side} actual (true)")
        reported = _col(rows, f"wheel_{side}_reported_radps")
        if _any_finite(reported):
            ax.plot(t, reported, color=color, lw=0.8, ls="-.", alpha=0.7, label=f"{side} reported by the drive")
            n = mark_ends(ax, t, reported, color=color,
                          label=None if ended else "a drive stopped reporting (x: its last report)")
            ended = ended or n > 0
    if wheel_limit_radps is not None:
        for sign in (1.0, -1.0):
            ax.axhline(sign * wheel_limit_radps, color="k", lw=0.8, ls="--",
                       label="wheel speed limit" if sign > 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wheel speed [rad/s]")
    ax.set_title("wheel speeds")
    legend(ax)
    ax.grid(alpha=0.3)


def _no_timing_panel(ax: Any) -> None:
    """A lockstep run has no wall-clock lateness: say so."""
    ax.text(0.5, 0.5, "simulated time (lockstep):\nno wall-clock lateness to show",
            ha="center", va="center", transform=ax.transAxes)
    ax.set_title("timing")
    ax.set_xticks([])
    ax.set_yticks([])


def run_title(report: RunReport) -> str:
    """The figure's title: what was tracked, the period, plant, clock and how the run ended."""
    return (f"{report['reference']['label']}, T = {report['period_s']} s, {report['plant']} plant, "
            f"{report['clock']} clock: {report['status']['outcome']}")


def plot_run_dir(run_dir: Path, *, png_path: Path | None = None, timing: TimingLog | None = None,
                 reference: Reference | None = None) -> Path:
    """Draw ``plot.png`` of a finished run directory (``report.json`` and ``trace.csv``).

    The reference is rebuilt from the configuration the report recorded,
    and the timing panel from ``timing.csv`` (wall-clock runs), unless given.
    Returns the PNG's path.
    """
    from hil_sim.run_config import RunConfig
    from link.runtime.parts import load_reference
    from link.runtime.report import read_report
    from link.runtime.runtime_config import load_sections
    from link.runtime.timing import read_timing_csv

    run_dir = Path(run_dir)
    report = read_report(run_dir / "report.json")
    config = load_sections(RunConfig, [report["config"]])
    if reference is None:
        reference = load_reference(config)
    t = report["timing"]
    if timing is None and (run_dir / "timing.csv").exists():
        timing = read_timing_csv(run_dir / "timing.csv", period_s=t["period_s"], clock=t["clock"],
                                 overruns=t["overruns"], skipped_slots=t["skipped_slots"])
    png = Path(png_path) if png_path is not None else run_dir / "plot.png"
    plot_run(run_dir / "trace.csv", png, reference, timing, title=run_title(report),
             wheel_limit_radps=report["limits"]["max_wheel_speed_radps"], geographic=is_geographic(report))
    return png
