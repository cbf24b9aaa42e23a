"""The emulator's GNSS receiver and gyro as the robot's sensor doors, in this process.

With the emulator in this process (:class:`~hil_sim.plants.EmulatedPlant`,
lockstep or its thread) the receiver's epochs and the gyro's samples need no
gpsd and no socket to reach the robot: each is handed, at its due time, to
the robot's own conversion, so a lockstep run is the wall-clock path minus
the transport, bit for bit repeatable:

- :class:`EmulatedGnssSource` (a :class:`~link.runtime.ports.PoseSource`,
  ``name`` ``"gnss"``): each epoch's reports (the GST and TPV gpsd makes of
  its NMEA, :meth:`~hil_sim.emulator.gnss.GnssEpoch.reports`) through
  :class:`~link.gnss.fix.FixConverter` with the run's ``[gnss]`` settings,
  arrived at the epoch's due time;
- :class:`EmulatedImuSource` (a :class:`~link.runtime.ports.YawRateSource`,
  ``name`` ``"imu"``): each sample as the HIGHRES_IMU report it would be,
  through :class:`~link.imu.convert.ImuConverter` with the run's ``[imu]``
  settings.

:func:`emulated_sensors` attaches what ``[emulator_gnss]`` and
``[emulator_imu]`` switch on to an emulator, when the robot's side is on
(``[gnss] enabled``, ``[localisation] gyro``). An emulator in its own
process sends instead (:func:`network_sensors`): the NMEA to gpsd's UDP
source, HIGHRES_IMU to the robot's ``[imu]`` link.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Protocol

from firmware_model.fusion import PoseMeasurement
from firmware_model.fusion.gyro import YawRateSample
from hil_sim.emulator.core import Sensor
from hil_sim.emulator.gnss import GnssEpoch, GnssReceiver, GnssSensor, UdpNmeaSender
from hil_sim.emulator.imu import GyroModel, GyroSample, GyroSensor, MavlinkImuSender
from hil_sim.run_config import RunConfig
from link.gnss.fix import FixConverter, fix_report, gps_fix_type, gps_raw
from link.gnss.gnss_config import GnssConfig
from link.imu.convert import ImuConverter, ImuReport
from link.imu.imu_config import ImuConfig
from link.mavlink.gps_raw import GpsRaw
from link.mavlink.mission import LocalOrigin
from link.runtime.ports import PoseSource, YawRateSource
from link.runtime.sensors import Sensors

#: Seeds of the sensors, offset from the run's (the drives' noise keeps the run's own).
GNSS_SEED_OFFSET = 29_001
IMU_SEED_OFFSET = 29_002


class Emulator(Protocol):
    """What a sensor is attached to (:meth:`hil_sim.emulator.core.EmulatorCore.attach`)."""

    def attach(self, sensor: Sensor) -> None:
        """Run ``sensor`` on the emulator's time grid."""
        ...


class EmulatedGnssSource:
    """The emulated receiver's epochs through the robot's fix conversion (module docstring)."""

    name = "gnss"
    outputs: tuple[str, ...] = ()

    def __init__(self, config: GnssConfig, origin: LocalOrigin, utc_at_zero_s: float) -> None:
        self.converter = FixConverter(config, origin)
        self.epochs = 0
        self._utc0 = utc_at_zero_s
        self._queue: deque[GnssEpoch] = deque()
        self._lock = threading.Lock()   # an emulator thread delivers, the cycle drains

    def deliver(self, epoch: GnssEpoch) -> None:
        """The emulator's hand-over of an epoch at its due time."""
        with self._lock:
            self._queue.append(epoch)

    def drain(self, now_s: float) -> list[PoseMeasurement]:
        """The fixes delivered since the last call that passed the checks, oldest first."""
        with self._lock:
            epochs = list(self._queue)
            self._queue.clear()
        out: list[PoseMeasurement] = []
        for epoch in epochs:
            self.epochs += 1
            for report in epoch.reports():
                m = self.converter.take_report(report, epoch.due_s, self._utc0 + epoch.due_s, now_s)
                if m is not None:
                    out.append(m)
        return out

    def gps_raw(self) -> GpsRaw | None:
        """The newest report taken, for GPS_RAW_INT."""
        return gps_raw(self.converter)

    def report(self) -> dict[str, object]:
        """The epochs and the fixes' counts (the keys gpsd's reader has for its fixes)."""
        return {"epochs": self.epochs, **fix_report(self.converter.counts),
                "last_fix_type": gps_fix_type(self.converter.last_fix)}

    def close(self) -> None:
        """Nothing to release."""


