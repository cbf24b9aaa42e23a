"""An emulator's ``truth.csv`` read back: the true pose at any monotonic time, and a run's true errors.

An emulator in its own process (``difftrack emulator --truth FILE``) records
the true pose on the monotonic clock, which every process on the machine
shares. :class:`TruthFile` interpolates it; :func:`true_tracking` scores a
run of ``difftrack controller`` (which knows no truth) against it
afterwards: each trace row's monotonic time is the first cycle's wake-up
(``timing.csv``) plus the row's ``t_s``, its reference step is in the row,
and the errors are those of the bench's own truth
(:class:`hil_sim.truth.TruthRecorder`): the report's ``tracking`` section.
"""

from __future__ import annotations

import bisect
import csv
import math
from pathlib import Path

from hil_sim.run_config import load_config
from hil_sim.truth import NO_TRUTH_SAMPLE, TruthSample
from link.runtime.metrics import TrackingFigures
from link.runtime.parts import load_reference
from link.runtime.report import TrackingSection

#: The truth file's columns after its time column.
TRUTH_COLUMNS = 5


class TruthFile:
    """``truth.csv`` (``t_mono_s,x1_m,x2_m,theta_rad,wheel_left_radps,wheel_right_radps``), interpolated."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._cols: list[list[float]] | None = None

    def _read(self) -> list[list[float]]:
        if self._cols is None:
            cols: list[list[float]] = [[] for _ in range(TRUTH_COLUMNS + 1)]
            if self.path.exists():
                for line in self.path.read_text(encoding="utf-8").splitlines()[1:]:
                    for c, v in zip(cols, line.split(","), strict=False):
                        c.append(float(v))
            self._cols = cols
        return self._cols

    def at(self, t_s: float) -> TruthSample:
        """True pose and wheel speeds at monotonic time ``t_s``, interpolated (held at the ends)."""
        truth = self._read()
        ts = truth[0]
        if not ts:
            return NO_TRUTH_SAMPLE
        if len(ts) == 1:
            return TruthSample(*(c[0] for c in truth[1:]))
        j = min(max(bisect.bisect_right(ts, t_s), 1), len(ts) - 1)
        span = ts[j] - ts[j - 1]
        f = min(max((t_s - ts[j - 1]) / span, 0.0), 1.0) if span > 0.0 else 1.0
        return TruthSample(*(c[j - 1] + f * (c[j] - c[j - 1]) for c in truth[1:]))


def true_tracking(run_dir: Path, truth_path: Path) -> TrackingSection:
    """The true errors of a wall-clock run in ``run_dir`` against an emulator's ``truth_path``.

    Raises
    ------
    ValueError
        The run has no ``timing.csv`` (not a wall-clock run) or no trace rows.
    """
    run_dir = Path(run_dir)
    config = load_config(run_dir / "run-config.toml")
    reference = load_reference(config)
    with open(run_dir / "timing.csv", encoding="utf-8") as fh:
        first = next(csv.DictReader(fh), None)
    if first is None:
        raise ValueError(f"{run_dir}/timing.csv has no cycles")
    t0 = float(first["wake_s"])
    truth = TruthFile(truth_path)
    figures = TrackingFigures()
    with open(run_dir / "trace.csv", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            ref_k = int(row["ref_k"])
            if ref_k < 0:
                continue
            s = truth.at(t0 + float(row["t_s"]))
            if not math.isfinite(s.x1_m):
                continue
            figures.add(math.hypot(s.x1_m - float(row["x1d_m"]), s.x2_m - float(row["x2d_m"])),
                        reference.cross_track_error(s.x1_m, s.x2_m, ref_k), s.theta_rad - float(row["thetad_rad"]))
    if figures.steps == 0:
        raise ValueError(f"{run_dir}/trace.csv has no tracked rows")
    return figures.section(config.controller.period_s)
