"""The runner's doors to the world: the drives it commands, and where external poses come from.

:class:`DriveIO` is what the runner (:mod:`link.runtime.runner`) calls once
per cycle, in this order: :meth:`~DriveIO.sense` (the newest feedback of
the (left, right) drives, taken without blocking), then
:meth:`~DriveIO.act` (what the supervisor decided, sent). On a robot it is
:class:`~link.runtime.bus_drives.BusDrives`, the CANSimple drive client on a
python-can bus; the bench hands the same runner its own ports (the exact
plant, the emulator in-process or in another process), which is how the
code a robot runs is the code the bench tests. :class:`PoseSource` is the
door external poses come in by (a companion computer's visual odometry over
MAVLink, a GPS receiver through gpsd): the runner drains each once a cycle;
:class:`YawRateSource` the door of a yaw-rate gyro's samples (a
flight-controller board's IMU messages), drained the same way.

What a robot does not have (where the robot really is: an emulator's state,
or a motion-capture system) is not a door of the runner's: the bench adds it
through the runner's observer hook (:mod:`link.runtime.observer`,
:mod:`hil_sim.truth`).
"""

from __future__ import annotations

from typing import Protocol

from firmware_model.feedback import DriveFeedback
from firmware_model.fusion.filter import PoseMeasurement
from firmware_model.fusion.gyro import YawRateSample
from firmware_model.supervisor_io import DriveAction

Feedback = tuple[DriveFeedback, DriveFeedback]
"""Feedback of the (left, right) drives."""


class DriveIO(Protocol):
    """The robot's two wheel drives, however they are reached.

    Attributes
    ----------
    outputs
        Files the port writes into the run directory (``can.log`` ...), for
        the report's list of outputs.
    """

    outputs: tuple[str, ...]

    def start(self, t0_s: float) -> None:
        """Wall time: start whatever runs beside the loop, its time 0 at ``t0_s``."""
        ...

    def wait_ready(self, timeout_s: float) -> bool:
        """Wall time: wait until both drives are heard; False on time-out."""
        ...

    def sense(self, now_s: float) -> Feedback:
        """The newest feedback at ``now_s``, without blocking."""
        ...

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided: arming, setpoints, disarm, e-stop."""
        ...

    def report(self) -> dict[str, object]:
        """The port's sections of ``report.json`` (``can`` counters ...)."""
        ...

    def command_intervals_s(self) -> list[float] | None:
        """Intervals between setpoints as the drives received them, where that is known."""
        ...

    def watchdog_trips(self) -> int | None:
        """Watchdog expiries of the drives, where that is known."""
        ...

    def close(self) -> None:
        """Release the bus and flush what was logged; idempotent."""
        ...


class Source(Protocol):
    """What every sensor door has: a name in the report, its files, its counters, and a close."""

    name: str
    outputs: tuple[str, ...]

    def report(self) -> dict[str, object]:
        """The source's counters (received, refused and why), for ``report.json``'s ``localisation``."""
        ...

    def close(self) -> None:
        """Release the source (sockets, threads); idempotent."""
        ...


class YawRateSource(Source, Protocol):
    """Where a yaw-rate gyro's samples come from (a flight-controller board over MAVLink, the bench's emulator).

    Drained by the runner once per cycle like a :class:`PoseSource`; the
    samples go to the loop (:attr:`firmware_model.loop.LoopInputs.yaw_rates`),
    which fuses them when ``[localisation] gyro`` is on. Each is a
    :class:`~firmware_model.fusion.gyro.YawRateSample` on the robot's clock.
    """

    def drain(self, now_s: float) -> list[YawRateSample]:
        """The samples that arrived since the last call (oldest first), on the robot's clock."""
        ...


class PoseSource(Protocol):
    """Where external poses come from (a companion computer over MAVLink, gpsd, motion capture).

    The runner drains every source once per cycle, before the loop steps,
    without blocking, and hands what arrived to the loop
    (:attr:`firmware_model.loop.LoopInputs.external_poses`), which fuses it
    when ``[localisation]`` is on. A source converts its own frame, units and
    clock once, at this door: each measurement is a
    :class:`~firmware_model.fusion.filter.PoseMeasurement` on the robot's
    frame and clock. Bad input never raises here: the source counts and
    drops it, and says so in :meth:`report`.

    Attributes
    ----------
    name
        The source's name in the report (``"mavlink"``, ``"gpsd"``).
    outputs
        Files the source writes into the run directory.
    """

    name: str
    outputs: tuple[str, ...]

    def drain(self, now_s: float) -> list[PoseMeasurement]:
        """The measurements that arrived since the last call (oldest first), on the robot's clock."""
        ...

    def report(self) -> dict[str, object]:
        """The source's counters (received, refused and why), for ``report.json``'s ``localisation``."""
        ...

    def close(self) -> None:
        """Release the source (sockets, threads); idempotent."""
        ...
