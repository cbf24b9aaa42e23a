"""The robot's own sensors beside the wheels, built from its configuration: GPS through gpsd, a gyro.

``difftrack controller`` calls :func:`open_sensors` once: with ``[gnss]
enabled`` it starts a :class:`~link.gnss.gpsd_reader.GpsdReader` (a pose
source, and the ground station's GPS_RAW_INT), with ``[localisation] gyro``
a :class:`~link.imu.reader.MavlinkImuReader` (a yaw-rate source). The
runner owns and closes them. Neither reader's library (gpsdclient, the
board's pymavlink link) is loaded when its sensor is off.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from link.mavlink.gps_raw import GpsSource
from link.mavlink.mission import LocalOrigin
from link.runtime.ports import PoseSource, YawRateSource
from link.runtime.runtime_config import RuntimeConfig


@dataclass(frozen=True, slots=True)
class Sensors:
    """The sensor doors of a run, and where the ground station's GPS_RAW_INT comes from (``None``: no GPS)."""

    pose_sources: tuple[PoseSource, ...] = ()
    yaw_rate_sources: tuple[YawRateSource, ...] = ()
    gps: GpsSource | None = None

    def close(self) -> None:
        """Close every source (a run that did not start)."""
        for source in (*self.pose_sources, *self.yaw_rate_sources):
            source.close()


def open_sensors(config: RuntimeConfig, *, clock: Callable[[], float] = time.monotonic) -> Sensors:
    """Start the readers ``config`` asks for (see the module docstring); they connect on their own threads."""
    poses: list[PoseSource] = []
    rates: list[YawRateSource] = []
    gps: GpsSource | None = None
    if config.gnss.enabled:
        from link.gnss.gpsd_reader import GpsdReader

        m = config.mavlink
        reader = GpsdReader(config.gnss, LocalOrigin(m.origin_lat_deg, m.origin_lon_deg, m.origin_alt_m), clock=clock)
        reader.start()
        poses.append(reader)
        gps = reader.gps_raw
    if config.localisation.enabled and config.localisation.gyro:
        from link.imu.reader import MavlinkImuReader

        imu = MavlinkImuReader(config.imu, clock=clock)
        imu.start()
        rates.append(imu)
    return Sensors(tuple(poses), tuple(rates), gps)
