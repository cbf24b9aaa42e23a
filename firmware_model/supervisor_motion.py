"""The wheel command each :class:`~firmware_model.supervisor_io.Motion` asks for.

FOLLOW streams the controller's output, ZERO exact zeros, DECELERATE the
previous command ramped to zero within the wheel acceleration limit
(:func:`ramp_to_zero`), NONE nothing (:func:`wheel_command`). Pure: the
measured period arrives as an argument.
"""

from __future__ import annotations

import math

from firmware_model.supervisor_io import Motion, SupervisorOutput


def ramp_to_zero(wheel_speed_radps: tuple[float, float], dt_s: float,
                 max_wheel_accel_radps2: float | None) -> tuple[float, float]:
    """One step of a stop within the wheel acceleration limit, (left, right).

    Both wheels are scaled by one factor so the robot stops along its current
    arc; the faster wheel changes by exactly ``max_wheel_accel_radps2 * dt_s``
    and the slower one by less, so both reach zero in the same step.

    Notes
    -----
    No limit (``None``), non-finite speeds or a non-finite ``dt_s`` give zero
    at once (the drives' own current limits bound that step). ``dt_s <= 0``
    (time did not advance) leaves the speeds unchanged.
    """
    left, right = wheel_speed_radps
    if (max_wheel_accel_radps2 is None or not math.isfinite(dt_s)
            or not (math.isfinite(left) and math.isfinite(right))):
        return (0.0, 0.0)
    if dt_s <= 0.0:
        return (left, right)
    peak = max(abs(left), abs(right))
    step = max_wheel_accel_radps2 * dt_s
    if peak <= step:
        return (0.0, 0.0)
    scale = 1.0 - step / peak
    return (left * scale, right * scale)


def wheel_command(output: SupervisorOutput, controller_radps: tuple[float, float],
                  previous_radps: tuple[float, float], dt_s: float,
                  max_wheel_accel_radps2: float | None) -> tuple[float, float] | None:
    """The (left, right) wheel speed to stream this cycle, or ``None`` for no setpoint.

    Parameters
    ----------
    output
        This cycle's supervisor decision.
    controller_radps
        The controller's limited wheel command (used only in FOLLOW).
    previous_radps
        The command streamed last cycle ((0, 0) after a cycle with none).
    dt_s
        Measured time since the previous cycle.
    max_wheel_accel_radps2
        Wheel acceleration limit for the stop ramp.

    Notes
    -----
    A non-finite controller output in FOLLOW is answered like HOLD (ramp the
    previous command to zero) rather than sent.
    """
    motion = output.motion
    if motion is Motion.NONE:
        return None
    if motion is Motion.ZERO:
        return (0.0, 0.0)
    if motion is Motion.FOLLOW and math.isfinite(controller_radps[0]) and math.isfinite(controller_radps[1]):
        return (float(controller_radps[0]), float(controller_radps[1]))
    return ramp_to_zero(previous_radps, dt_s, max_wheel_accel_radps2)
