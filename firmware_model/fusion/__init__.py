"""Where the robot really is: wheel odometry fused with an external pose, the geometry learnt on the way.

- :mod:`~firmware_model.fusion.motion`: the process model (the odometry's exact arc with a
  radius per wheel and the track width as states) and its Jacobians;
- :mod:`~firmware_model.fusion.filter`: :class:`PoseFusion`, the extended Kalman filter
  (late measurements fused at their stamp and replayed, innovation gate, geometry states),
  its history (:mod:`~firmware_model.fusion.history`), covariance in plain floats
  (:mod:`~firmware_model.fusion.covariance`), updates (:mod:`~firmware_model.fusion.update`),
  inputs and verdicts (:mod:`~firmware_model.fusion.measurements`), tuning
  (:mod:`~firmware_model.fusion.tuning`);
- :mod:`~firmware_model.fusion.gyro`: a yaw-rate gyro's samples, their integral, and the
  heading increment fused with the gyro's bias as a state (stochastic cloning);
- :mod:`~firmware_model.fusion.output`: :class:`BlendedPose`, the corrections let into the
  controller's pose smoothly;
- :mod:`~firmware_model.fusion.source_clock`: :class:`SourceClock`, a source's stamps on the
  robot's clock.
"""

from firmware_model.fusion.filter import (
    FUSED,
    INVALID,
    REJECTED,
    TOO_OLD,
    FusionCounts,
    FusionOutcome,
    FusionTuning,
    Geometry,
    GyroTuning,
    PoseFusion,
    PoseMeasurement,
)
from firmware_model.fusion.gyro import YawRateSample
from firmware_model.fusion.output import BlendedPose
from firmware_model.fusion.source_clock import SourceClock

__all__ = ["FUSED", "INVALID", "REJECTED", "TOO_OLD", "BlendedPose", "FusionCounts", "FusionOutcome",
           "FusionTuning", "Geometry", "GyroTuning", "PoseFusion", "PoseMeasurement", "SourceClock",
           "YawRateSample"]
