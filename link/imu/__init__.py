"""A yaw-rate gyro for the robot: a flight-controller board's IMU messages over MAVLink.

- :mod:`~link.imu.imu_config`: :class:`ImuConfig` (``[imu]``), where the board is and which message;
- :mod:`~link.imu.convert`: a received message to a
  :class:`~firmware_model.fusion.gyro.YawRateSample` on the robot's clock (pure);
- :mod:`~link.imu.reader`: :class:`MavlinkImuReader`, the reader thread and the per-cycle
  :meth:`~MavlinkImuReader.drain` (the runner's yaw-rate source).

Why MAVLink from a flight controller, not a CAN IMU frame, is said in
``docs/deploy.md`` ("The gyro").
"""

from link.imu.convert import REASONS, ImuConverter, ImuReport, report_of
from link.imu.imu_config import IMU_MESSAGES, ImuConfig

__all__ = ["IMU_MESSAGES", "REASONS", "ImuConfig", "ImuConverter", "ImuReport", "report_of"]
