"""The emulated robot's yaw-rate gyro: a flight-controller board's HIGHRES_IMU, with noise, bias and bias drift.

:class:`GyroModel` samples at ``k / rate_hz`` on the emulator's clock. Each
sample reports the mean yaw rate over its interval (the true heading's
change since the previous sample over the interval: what a MEMS gyro's
decimation filter delivers), plus the bias, plus white noise of
``noise_density`` (a sample's sigma is ``noise_density * sqrt(rate_hz)``).
The bias starts at ``bias_radps`` and walks: each interval adds a normal
step of ``bias_walk * sqrt(dt)``. The sign is the robot's: ``zgyro`` of the
FRD body frame (z down), which turns the heading from north towards east.

Repeatable bit for bit: one :class:`random.Random` seeded from the run's
seed draws, for every sample in order, the bias step and the noise.

On the emulator's time grid it is a :class:`GyroSensor` (samples taken at
their ticks, handed on ``latency_s`` later); an emulator in its own process
sends them as HIGHRES_IMU (:class:`MavlinkImuSender`).
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hil_sim.emulator.sensor_config import EmulatorImuConfig


@dataclass(frozen=True, slots=True)
class GyroSample:
    """One sample: its time (emulator clock, the interval's end), ``zgyro`` (rad/s) and when it arrives."""

    t_s: float
    zgyro_radps: float
    due_s: float
    true_rate_radps: float
    bias_radps: float


class GyroModel:
    """The gyro (module docstring). Call :meth:`sample` at each :attr:`next_time_s` with the true heading then.

    Parameters
    ----------
    config
        The ``[emulator_imu]`` section.
    seed
        Seeds the noise and the bias's walk.
    """

    def __init__(self, config: EmulatorImuConfig, seed: int = 0) -> None:
        self.config = config
        self._rng = random.Random(seed)
        self._k = 0
        self._theta: float | None = None
        self.bias_radps = config.bias_radps
        self._sigma = config.noise_density * math.sqrt(config.rate_hz)

    @property
    def next_time_s(self) -> float:
        """The time of the next sample."""
        return self._k / self.config.rate_hz

    def sample(self, theta_rad: float) -> GyroSample:
        """The sample at :attr:`next_time_s` of a robot whose true heading is ``theta_rad`` then."""
        cfg = self.config
        t = self.next_time_s
        self._k += 1
        dt = 1.0 / cfg.rate_hz
        step = self._rng.gauss(0.0, 1.0) * cfg.bias_walk * math.sqrt(dt)
        noise = self._rng.gauss(0.0, 1.0) * self._sigma
        true_rate = 0.0 if self._theta is None else (theta_rad - self._theta) / dt
        self._theta = theta_rad
        self.bias_radps += step
        return GyroSample(t, true_rate + self.bias_radps + noise, t + cfg.latency_s, true_rate, self.bias_radps)


class GyroSensor:
    """The gyro on the emulator's time grid: samples at their ticks, handed to ``deliver`` when due.

    The emulator core calls :meth:`on_time` at every :meth:`next_time_s`
    with the true pose then (:meth:`hil_sim.emulator.core.EmulatorCore.attach`).
    """

    def __init__(self, model: GyroModel, deliver: Callable[[GyroSample], None]) -> None:
        self.model = model
        self.deliver = deliver
        self._pending: deque[GyroSample] = deque()

    def next_time_s(self) -> float:
        """When the sensor next has something to do."""
        due = self._pending[0].due_s if self._pending else math.inf
        return min(self.model.next_time_s, due)

    def on_time(self, t_s: float, pose: tuple[float, float, float]) -> None:
        """Take the samples due by ``t_s`` with the heading now; hand on those due."""
        m = self.model
        while m.next_time_s <= t_s + 1e-9:
            self._pending.append(m.sample(pose[2]))
        while self._pending and self._pending[0].due_s <= t_s + 1e-9:
            self.deliver(self._pending.popleft())


class MavlinkImuSender:
    """Each sample as HIGHRES_IMU (``time_usec`` the emulator's time since it started) to a pymavlink url.

    Parameters
    ----------
    url
        Where the robot's ``[imu] url`` listens (``udpout:127.0.0.1:PORT``).
    system_id
        The board's MAVLink system id.
    """

    def __init__(self, url: str, system_id: int = 1) -> None:
        from pymavlink import mavutil  # type: ignore[import-untyped]

        self._conn: Any = mavutil.mavlink_connection(url, source_system=system_id, source_component=1)
        self.sent = 0
        self.errors = 0

    def send(self, sample: GyroSample) -> None:
        """Send one sample (a failure is counted, never raised: the robot may not be up yet)."""
        try:
            self._conn.mav.highres_imu_send(int(round(sample.t_s * 1e6)), 0.0, 0.0, -9.81, 0.0, 0.0,
                                            sample.zgyro_radps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0b111000)
            self.sent += 1
        except OSError:
            self.errors += 1

    def close(self) -> None:
        """Close the link."""
        self._conn.close()
