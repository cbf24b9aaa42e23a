"""Configuration of the emulated external pose source (TOML ``[emulated_pose]``).

The bench publishes the true pose as a companion computer would (MAVLink
ODOMETRY or VISION_POSITION_ESTIMATE, :mod:`hil_sim.emulator.pose_source`),
with the imperfections of a real one: a rate, noise, latency and its
jitter, dropouts, occasional outliers, a clock and a frame of its own, a
reset; and the faults of the campaign (lost, frozen, a jump, a delay
burst). Windows are ``*_start_s`` (``None``: off) and ``*_duration_s``, in
the run's time. Its random draws come from a generator of its own, seeded
with the run's seed: the same seed and configuration is the same run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from firmware_model.schema import Rule, Section, rule, setting

POSE_MESSAGES = ("odometry", "vision_position_estimate")


def _start(what: str) -> Any:
    return setting(None, unit="s", lo=0.0, none_means="off", doc=f"When {what} starts.")


def _duration(what: str) -> Any:
    return setting(1.0, unit="s", lo=0.0, lo_open=True, doc=f"How long {what} lasts.")


@dataclass(frozen=True, slots=True)
class EmulatedPoseConfig(Section):
    """The true pose, published as an external pose source (a companion computer's)."""

    enabled: bool = setting(
        False, doc="Publish the true pose over MAVLink as a companion computer would; the run's `[localisation]` "
                   "fuses it when on.")
    message: str = setting("odometry", choices=POSE_MESSAGES,
                           doc="`odometry` (ODOMETRY in MAV_FRAME_LOCAL_FRD, as ArduPilot takes it) or "
                               "`vision_position_estimate`.")
    rate_hz: float = setting(10.0, unit="Hz", lo=0.1, hi=200.0, doc="Poses per second (sampled at the first "
                                                                     "cycle at or after each due time).")
    position_noise_m: float = setting(0.02, unit="m", lo=0.0, hi=10.0,
                                      doc="Standard deviation of the white noise on each position axis.")
    heading_noise_rad: float | None = setting(
        0.02, unit="rad", lo=0.0, hi=3.2, none_means="no heading sent (a position-only source)",
        doc="Standard deviation of the white noise on the heading.")
    send_covariance: bool = setting(
        True, doc="Send the noise's covariance with each pose; false: NaN (unknown), the fusion takes its "
                  "configured one.")
    latency_s: float = setting(0.05, unit="s", lo=0.0, hi=5.0,
                               doc="Shortest time from when a pose was true to its arrival.")
    latency_jitter_s: float = setting(0.0, unit="s", lo=0.0, hi=5.0,
                                      doc="A uniform extra delay in [0, this] added to each pose's latency.")
    dropout_rate: float = setting(0.0, lo=0.0, hi=1.0, doc="Each pose is lost with this probability.")
    outlier_rate: float = setting(0.0, lo=0.0, hi=1.0,
                                  doc="Each pose is an outlier with this probability: moved `outlier_m` in a "
                                      "random direction.")
    outlier_m: float = setting(1.0, unit="m", lo=0.0, hi=100.0, doc="How far an outlier is off.")
    clock_offset_s: float = setting(
        0.0, unit="s", lo=0.0, hi=1e9,
        doc="The source's clock minus the robot's: its stamps read this much ahead (a companion computer booted "
            "earlier; the robot estimates the offset unless `[mavlink] pose_clock_offset_s` says it).")
    frame_offset: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), lo=-1e3, hi=1e3,
        doc="(x1_m, x2_m, theta_rad) of the source's frame in the world: its poses are in that frame (with "
            "`[mavlink] pose_frame = \"own\"` the robot aligns it onto its start pose).")
    reset_at_s: float | None = setting(
        None, unit="s", lo=0.0, none_means="no reset",
        doc="The source restarts in a new frame (`reset_counter` + 1): its poses from then on are in the frame "
            "`reset_offset` moves the old one to.")
    reset_offset: tuple[float, float, float] = setting(
        (0.7, -0.4, 0.5), lo=-1e3, hi=1e3, doc="(x1_m, x2_m, theta_rad) of the new frame in the old one.")
    system_id: int = setting(1, lo=1, hi=254, doc="The sender's system id.")
    component_id: int = setting(197, lo=1, hi=255,
                                doc="The sender's component id (197: MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY).")
    # The campaign's faults of the source.
    lost_start_s: float | None = _start("the window in which no pose is sent (the source lost)")
    lost_duration_s: float = _duration("the source is lost")
    frozen_start_s: float | None = _start("the window in which every pose repeats the one at its start (frozen)")
    frozen_duration_s: float = _duration("the source is frozen")
    jump_at_s: float | None = setting(
        None, unit="s", lo=0.0, none_means="off",
        doc="From this time every pose is `jump_m` further along x1 (a frame jump without a reset).")
    jump_m: float = setting(1.0, unit="m", lo=-100.0, hi=100.0, doc="The jump's size.")
    delay_burst_start_s: float | None = _start("the window in which each pose is `delay_burst_s` later")
    delay_burst_duration_s: float = _duration("the delay burst")
    delay_burst_s: float = setting(0.5, unit="s", lo=0.0, hi=10.0, doc="The extra latency in the delay burst.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("latency_jitter_s", "must leave room for the rate (latency_jitter_s < 10 / rate_hz)",
             lambda c: c.latency_jitter_s < 10.0 / c.rate_hz, "rate_hz"),
    )
