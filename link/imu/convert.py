"""A flight-controller board's IMU message to a yaw-rate sample on the robot's clock (pure).

:func:`report_of` takes what matters of a pymavlink message (its type, the
sending system, its time stamp, ``zgyro`` in rad/s); :class:`ImuConverter`
checks it and maps its stamp onto the robot's clock:

1. **Refusals**, each counted under its reason (:data:`REASONS`): another
   message than the configured one (``other_message``), another system
   (``other_system``), a non-finite rate or stamp (``not_finite``), a rate
   beyond ``max_rate_radps`` (``out_of_range``), a stamp not after the
   previous one (``not_newer``: a duplicate, or the board rebooted: the
   next one starts again).
2. **Sign**: the yaw rate is ``zgyro`` (FRD body frame: z down, a positive
   rate turns the heading from north towards east, as the local frame's
   ``theta``), ``-zgyro`` for a board mounted upside down.
3. **Time**: the board's stamp (HIGHRES_IMU's ``time_usec``, SCALED_IMU's
   ``time_boot_ms``) onto the robot's clock by jitter correction
   (:class:`~firmware_model.fusion.SourceClock`, less ``latency_s``),
   never later than its arrival. The sample is the mean rate over the
   interval that ends at that time (:class:`~firmware_model.fusion.gyro.YawRateSample`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from firmware_model.fusion import SourceClock
from firmware_model.fusion.gyro import YawRateSample
from link.imu.imu_config import ImuConfig

#: Every reason a message is refused, in the order the checks run.
REASONS = ("other_message", "other_system", "not_finite", "out_of_range", "not_newer")


@dataclass(frozen=True, slots=True)
class ImuReport:
    """The part of an IMU message the converter reads."""

    message: str
    system: int
    time_s: float
    zgyro_radps: float


def report_of(msg: Any) -> ImuReport | None:
    """The :class:`ImuReport` of a pymavlink message (``None``: not an IMU message)."""
    kind = msg.get_type()
    if kind == "HIGHRES_IMU":
        return ImuReport(kind, msg.get_srcSystem(), msg.time_usec * 1e-6, float(msg.zgyro))
    if kind in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        return ImuReport(kind, msg.get_srcSystem(), msg.time_boot_ms * 1e-3, msg.zgyro * 1e-3)
    return None


@dataclass(slots=True)
class ImuCounts:
    """What the converter saw: messages taken, refused by reason, and the clock's restarts."""

    taken: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))


class ImuConverter:
    """IMU reports in, yaw-rate samples on the robot's clock out (the module docstring's rules).

    Parameters
    ----------
    config
        The ``[imu]`` section.
    """

    def __init__(self, config: ImuConfig) -> None:
        self.config = config
        self.counts = ImuCounts()
        self.clock = SourceClock(offset_s=None, delay_s=config.latency_s)
        self._last_s: float | None = None
        self._sign = -1.0 if config.inverted else 1.0

    def _refusal(self, r: ImuReport) -> str | None:
        cfg = self.config
        checks: tuple[tuple[str, bool], ...] = (
            ("other_message", r.message != cfg.message),
            ("other_system", cfg.source_system is not None and r.system != cfg.source_system),
            ("not_finite", not (math.isfinite(r.time_s) and math.isfinite(r.zgyro_radps))),
            ("out_of_range", not abs(r.zgyro_radps) <= cfg.max_rate_radps),
            ("not_newer", self._last_s is not None and r.time_s <= self._last_s),
        )
        for reason, refused in checks:
            if refused:
                return reason
        return None

    def take(self, report: ImuReport, arrival_s: float) -> YawRateSample | None:
        """One report received at robot time ``arrival_s``: its sample, or ``None`` (refused and counted)."""
        reason = self._refusal(report)
        if reason is not None:
            self.counts.refused[reason] += 1
            if reason == "not_newer":
                self._last_s = None   # a board that rebooted counts from 0 again: take the next one
            return None
        self._last_s = report.time_s
        self.counts.taken += 1
        return YawRateSample(self.clock.to_robot(report.time_s, arrival_s), self._sign * report.zgyro_radps)

    def report(self) -> dict[str, object]:
        """The counts, for ``report.json``."""
        return {"taken": self.counts.taken, "refused": dict(self.counts.refused),
                "clock_restarts": self.clock.restarts}
