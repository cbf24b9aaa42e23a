"""What the improved controller derives from a whole reference: prepared beside the loop, adopted at O(1).

Its nominal speed and, with time scaling, the clock's rate caps
(:func:`~firmware_model.improvements.clock.feedforward_rate_caps`: a
backward pass over every sample, 0.24 s for a 160,000-step mission at
T = 0.05 s). :class:`RateCapsPreparation` is the
:class:`~firmware_model.controller_api.PreparesReferences` side of
:class:`~firmware_model.improvements.improved.ImprovedPaperController`.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import cast

from firmware_model.controller_api import PreparedReference
from firmware_model.improvements.clock import feedforward_rate_caps
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig


class RateCapsPreparation:
    """Prepare (:meth:`prepare`), hold (:attr:`prepared`) and adopt (:meth:`adopt`) a reference's caps."""

    robot: RobotConfig | None
    time_scaling: bool
    margin: float
    _prepared: PreparedReference | None
    _ref: Reference | None
    _v_nominal: float
    _caps: list[float]
    _dr: float

    @property
    def prepare_key(self) -> Hashable:
        """What :meth:`prepare` depends on: time scaling, the margin, the robot's geometry and limits."""
        robot = self.robot
        if not self.time_scaling or robot is None:
            return ("nominal speed",)
        return ("rate caps", self.margin, robot.wheel_radius_m, robot.track_width_m, robot.max_wheel_speed_radps,
                robot.max_wheel_accel_radps2)

    def prepare(self, reference: Reference) -> PreparedReference:
        """The reference's nominal speed and, with time scaling, its rate caps: O(n), reads only settings.

        (0.24 s for a 160,000-step mission at T = 0.05 s: made beside the
        loop, then :meth:`adopt`-ed between two cycles.)
        """
        v_nominal = max((abs(u) for u in reference.u1d), default=0.0)
        robot = self.robot
        caps, dr = [1.0], 1.0
        if self.time_scaling and robot is not None:
            caps, dr = feedforward_rate_caps(
                reference, robot.wheel_radius_m, robot.track_width_m, robot.max_wheel_speed_radps,
                robot.max_wheel_accel_radps2, self.margin)
        return PreparedReference(reference, self.prepare_key, (v_nominal, caps, dr))

    @property
    def prepared(self) -> PreparedReference | None:
        """What it holds derived now."""
        return self._prepared

    def adopt(self, prepared: PreparedReference) -> bool:
        """Take what :meth:`prepare` derived (from this controller or one of equal key), at O(1)."""
        if prepared.key != self.prepare_key:
            return False
        self._prepared = prepared
        self._ref = prepared.reference
        self._v_nominal, self._caps, self._dr = cast("tuple[float, list[float], float]", prepared.data)
        return True

    def _prepare(self, reference: Reference) -> None:
        """A reference nobody prepared: derived in this cycle (O(n); the loop's callers prepare it beside it)."""
        self.adopt(self.prepare(reference))
