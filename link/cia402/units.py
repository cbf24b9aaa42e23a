"""Units at the CiA 402 boundary, converted once: the drive's integers to the wheel's SI and back.

A CiA 402 drive speaks integers: position actual (0x6064) in encoder
increments, velocity actual (0x606C) and target velocity (0x60FF) in its
velocity unit, all at the motor shaft. The loop speaks rad and rad/s at the
wheel. With ``c`` increments per motor revolution, gear ratio ``g`` (motor
revolutions per wheel revolution) and direction ``d`` (+1 or -1, wheel
forward to motor positive):

- wheel angle rad = d * counts * 2 pi / (c g)
- motor rev/s = d * wheel rad/s * g / (2 pi); in the velocity unit that is
  rev/s times ``c`` (``counts_per_s``), 60 (``rpm``) or 600 (``deci_rpm``).

Position actual is an INTEGER32 that wraps: :class:`PositionUnwrap` keeps a
continuous count from consecutive readings (any step of less than half the
range, 2^31 increments, is taken as the short way round).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from link.errors import LinkError

TWO_PI: Final = 2.0 * math.pi
INT32_MIN: Final = -(2**31)
INT32_MAX: Final = 2**31 - 1
_INT32_RANGE: Final = 2**32

#: Velocity units a drive may use, and how many of each make one motor revolution per second
#: (``counts_per_s``: the drive's increments per revolution, ``c``).
VELOCITY_UNITS: Final = ("counts_per_s", "rpm", "deci_rpm")
_PER_REV_PER_S: Final = {"rpm": 60.0, "deci_rpm": 600.0}


class UnitError(LinkError, ValueError):
    """A value cannot be put into the drive's units (not finite, or beyond INTEGER32)."""


@dataclass(frozen=True, slots=True)
class DriveUnits:
    """How one drive's integers map to its wheel (validated by :class:`~link.cia402.config.Cia402Config`).

    Attributes
    ----------
    counts_per_rev
        Encoder increments per motor revolution (0x608F sub 1 / sub 2).
    gear_ratio
        Motor revolutions per wheel revolution.
    direction
        +1 or -1: wheel forward to motor positive.
    velocity_unit
        One of :data:`VELOCITY_UNITS`.
    """

    counts_per_rev: int
    gear_ratio: float
    direction: int
    velocity_unit: str = "counts_per_s"

    @property
    def velocity_per_rev_per_s(self) -> float:
        """Velocity units per motor revolution per second."""
        return float(self.counts_per_rev) if self.velocity_unit == "counts_per_s" else _PER_REV_PER_S[
            self.velocity_unit]

    def wheel_rad(self, counts: int | float) -> float:
        """Position increments (continuous) -> wheel angle, rad."""
        return self.direction * counts * TWO_PI / (self.counts_per_rev * self.gear_ratio)

    def wheel_radps(self, velocity: int | float) -> float:
        """Velocity actual in the drive's unit -> wheel speed, rad/s."""
        return self.direction * velocity * TWO_PI / (self.velocity_per_rev_per_s * self.gear_ratio)

    def target_velocity(self, wheel_radps: float) -> int:
        """Wheel speed, rad/s -> target velocity in the drive's unit, rounded to the nearest integer.

        Raises
        ------
        UnitError
            ``wheel_radps`` is not finite, or its value does not fit an INTEGER32.
        """
        if not math.isfinite(wheel_radps):
            raise UnitError(f"wheel speed {wheel_radps!r} rad/s is not finite")
        value = self.direction * wheel_radps * self.gear_ratio / TWO_PI * self.velocity_per_rev_per_s
        if not INT32_MIN <= value <= INT32_MAX:
            raise UnitError(f"wheel speed {wheel_radps!r} rad/s is {value:.6g} drive units, beyond INTEGER32")
        return round(value)

    def motor_turns(self, counts: int | float) -> float:
        """Position increments -> motor revolutions (the emulated drive's own view)."""
        return counts / self.counts_per_rev

    def motor_turns_per_s(self, velocity: int | float) -> float:
        """Velocity in the drive's unit -> motor revolutions per second (the emulated drive's own view)."""
        return velocity / self.velocity_per_rev_per_s

    def velocity_of_turns_per_s(self, turns_per_s: float) -> int:
        """Motor revolutions per second -> the drive's velocity unit, rounded, clamped to INTEGER32."""
        if not math.isfinite(turns_per_s):
            return 0
        return clamp_int32(round(turns_per_s * self.velocity_per_rev_per_s))

    def counts_of_turns(self, turns: float) -> int:
        """Motor revolutions -> position increments as an INTEGER32 (wrapped), rounded to the nearest."""
        return wrap_int32(round(turns * self.counts_per_rev))


def clamp_int32(value: int) -> int:
    """``value`` limited to the INTEGER32 range."""
    return INT32_MIN if value < INT32_MIN else (INT32_MAX if value > INT32_MAX else value)


def wrap_int32(value: int) -> int:
    """``value`` modulo 2^32, as a signed INTEGER32 (what a drive's position counter shows)."""
    return (value - INT32_MIN) % _INT32_RANGE + INT32_MIN


class PositionUnwrap:
    """A continuous increment count from INTEGER32 position readings (see the module docstring).

    The first reading starts the count at its own value; :meth:`reset` forgets it (a drive that
    rebooted restarts its counter).
    """

    __slots__ = ("_last", "count")

    def __init__(self) -> None:
        self._last: int | None = None
        #: The continuous count after the newest reading.
        self.count = 0

    def update(self, raw: int) -> int:
        """Take one INTEGER32 reading; the continuous count."""
        if self._last is None:
            self.count = raw
        else:
            step = wrap_int32(raw - self._last)
            self.count += step
        self._last = raw
        return self.count

    def reset(self) -> None:
        """The next reading starts a new count."""
        self._last = None
