"""Differential-drive wheel kinematics and the curvature-preserving wheel limiter.

Body speeds ``(u1, u2)`` (m/s, rad/s) and wheel speeds ``(left, right)``
(rad/s at the wheel) are related by

    left  = (u1 - u2 b / 2) / r,     right = (u1 + u2 b / 2) / r,
    u1 = r (left + right) / 2,       u2 = r (right - left) / b,

with ``r = wheel_radius_m`` and ``b = track_width_m``; a robot calibrated with
a radius per wheel (``wheel_radius_left_m``, ``wheel_radius_right_m``) has
``r_left``, ``r_right`` in their places. The curvature of the motion is
``u2 / u1``; scaling both wheels by one factor keeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_model.records import fast_init
from firmware_model.robot_config import RobotConfig

_isfinite = math.isfinite


def body_to_wheels(u1_mps: float, u2_radps: float,
                   robot: RobotConfig) -> tuple[float, float]:
    """Wheel speeds ``(left, right)`` in rad/s for body speeds ``(u1, u2)``."""
    r_left, r_right = robot.radii_m
    half_b = 0.5 * robot.track_width_m
    return (u1_mps - u2_radps * half_b) / r_left, (u1_mps + u2_radps * half_b) / r_right


def wheels_to_body(left_radps: float, right_radps: float,
                   robot: RobotConfig) -> tuple[float, float]:
    """Body speeds ``(u1_mps, u2_radps)`` for wheel speeds ``(left, right)``."""
    r_left, r_right = robot.radii_m
    if r_left == r_right:
        r = r_left
        return 0.5 * r * (left_radps + right_radps), r * (right_radps - left_radps) / robot.track_width_m
    d_left, d_right = r_left * left_radps, r_right * right_radps
    return 0.5 * (d_left + d_right), (d_right - d_left) / robot.track_width_m


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class LimitedWheels:
    """Output of :meth:`WheelLimiter.limit`.

    Attributes
    ----------
    left_radps, right_radps
        The limited wheel speeds (rad/s).
    saturated
        True when the command was changed (a limit was active, or the input
        or ``dt`` was unusable and the previous output was held).
    curvature_kept
        False only when the acceleration limit could not be met by scaling
        the command (each wheel was then moved toward it independently).
    """

    left_radps: float
    right_radps: float
    saturated: bool
    curvature_kept: bool = True


class WheelLimiter:
    """Wheel-speed and wheel-acceleration limits that preserve curvature.

    Parameters
    ----------
    max_wheel_speed_radps, max_wheel_accel_radps2
        Limits, ``None`` = no limit (as in :class:`RobotConfig`).

    Notes
    -----
    - Speed: both wheels are scaled by ``c = min(1, max / max(|left|, |right|))``.
    - Acceleration: the command ``c (left, right)`` is scaled further by the
      largest ``c' in [0, c]`` keeping ``|c' w - w_prev| <= a dt`` for both
      wheels, which keeps the curvature. When no such ``c'`` exists (the
      robot is moving fast along a different curvature and even stopping
      would break the limit), each wheel moves toward the speed-limited
      command by at most ``a dt``: the limit wins over curvature, reported as
      ``curvature_kept = False``.
    - The state is the *limited* output of the previous call (not the raw
      command: the ros2_controllers #242 bug), and ``dt`` is the measured
      time since that call.
    - Bad input never raises: a non-finite command is treated as ``(0, 0)``;
      a non-finite or negative ``dt`` as 0 (the previous output is held).
      Both are reported as saturated.
    """

    def __init__(self, max_wheel_speed_radps: float | None,
                 max_wheel_accel_radps2: float | None) -> None:
        self.max_speed = max_wheel_speed_radps
        self.max_accel = max_wheel_accel_radps2
        self._prev = (0.0, 0.0)

    @classmethod
    def from_robot(cls, robot: RobotConfig) -> WheelLimiter:
        """Limiter with the robot's configured limits."""
        return cls(robot.max_wheel_speed_radps, robot.max_wheel_accel_radps2)

    def reset(self, left_radps: float = 0.0, right_radps: float = 0.0) -> None:
        """Set the previous output (the wheels' current speeds)."""
        self._prev = (left_radps, right_radps)

    @property
    def previous(self) -> tuple[float, float]:
        """The last limited output ``(left, right)``."""
        return self._prev

    def limit(self, left_radps: float, right_radps: float, dt_s: float) -> LimitedWheels:
        """Limit one command; ``dt_s`` is the time since the previous call."""
        bad = False
        if not (_isfinite(left_radps) and _isfinite(right_radps)):
            left_radps, right_radps, bad = 0.0, 0.0, True
        if not (_isfinite(dt_s) and dt_s >= 0.0):
            dt_s, bad = 0.0, True
        scale = 1.0
        vmax = self.max_speed
        if vmax is not None:
            peak = max(abs(left_radps), abs(right_radps))
            if peak > vmax:
                scale = vmax / peak
        out_l, out_r = left_radps * scale, right_radps * scale
        kept = True
        amax = self.max_accel
        if amax is not None:
            step = amax * dt_s
            pl, pr = self._prev
            if abs(out_l - pl) > step or abs(out_r - pr) > step:
                lo, hi = 0.0, scale
                for w, p in ((left_radps, pl), (right_radps, pr)):
                    if w == 0.0:
                        if abs(p) > step:
                            lo, hi = 1.0, 0.0          # infeasible for every scale
                        continue
                    a, b = (p - step) / w, (p + step) / w
                    lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
                if lo <= hi:
                    out_l, out_r = left_radps * hi, right_radps * hi
                    # Rounding in the quotients may leave a hair over the limit.
                    out_l = min(max(out_l, pl - step), pl + step)
                    out_r = min(max(out_r, pr - step), pr + step)
                else:
                    kept = False
                    out_l = pl + min(max(out_l - pl, -step), step)
                    out_r = pr + min(max(out_r - pr, -step), step)
        self._prev = (out_l, out_r)
        changed = bad or out_l != left_radps or out_r != right_radps
        return LimitedWheels(out_l, out_r, changed, kept)
