"""The bench's figures of a run that a robot cannot have: how rough its commands were, how right its geometry.

Two of the runner's observers (:mod:`link.runtime.observer`), added by the
harness to every run, each a section of ``report.json`` for the studies
(``sweeps/localisation.toml``):

- :class:`CommandFigures` (``commands``): the wheel commands' second
  difference ``|c[k+1] - 2 c[k] + c[k-1]|`` (rad/s, either wheel) over the
  cycles that tracked the reference from ``after_s`` on (the start's re-join
  left out): p50, p99, max; and the p99 again over the differences whose
  three commands share one law (``..._one_law``): the paper's controller
  switches between its full and its compensated law (Eq. (17)), and each
  switch is a step of its own that dominates the p99 of a 60 s run. A
  correction stepped into the pose shows in both;
- :class:`GeometryError` (``geometry_error``, with ``[localisation]`` on):
  the geometry the fusion learnt over the true one, less 1: each wheel's
  radius against its *rolling* radius (the emulated radius times ``1 -
  slip_ratio``: what the wheel's turning moves the robot by, and all an
  external pose can tell), the track width against the emulated one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from firmware_model.estimate import EncoderEstimate
from hil_sim.run_config import RunConfig
from link.runtime.observer import CycleRecord
from link.runtime.timing import percentile
from link.runtime.trace import TruthColumns

#: The start's re-join (from 0.1 m off the path) is left out of the command figures.
AFTER_S = 5.0


class CommandFigures:
    """The wheel commands' second difference (see the module docstring)."""

    knows_truth = False
    outputs: tuple[str, ...] = ()

    def __init__(self, after_s: float = AFTER_S) -> None:
        self.after_s = after_s
        self._last: list[tuple[float, float]] = []
        self._laws: list[str] = []
        self._d2: list[float] = []
        self._d2_one_law: list[float] = []

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """Note the cycle's command when it tracked the reference (a gap restarts the differences)."""
        st = cycle.status
        cmd = (st.wheel_left_cmd_radps, st.wheel_right_cmd_radps)
        if cycle.t_run_s < self.after_s or st.ref_k < 0 or not all(map(math.isfinite, cmd)):
            self._last, self._laws = [], []
            return None
        last = self._last
        last.append(cmd)
        self._laws.append(st.law)
        if len(last) == 3:
            a, b, c = last
            d2 = [abs(a[i] - 2.0 * b[i] + c[i]) for i in (0, 1)]
            self._d2 += d2
            if len(set(self._laws)) == 1:
                self._d2_one_law += d2
            last.pop(0)
            self._laws.pop(0)
        return None

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """``{"commands": ...}``: p50, p99 and max of the second difference, and how many."""
        d2 = self._d2
        return {"commands": {"second_difference_p50_radps": percentile(d2, 50.0),
                             "second_difference_p99_radps": percentile(d2, 99.0),
                             "second_difference_max_radps": max(d2) if d2 else None,
                             "second_difference_p99_one_law_radps": percentile(self._d2_one_law, 99.0),
                             "second_differences": len(d2), "after_s": self.after_s}}


class GeometryError:
    """The learnt geometry against the true one (see the module docstring).

    Parameters
    ----------
    config
        The run's configuration (the nominal geometry and the emulator's true one).
    estimate
        The loop's estimate phase (its fusion's geometry at the end).
    emulated
        The plant is the emulator (its ``[emulator]`` geometry is true); false:
        the exact plant, whose geometry is the nominal one.
    """

    knows_truth = False
    outputs: tuple[str, ...] = ()

    def __init__(self, config: RunConfig, estimate: EncoderEstimate, *, emulated: bool) -> None:
        self.estimate = estimate
        left, right = config.robot.radii_m
        emu = config.emulator
        if emulated:
            left *= emu.wheel_radius_scale[0] * (1.0 - emu.slip_ratio[0])
            right *= emu.wheel_radius_scale[1] * (1.0 - emu.slip_ratio[1])
        track = config.robot.track_width_m * (emu.track_width_scale if emulated else 1.0)
        self.truth = (left, right, track)

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """Nothing per cycle."""
        return None

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """``{"geometry_error": ...}`` (learnt / true - 1, and the largest of the radii's in magnitude)."""
        g = self.estimate.geometry()
        if g is None:
            return {}
        left, right, track = self.truth
        e_left, e_right = g.wheel_radius_left_m / left - 1.0, g.wheel_radius_right_m / right - 1.0
        return {"geometry_error": {"wheel_radius_left": e_left, "wheel_radius_right": e_right,
                                   "wheel_radius_worst": max(abs(e_left), abs(e_right)),
                                   "track_width": g.track_width_m / track - 1.0,
                                   "track_width_abs": abs(g.track_width_m / track - 1.0)}}
