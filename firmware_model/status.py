"""The frozen status record of one firmware cycle: the one record a cycle's log is built from.

:class:`StatusRecord` is the last phase's output of
:meth:`firmware_model.loop.FirmwareLoop.step`. What reads a cycle reads this
record, by field name: the runtime's trace row (:mod:`link.runtime.trace`:
each of its columns that names a field here is that field), the ground
station's telemetry (:mod:`link.runtime.gcs`) and the run's report.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_model.records import fast_init
from firmware_model.supervisor_io import State


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class StatusRecord:
    """The frozen state of one cycle, for the trace, telemetry and report.

    ``k`` is the cycle's count from 0 and ``t_s`` its time (the loop's
    clock, as handed to the step). ``ref_k`` is the reference step tracked
    this cycle (-1: not the AUTO reference: before AUTO, GUIDED, holding);
    ``x1d_m`` ... are the reference at that step, ``x1_est_m`` ... the pose
    the controller got (the estimate), ``e1_full``, ``e2_full``, ``e1_comp``
    the paper's output errors (Eq. (7), Eq. (13); see
    :class:`~firmware_model.controller_api.ControlOutput`). ``u1_mps``,
    ``u2_radps`` are the body speeds commanded after the limits (nothing
    tracked: those of the wheel command streamed); ``wheel_*_cmd_radps`` what
    was streamed (NaN when no setpoint was sent); ``demanded_peak_radps`` the
    larger wheel speed asked before the limits; ``saturated`` whether the
    limits clipped it; ``fallback`` whether the law's command was replaced by
    the safe one; ``sensor_age_s`` the age of the encoder sample used (NaN:
    none yet). ``x1_odom_m`` ... are the wheel odometry's own pose (the
    estimate itself when nothing is fused); with ``[localisation]`` on,
    ``position_sigma_m`` and ``heading_sigma_rad`` are the fused pose's
    standard deviations (the position's along its worst direction) and
    ``wheel_radius_left_est_m``, ``wheel_radius_right_est_m``,
    ``track_width_est_m`` the geometry the fusion integrates with (all NaN
    without fusion).
    """

    k: int
    t_s: float
    state: State
    law: str
    ref_k: int
    x1_est_m: float
    x2_est_m: float
    theta_est_rad: float
    x1d_m: float
    x2d_m: float
    thetad_rad: float
    e1_full: float
    e2_full: float
    e1_comp: float
    u1_mps: float
    u2_radps: float
    wheel_left_cmd_radps: float
    wheel_right_cmd_radps: float
    demanded_peak_radps: float
    saturated: bool
    fallback: bool
    sensor_age_s: float
    x1_odom_m: float
    x2_odom_m: float
    theta_odom_rad: float
    position_sigma_m: float
    heading_sigma_rad: float
    wheel_radius_left_est_m: float
    wheel_radius_right_est_m: float
    track_width_est_m: float
