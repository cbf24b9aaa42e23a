"""Configuration of the yaw-rate gyro's link (TOML ``[imu]``): a flight-controller board over MAVLink.

Read when ``[localisation] gyro`` is on: ``difftrack controller`` opens
``url`` with pymavlink (a serial device, or a UDP or TCP endpoint), asks the
board to stream ``message`` at ``request_rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL)
and hands each sample's yaw rate to the fusion through the runner's
yaw-rate door (:class:`link.imu.reader.MavlinkImuReader`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting

#: The messages a board's gyro comes in: HIGHRES_IMU (PX4; float rad/s, us stamps) or SCALED_IMU[2|3]
#: (ArduPilot's RAW_SENSORS stream; mrad/s, ms stamps).
IMU_MESSAGES = ("HIGHRES_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")


@dataclass(frozen=True, slots=True)
class ImuConfig(Section):
    """Where the flight-controller board is, which of its messages carries the gyro, how it is mounted."""

    url: str = setting(
        "udpin:127.0.0.1:14570",
        doc="The board's MAVLink link, as pymavlink opens it: a serial device (`/dev/serial/by-id/...`, with "
            "`baud`), `udpin:127.0.0.1:PORT` (listen; the bench's emulator sends there) or `tcp:HOST:PORT`.")
    baud: int = setting(115200, lo=1200, hi=12_000_000, unit="bit/s", doc="Serial baud rate (a serial `url` only).")
    message: str = setting(
        "HIGHRES_IMU", choices=IMU_MESSAGES,
        doc="The message whose `zgyro` is the yaw rate: `HIGHRES_IMU` (PX4, float rad/s) or `SCALED_IMU`, "
            "`SCALED_IMU2`, `SCALED_IMU3` (ArduPilot, mrad/s).")
    source_system: int | None = setting(
        None, lo=1, hi=255, none_means="any system", doc="Take the message from this MAVLink system id only.")
    inverted: bool = setting(
        False, doc="The board is mounted upside down (its z axis up): the yaw rate is -zgyro instead of zgyro "
                   "(FRD body frame, z down, the heading's sense in the local NED frame).")
    latency_s: float = setting(
        0.003, unit="s", lo=0.0, hi=1.0,
        doc="The fastest time from a sample to its message reaching the reader (the board's clock is mapped onto "
            "the robot's by jitter correction, less this). Measure it: the fusion is sensitive to a wrong one "
            "(docs/deploy.md, the gyro).")
    max_rate_radps: float = setting(
        35.0, unit="rad/s", lo=0.1, hi=1000.0,
        doc="A yaw rate larger than this is refused (a saturated or broken gyro; 2000 deg/s is 34.9 rad/s).")
    request_rate_hz: float | None = setting(
        100.0, unit="Hz", lo=1.0, hi=1000.0, none_means="the board's own configuration",
        doc="Ask the board to stream `message` at this rate (MAV_CMD_SET_MESSAGE_INTERVAL), again until samples "
            "come.")
    queue_max: int = setting(
        512, lo=1, hi=100_000, doc="Messages held between two cycles; past it the oldest are dropped and counted.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("url", "must be a device path or a pymavlink url", lambda c: bool(c.url.strip())),
    )
