"""The bench's truth: where the robot really was, recorded through the runner's observer hook.

A robot knows only its estimate. A bench plant (:mod:`hil_sim.plants`) also
knows the truth (:class:`TruthSource`: the exact model's state, or the
emulator's), and :class:`TruthRecorder`, a
:class:`~link.runtime.observer.CycleObserver` the harness hands the robot's
own runner, records it:

- each cycle, the true pose and wheel speeds at the cycle's sense, and the
  position and cross-track errors against the reference step the cycle
  tracked, into the trace's truth columns
  (:class:`~link.runtime.trace.TruthColumns`) and the true tracking figures;
- a truth known only after the run (``deferred``: the emulator in another
  process records it) is filled into ``trace.csv`` at the run's end, row by
  row at each row's time;
- the report's ``tracking`` section: the true figures.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

from firmware_model.reference import Reference
from link.runtime.metrics import TrackingFigures
from link.runtime.observer import CycleRecord
from link.runtime.trace import TruthColumns, fill_trace

_NAN = math.nan
log = logging.getLogger("difftrack.bench")


class TruthSample(NamedTuple):
    """Where the robot really is, and how fast its wheels really turn."""

    x1_m: float
    x2_m: float
    theta_rad: float
    wheel_left_radps: float
    wheel_right_radps: float


#: No truth known (yet): a deferred source during the run, or before its first record.
NO_TRUTH_SAMPLE = TruthSample(_NAN, _NAN, _NAN, _NAN, _NAN)


@runtime_checkable
class TruthSource(Protocol):
    """The true state of the robot, live or known only after the run.

    Attributes
    ----------
    deferred
        False: :meth:`truth_now` is the truth at the cycle being run (as of
        the port's newest ``sense``, before the cycle's command was applied).
        True: the truth is recorded elsewhere (an emulator in another
        process) and :meth:`truth_at` gives it after the port was closed.
    """

    deferred: bool

    def truth_now(self) -> TruthSample:
        """The truth at the newest sense (live sources)."""
        ...

    def truth_at(self, t_s: float) -> TruthSample:
        """The truth at loop time ``t_s`` (deferred sources, after the run)."""
        ...


class TruthRecorder:
    """The bench's truth as a runner observer (see the module docstring).

    Parameters
    ----------
    source
        The plant's truth.
    period_s
        The controller's period (the settling time of the ``tracking`` section).
    on_truth
        Handed each cycle's truth as it is known live (the run's recording,
        :meth:`link.runtime.recording.recorder.Recorder.note_truth`, an
        observer after this one); ``None``: nobody.
    """

    knows_truth = True
    outputs: tuple[str, ...] = ()

    def __init__(self, source: TruthSource, period_s: float, *,
                 on_truth: Callable[[TruthColumns], None] | None = None) -> None:
        self.source = source
        self.period_s = period_s
        self._on_truth = on_truth
        #: Position, cross-track and heading errors of the true pose, over the tracked steps.
        self.figures = TrackingFigures()
        self._t_first: float | None = None  # loop time of the run's first cycle
        self._reference: Reference | None = None  # the reference of the newest cycle

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """The truth at this cycle and the errors against its reference step (deferred: ``None``, later)."""
        st = cycle.status
        if self._t_first is None:
            self._t_first = st.t_s  # t_run 0: the first cycle
        self._reference = cycle.reference
        if self.source.deferred:
            return None
        truth = self.source.truth_now()
        pe = ct = _NAN
        if st.ref_k >= 0:  # this cycle was tracked
            pe = math.hypot(truth.x1_m - st.x1d_m, truth.x2_m - st.x2d_m)
            ct = cycle.reference.cross_track_error(truth.x1_m, truth.x2_m, st.ref_k)
            self.figures.add(pe, ct, truth.theta_rad - st.thetad_rad)
        columns = TruthColumns(truth.x1_m, truth.x2_m, truth.theta_rad, truth.wheel_left_radps,
                               truth.wheel_right_radps, pe, ct)
        if self._on_truth is not None:
            self._on_truth(columns)
        return columns

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """A deferred truth filled into the trace; the report's ``tracking``: the true figures."""
        if self.source.deferred and self._reference is not None:
            self._fill(trace_path, self._reference)
        return {"tracking": self.figures.section(self.period_s)}

    def _fill(self, trace_path: Path, reference: Reference) -> None:
        """Deferred truth (an emulator in another process): fill the streamed rows in, in place."""
        truth_at, figures, t_first = self.source.truth_at, self.figures, self._t_first or 0.0

        def fill(cells: dict[str, str]) -> dict[str, object]:
            truth = truth_at(float(cells["t_s"]) + t_first)
            pe = ct = _NAN
            ref_k = int(cells["ref_k"])
            if ref_k >= 0:  # this cycle was tracked
                pe = math.hypot(truth.x1_m - float(cells["x1d_m"]), truth.x2_m - float(cells["x2d_m"]))
                ct = reference.cross_track_error(truth.x1_m, truth.x2_m, ref_k)
                figures.add(pe, ct, truth.theta_rad - float(cells["thetad_rad"]))
            return TruthColumns(truth.x1_m, truth.x2_m, truth.theta_rad, truth.wheel_left_radps,
                                truth.wheel_right_radps, pe, ct)._asdict()

        try:
            fill_trace(trace_path, fill)
        except (OSError, ValueError) as exc:
            log.error("trace.csv: the truth could not be filled in (%s); the rows stay as streamed", exc)
