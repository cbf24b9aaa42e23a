"""What the fusion takes and what it says back: external poses, the geometry, verdicts and counts.

:class:`PoseMeasurement` is what every pose source hands the loop (on the
robot's frame and clock); :class:`Geometry` the wheel radii and track width
with their uncertainty; :class:`FusionOutcome` the verdict on one
measurement (pose or gyro), :class:`FusionCounts` the running totals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Geometry:
    """Wheel radii and track width with their standard deviations (``0`` where they are not learnt)."""

    wheel_radius_left_m: float
    wheel_radius_right_m: float
    track_width_m: float
    sigma_left_m: float = 0.0
    sigma_right_m: float = 0.0
    sigma_track_m: float = 0.0


@dataclass(frozen=True, slots=True)
class PoseMeasurement:
    """An external pose at a time on the robot's clock.

    Attributes
    ----------
    t_s
        When the pose was true, on the robot's clock (after any source-clock mapping).
    x1_m, x2_m, theta_rad
        The pose; ``theta_rad`` ``None`` when the source gives no heading.
    var_x1_m2, cov_x1x2_m2, var_x2_m2
        Position covariance.
    var_theta_rad2
        Heading variance (ignored when ``theta_rad`` is ``None``).
    """

    t_s: float
    x1_m: float
    x2_m: float
    theta_rad: float | None
    var_x1_m2: float
    cov_x1x2_m2: float
    var_x2_m2: float
    var_theta_rad2: float = 0.0

    def finite(self) -> bool:
        """Whether every value that will be used is finite, and the variances positive."""
        vals: tuple[float, ...] = (self.t_s, self.x1_m, self.x2_m, self.var_x1_m2, self.cov_x1x2_m2, self.var_x2_m2)
        if self.theta_rad is not None:
            vals += (self.theta_rad, self.var_theta_rad2)
        if not all(map(math.isfinite, vals)):
            return False
        det = self.var_x1_m2 * self.var_x2_m2 - self.cov_x1x2_m2 ** 2
        return self.var_x1_m2 > 0 and self.var_x2_m2 > 0 and det > 0 and (
            self.theta_rad is None or self.var_theta_rad2 > 0)


#: What became of a measurement.
FUSED = "fused"
REJECTED = "rejected"     # failed the innovation gate
TOO_OLD = "too_old"       # older than the history
INVALID = "invalid"       # non-finite or a covariance that is not one


@dataclass(frozen=True, slots=True)
class FusionOutcome:
    """The verdict on one measurement, with its innovation (NaN where not computed).

    For a gyro's heading increment the innovation is ``(NaN, NaN, dtheta)``.
    """

    verdict: str
    age_s: float
    innovation: tuple[float, float, float]
    nis: float
    correction: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(slots=True)
class FusionCounts:
    """Running totals of the measurements and their innovations.

    The ``gyro_*`` counts are the heading increments of a yaw-rate gyro
    (:mod:`firmware_model.fusion.gyro`): fused, rejected by the gate, and the
    restarts of its interval (a gap in the samples, or the first sample).
    """

    fused: int = 0
    rejected: int = 0
    too_old: int = 0
    invalid: int = 0
    late: int = 0
    nis_sum: float = 0.0
    innovation_sq_sum_m2: float = 0.0
    max_innovation_m: float = 0.0
    gyro_fused: int = 0
    gyro_rejected: int = 0
    gyro_restarts: int = 0
    gyro_nis_sum: float = 0.0
