"""The runner's observer hook: what may watch each cycle of a run, and what it is handed.

The runner (:class:`~link.runtime.runner.Runner`) runs the cycle's phases
(sense, the ground station and operator, the firmware step, act) and then
hands each of its observers the cycle, frozen (:class:`CycleRecord`); at the
run's end (the drives stopped, the port closed, ``trace.csv`` closed) it asks
each for its sections of ``report.json``. A robot runs with none. The bench
adds the truth through it (:class:`hil_sim.truth.TruthRecorder`: where the
robot really was, the errors against it, the report's ``tracking``); an
estimator, a recorder (MCAP), a live view hang on it the same way.

An observer runs inside the cycle, after the drives were commanded: what it
does costs the next cycle's time, and an exception it raises ends the run
as any other in a cycle does (the drives stopped first).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple, Protocol

from firmware_model.loop import LoopOutputs
from firmware_model.reference import Reference
from firmware_model.status import StatusRecord
from link.runtime.ports import Feedback
from link.runtime.trace import TruthColumns


class CycleRecord(NamedTuple):
    """One cycle as the runner ran it, frozen: what an observer is handed.

    Attributes
    ----------
    t_run_s
        Time from the run's first cycle (the trace's ``t_s``); the loop's own
        clock is ``status.t_s``.
    outputs
        The firmware loop's outputs: the drive action and wheel command sent,
        the supervisor's events, the status record.
    feedback
        The (left, right) drive feedback the cycle read.
    reference
        The reference ``status.ref_k`` indexes (the loop's, after the step: a
        mission installed during the run is its own).
    position_error_est_m, cross_track_error_est_m
        The firmware's own errors, from its estimate, as the trace has them
        (NaN when nothing was tracked), computed once by the runner for the
        trace and its figures and handed on (a recorder needs them too).
    """

    t_run_s: float
    outputs: LoopOutputs
    feedback: Feedback
    reference: Reference
    position_error_est_m: float = math.nan
    cross_track_error_est_m: float = math.nan

    @property
    def status(self) -> StatusRecord:
        """The cycle's frozen status record (``outputs.status``)."""
        return self.outputs.status


class CycleObserver(Protocol):
    """What the runner calls once per cycle, and once at the run's end.

    Attributes
    ----------
    knows_truth
        True: :meth:`on_cycle` gives where the robot really was (live, or
        filled in at :meth:`on_end`): the run's errors are true, not the
        firmware's estimate (the progress line says which).
    outputs
        Files the observer writes into the run directory, for the report's
        list of outputs.
    """

    knows_truth: bool
    outputs: tuple[str, ...]

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """See one cycle; return the trace's truth columns for it if known now, else ``None``."""
        ...

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """The run ended (``trace_path`` closed): finish, and return this observer's report sections.

        A section named as one the runner writes (``tracking``) replaces it
        in place; any other is added after the runner's own.
        """
        ...
