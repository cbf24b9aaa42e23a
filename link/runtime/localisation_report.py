"""``report.json``'s ``localisation`` section, and the run's ``calibration.toml``: what the fusion did.

Present when ``[localisation]`` is on: how many external poses came, how many
were fused, rejected by the innovation gate, fused late (at their stamp, in
the past) or too late to be fused, or invalid; how many new frames of a
source (a reset) were re-aligned; the innovations' statistics
(the normalised innovation squared averages the measurement's dimension, 3
for a pose with heading, when the noise model is right); the uncertainty at
the end; the geometry the fusion started from and learnt; with a gyro, its
samples, heading increments and the bias learnt.
"""

from __future__ import annotations

import math
from pathlib import Path

from firmware_model.estimate import EncoderEstimate, configured_geometry
from firmware_model.fusion.filter import Geometry
from firmware_model.robot_config import RobotConfig
from link.runtime.calibration_file import write_calibration
from link.runtime.report import GeometrySection, GyroSection, LocalisationSection


def geometry_section(g: Geometry) -> GeometrySection:
    """A geometry as the report holds it."""
    return GeometrySection(wheel_radius_left_m=g.wheel_radius_left_m, wheel_radius_right_m=g.wheel_radius_right_m,
                           track_width_m=g.track_width_m, sigma_left_m=g.sigma_left_m,
                           sigma_right_m=g.sigma_right_m, sigma_track_m=g.sigma_track_m)


def localisation_section(estimate: EncoderEstimate, robot: RobotConfig) -> LocalisationSection | None:
    """The section of a run's estimate phase; ``None`` when nothing was fused by design (fusion off)."""
    fusion = estimate.fusion
    if fusion is None:
        return None
    c = fusion.counts
    sigma_pos, sigma_th = estimate.uncertainty()
    section = LocalisationSection(
        received=estimate.poses_received, fused=c.fused, rejected=c.rejected, late=c.late, too_old=c.too_old,
        invalid=c.invalid, frames_aligned=estimate.frames.aligned, nis_mean=c.nis_sum / c.fused if c.fused else None,
        innovation_rms_m=math.sqrt(c.innovation_sq_sum_m2 / c.fused) if c.fused else None,
        max_innovation_m=c.max_innovation_m, last_fused_s=fusion.last_fused_s,
        position_sigma_m=sigma_pos, heading_sigma_rad=sigma_th,
        geometry_start=geometry_section(estimate.start_geometry or configured_geometry(robot)),
        geometry=geometry_section(fusion.geometry))
    bias = fusion.gyro_bias
    if bias is not None:
        section["gyro"] = GyroSection(
            samples=estimate.rates_received, fused=c.gyro_fused, rejected=c.gyro_rejected, restarts=c.gyro_restarts,
            nis_mean=c.gyro_nis_sum / c.gyro_fused if c.gyro_fused else None, bias_radps=bias[0],
            bias_sigma_radps=bias[1])
    return section


def write_run_calibration(estimate: EncoderEstimate, out_dir: Path) -> str | None:
    """Write ``calibration.toml`` when the fusion learnt the geometry from fused poses; its name, else ``None``."""
    fusion = estimate.fusion
    if fusion is None or not fusion.tuning.learn_geometry or fusion.counts.fused == 0:
        return None
    write_calibration(fusion.geometry, Path(out_dir) / "calibration.toml",
                      note=f"the geometry the fusion learnt from {fusion.counts.fused} external poses")
    return "calibration.toml"