class EmulatedImuSource:
    """The emulated gyro's samples through the robot's IMU conversion (module docstring)."""

    name = "imu"
    outputs: tuple[str, ...] = ()

    def __init__(self, config: ImuConfig, system_id: int) -> None:
        self.converter = ImuConverter(config)
        self.system_id = system_id
        self.samples = 0
        self._queue: deque[GyroSample] = deque()
        self._lock = threading.Lock()

    def deliver(self, sample: GyroSample) -> None:
        """The emulator's hand-over of a sample at its due time."""
        with self._lock:
            self._queue.append(sample)

    def drain(self, now_s: float) -> list[YawRateSample]:
        """The samples delivered since the last call that passed the checks, oldest first."""
        with self._lock:
            samples = list(self._queue)
            self._queue.clear()
        out: list[YawRateSample] = []
        message = self.converter.config.message
        for s in samples:
            self.samples += 1
            taken = self.converter.take(ImuReport(message, self.system_id, s.t_s, s.zgyro_radps), s.due_s)
            if taken is not None:
                out.append(taken)
        return out

    def report(self) -> dict[str, object]:
        """The samples and the conversion's counts."""
        return {"samples": self.samples, **self.converter.report()}

    def close(self) -> None:
        """Nothing to release."""


def emulated_sensors(config: RunConfig, emulator: Emulator) -> Sensors:
    """Attach the emulated receiver and gyro the configuration switches on; their sources for the runner."""
    poses: list[PoseSource] = []
    rates: list[YawRateSource] = []
    gps = None
    m = config.mavlink
    origin = LocalOrigin(m.origin_lat_deg, m.origin_lon_deg, m.origin_alt_m)
    if config.gnss.enabled and config.emulator_gnss.enabled:
        g = EmulatedGnssSource(config.gnss, origin, config.emulator_gnss.utc_at_zero_s)
        emulator.attach(GnssSensor(GnssReceiver(config.emulator_gnss, origin, config.seed + GNSS_SEED_OFFSET),
                                   g.deliver))
        poses.append(g)
        gps = g.gps_raw
    loc = config.localisation
    if loc.enabled and loc.gyro and config.emulator_imu.enabled:
        i = EmulatedImuSource(config.imu, config.emulator_imu.system_id)
        emulator.attach(GyroSensor(GyroModel(config.emulator_imu, config.seed + IMU_SEED_OFFSET), i.deliver))
        rates.append(i)
    return Sensors(tuple(poses), tuple(rates), gps)


class NetworkSensors:
    """The emulated receiver and gyro of an emulator in its own process, sending as the hardware does."""

    def __init__(self, config: RunConfig, emulator: Emulator) -> None:
        m = config.mavlink
        origin = LocalOrigin(m.origin_lat_deg, m.origin_lon_deg, m.origin_alt_m)
        self.nmea: UdpNmeaSender | None = None
        self.imu: MavlinkImuSender | None = None
        g, i = config.emulator_gnss, config.emulator_imu
        if g.enabled and g.udp_port is not None:
            self.nmea = UdpNmeaSender(g.udp_port)
            emulator.attach(GnssSensor(GnssReceiver(g, origin, config.seed + GNSS_SEED_OFFSET), self.nmea.send))
        if i.enabled and i.url is not None:
            self.imu = MavlinkImuSender(i.url, i.system_id)
            emulator.attach(GyroSensor(GyroModel(i, config.seed + IMU_SEED_OFFSET), self.imu.send))

    def summary(self) -> dict[str, object]:
        """What was sent, for the emulator's summary."""
        out: dict[str, object] = {}
        if self.nmea is not None:
            out["gnss_epochs_sent"], out["gnss_send_errors"] = self.nmea.sent, self.nmea.errors
        if self.imu is not None:
            out["imu_samples_sent"], out["imu_send_errors"] = self.imu.sent, self.imu.errors
        return out

    def close(self) -> None:
        """Close the sockets."""
        for sender in (self.nmea, self.imu):
            if sender is not None:
                sender.close()
