"""The fusion's noise model and limits (validated by its configuration section, ``[localisation]``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class GyroTuning:
    """How the fusion models a yaw-rate gyro (:mod:`firmware_model.fusion.gyro`).

    Attributes
    ----------
    noise_density
        White noise of the rate, rad/s/sqrt(Hz) (the angle random walk): a
        heading increment over ``dt`` has variance ``noise_density**2 dt``.
    bias_walk
        Random walk of the bias, rad/s/sqrt(s): its variance grows by
        ``bias_walk**2 dt``.
    initial_bias_sigma_radps
        Uncertainty of the bias at start (a board that calibrated its gyro
        at rest when it booted, as ArduPilot and PX4 do: a few mrad/s;
        uncalibrated MEMS: up to 0.02 rad/s).
    max_gap_s
        Samples further apart than this do not make one interval: the
        heading increment restarts after the gap.
    """

    noise_density: float = 2e-4
    bias_walk: float = 2e-5
    initial_bias_sigma_radps: float = 0.003
    max_gap_s: float = 0.1


@dataclass(frozen=True, slots=True)
class FusionTuning:
    """Noise model and limits of :class:`~firmware_model.fusion.filter.PoseFusion`.

    Attributes
    ----------
    wheel_slip_var_per_rad
        Variance (rad^2) each wheel's increment gains per radian it turns:
        slip, uneven ground, tyre squash.
    wheel_noise_rad
        Standard deviation of a wheel increment over one cycle regardless of
        motion (encoder quantisation).
    geometry_walk_per_sqrt_m
        Relative standard deviation by which the true geometry may drift per
        square root metre driven (wear, load, pressure); 0 holds a learnt
        geometry fixed once it has converged.
    initial_position_sigma_m, initial_heading_sigma_rad
        Uncertainty of the initial pose.
    initial_radius_sigma_rel, initial_track_sigma_rel
        Relative uncertainty of the configured wheel radii and track width
        (used when ``learn_geometry``; a loaded calibration brings its own).
    learn_geometry
        Estimate the wheel radii and track width; false: they are the
        configured ones, fixed.
    gate_chi2
        Largest normalised innovation squared accepted; ``None``: no gate.
    horizon_s
        How far back a late measurement is still fused.
    gyro
        The yaw-rate gyro's model; ``None``: no gyro (the state has no bias).
    """

    wheel_slip_var_per_rad: float = 2.5e-5
    wheel_noise_rad: float = 2e-3
    geometry_walk_per_sqrt_m: float = 1e-4
    initial_position_sigma_m: float = 0.01
    initial_heading_sigma_rad: float = 0.01
    initial_radius_sigma_rel: float = 0.01
    initial_track_sigma_rel: float = 0.03
    learn_geometry: bool = True
    gate_chi2: float | None = 16.0
    horizon_s: float = 0.5
    gyro: GyroTuning | None = None
