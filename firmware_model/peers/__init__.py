"""Peer tracking controllers, behind the same interface as the paper's.

Selected with ``controller.law`` (:func:`firmware_model.controller_api.make_controller`):

``"kanayama"``
    :class:`~firmware_model.peers.kanayama.KanayamaController`: Kanayama,
    Kimura, Miyazaki and Noguchi (1990), a stable tracking control method
    for an autonomous mobile robot (posture error in the robot's frame).
``"pure_pursuit"``
    :class:`~firmware_model.peers.pure_pursuit.PurePursuitController`:
    Coulter (1992), with a speed-scaled look-ahead distance and an
    along-track speed term to keep to the reference's timing.
``"dfl"``
    :class:`~firmware_model.peers.dfl.DflController`: dynamic feedback
    linearisation designed in continuous time (De Luca, Oriolo and
    Vendittelli, 2000) and run with a zero-order hold at the period T,
    the "design in continuous time, then sample" approach the paper argues
    against.

Gains and how they were tuned: ``docs/controllers.md``. Every peer counts
its steps in ``steps_full`` (it has one law) so that ``steps_full +
steps_complementary + fallbacks`` is still the number of steps, and reports
the paper's output errors (:func:`~firmware_model.controller_api.paper_output_errors`)
so that traces of every controller carry the same columns.
"""

from __future__ import annotations

import math

from firmware_model.controller_api import ControllerCounters, ControlOutput, paper_output_errors
from firmware_model.reference import Reference

__all__ = ["PeerBase"]


class PeerBase:
    """Shared bookkeeping of the peers: counters, previous heading, safe output."""

    name = "peer"

    def __init__(self) -> None:
        self._steps = 0
        self._fallbacks = 0
        self._clamps = 0
        self._prev_theta = 0.0

    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Start afresh at rest; zero the counters."""
        self._steps = 0
        self._fallbacks = 0
        self._clamps = 0
        self._prev_theta = theta_rad if math.isfinite(theta_rad) else 0.0

    def counters(self) -> ControllerCounters:
        """Counters since the last reset (every good step in ``steps_full``)."""
        return ControllerCounters(0, self._steps, 0, self._fallbacks, self._clamps)

    def applied(self, u1_mps: float, u2_radps: float) -> None:
        """Memoryless by default: nothing to do."""

    def _index(self, k: int, reference: Reference, ahead: int = 1) -> int:
        """Sample index of step k, clamped so that ``ahead`` more samples exist."""
        i = k - reference.k_min
        last = len(reference.thd) - 1 - ahead
        if i < 0 or i > last:
            self._clamps += 1
            i = min(max(i, 0), last)
        return i

    def _emit(self, k: int, u1: float, u2: float, x1: float, x2: float, th: float,
              reference: Reference) -> ControlOutput:
        """The output with the paper's errors attached; the safe command if not finite."""
        e1, e2, e3 = paper_output_errors(k, x1, x2, th, self._prev_theta, reference)
        self._prev_theta = th
        fin = math.isfinite
        if not (fin(u1) and fin(u2)):
            self._fallbacks += 1
            return ControlOutput(0.0, 0.0, self.name, 0.0, 0.0, 0.0, True)
        self._steps += 1
        return ControlOutput(u1, u2, self.name, e1 if fin(e1) else 0.0, e2 if fin(e2) else 0.0,
                             e3 if fin(e3) else 0.0, False)

    def _bad_pose(self) -> ControlOutput:
        self._fallbacks += 1
        return ControlOutput(0.0, 0.0, self.name, 0.0, 0.0, 0.0, True)
