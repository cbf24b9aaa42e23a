"""Configuration of the fusion of an external pose with the wheels (TOML ``[localisation]``).

Off by default: the loop then tracks its wheel odometry, as it always did.
On, the estimate phase runs :class:`~firmware_model.fusion.filter.PoseFusion`
over every encoder sample and fuses the external poses the runtime hands it
(MAVLink ``ODOMETRY`` / ``VISION_POSITION_ESTIMATE``, GPS), and the
controller is handed the fused pose with each correction blended in
(:class:`~firmware_model.fusion.output.BlendedPose`). With ``gyro`` on, a
yaw-rate gyro's samples (the runtime's ``[imu]`` source) are fused too, its
bias a state of the filter (:mod:`firmware_model.fusion.gyro`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.fusion.tuning import FusionTuning, GyroTuning
from firmware_model.schema import Rule, Section, rule, setting


@dataclass(frozen=True, slots=True)
class LocalisationConfig(Section):
    """How the estimate phase fuses an external pose with the wheel odometry."""

    enabled: bool = setting(
        False, doc="Fuse external poses (motion capture, visual or lidar odometry, GPS) with the wheel odometry "
                   "and track the fused pose; false: the wheel odometry alone.")
    learn_geometry: bool = setting(
        True, doc="Estimate both wheel radii and the track width from the external pose while driving; false: "
                  "the configured geometry, fixed.")
    wheel_slip_var_per_rad: float = setting(
        2.5e-5, unit="rad²/rad", lo=0.0, hi=1.0,
        doc="Variance each wheel's increment gains per radian it turns (slip, uneven ground): the process noise.")
    wheel_noise_rad: float = setting(
        2e-3, unit="rad", lo=0.0, hi=1.0,
        doc="Standard deviation of a wheel's increment per cycle regardless of motion (encoder quantisation).")
    geometry_walk_per_sqrt_m: float = setting(
        1e-4, unit="1/√m", lo=0.0, hi=0.1,
        doc="Relative drift the true geometry may have per square root metre driven (wear, load); 0 holds a "
            "converged geometry fixed.")
    initial_position_sigma_m: float = setting(
        0.01, unit="m", lo=1e-6, hi=100.0, doc="Uncertainty of the initial position.")
    initial_heading_sigma_rad: float = setting(
        0.01, unit="rad", lo=1e-6, hi=3.2, doc="Uncertainty of the initial heading.")
    initial_radius_sigma_rel: float = setting(
        0.01, lo=0.0, hi=0.2,
        doc="Relative uncertainty of the configured wheel radii (a loaded calibration brings its own).")
    initial_track_sigma_rel: float = setting(
        0.03, lo=0.0, hi=0.2,
        doc="Relative uncertainty of the configured track width (a loaded calibration brings its own).")
    gate_chi2: float | None = setting(
        16.0, lo=1.0, hi=1e6, none_means="every measurement is fused",
        doc="Largest normalised innovation squared a measurement may have and be fused (16: about 4 sigma on "
            "the pose's three components); a larger one is rejected and counted.")
    horizon_s: float = setting(
        0.5, unit="s", lo=0.01, hi=5.0,
        doc="How late a measurement may arrive and still be fused at its own time stamp (the state history "
            "kept); an older one is dropped and counted.")
    blend_tau_s: float | None = setting(
        3.0, unit="s", lo=0.0, hi=30.0, lo_open=True, none_means="each correction reaches the controller at once",
        doc="Time constant with which a fusion's correction of the pose is let into the pose the controller "
            "tracks, so a correction is no step in the wheel commands.")
    default_position_sigma_m: float = setting(
        0.02, unit="m", lo=1e-4, hi=100.0,
        doc="Position standard deviation of a measurement whose source gives no covariance.")
    default_heading_sigma_rad: float = setting(
        0.05, unit="rad", lo=1e-4, hi=3.2,
        doc="Heading standard deviation of a measurement whose source gives no covariance.")
    min_position_sigma_m: float = setting(
        1e-3, unit="m", lo=1e-6, hi=1.0,
        doc="Floor on a measurement's position standard deviation (a source that claims more is not trusted "
            "more).")
    min_heading_sigma_rad: float = setting(
        1e-3, unit="rad", lo=1e-6, hi=1.0, doc="Floor on a measurement's heading standard deviation.")
    gyro: bool = setting(
        False, doc="Fuse a yaw-rate gyro (the `[imu]` source: a flight-controller board's HIGHRES_IMU or SCALED_IMU) "
                   "with its bias as a state; needs `enabled`.")
    gyro_noise_density: float = setting(
        2e-4, unit="rad/s/√Hz", lo=1e-7, hi=0.1,
        doc="White noise of the gyro's rate (its angle random walk; datasheets give it in °/s/√Hz: times π/180).")
    gyro_bias_walk: float = setting(
        2e-5, unit="rad/s/√s", lo=0.0, hi=0.1, doc="Random walk of the gyro's bias (how fast it wanders).")
    gyro_initial_bias_sigma_radps: float = setting(
        0.003, unit="rad/s", lo=1e-6, hi=1.0,
        doc="Uncertainty of the gyro's bias at start (a board that calibrated its gyro at rest at boot: a few "
            "mrad/s).")
    gyro_max_gap_s: float = setting(
        0.1, unit="s", lo=0.001, hi=10.0,
        doc="Gyro samples further apart than this are not integrated across: the heading increment restarts.")
    calibration_path: str = setting(
        "", doc="A calibration file (`calibration.toml`, written by a run with geometry learning) whose geometry "
                "and its uncertainty the fusion starts from; \"\": the configured geometry.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("gyro", "needs enabled = true (the gyro is fused by the fusion)", lambda c: not c.gyro or c.enabled,
             "enabled"),
    )

    def tuning(self) -> FusionTuning:
        """The filter's noise model and limits."""
        gyro = (GyroTuning(self.gyro_noise_density, self.gyro_bias_walk, self.gyro_initial_bias_sigma_radps,
                           self.gyro_max_gap_s) if self.gyro else None)
        return FusionTuning(self.wheel_slip_var_per_rad, self.wheel_noise_rad, self.geometry_walk_per_sqrt_m,
                            self.initial_position_sigma_m, self.initial_heading_sigma_rad,
                            self.initial_radius_sigma_rel, self.initial_track_sigma_rel, self.learn_geometry,
                            self.gate_chi2, self.horizon_s, gyro)
