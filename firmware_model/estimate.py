"""The firmware loop's estimate phase: encoder odometry, an external pose fused with it, the delay predicted.

:class:`EncoderEstimate` is a component the loop
(:class:`firmware_model.loop.FirmwareLoop`) holds and calls once a cycle,
with the newest drive feedback and the external poses that arrived:

- odometry by exact arcs (:class:`~firmware_model.odometry.EncoderOdometry`)
  from the newest encoder sample both wheels have
  (:func:`newest_encoder_time`), every sample of the stream since the
  previous one integrated on the way
  (:func:`~firmware_model.odometry.timed_samples_between`);
- a drive silent for longer than ``reorigin_silence_s`` (it may come back
  rebooted, its count restarted) or a sample that moved a wheel faster than
  it can turn (:func:`~firmware_model.odometry.plausible_increment`) makes
  the next sample a new origin: the pose is kept, the count is not;
- with ``[localisation]`` on, the same increments drive the fusion
  (:class:`~firmware_model.fusion.filter.PoseFusion`: the pose and the
  geometry, an external pose fused at its own time stamp), and the
  controller gets the fused pose with each correction blended in
  (:class:`~firmware_model.fusion.output.BlendedPose`); a pose in a source's
  new frame (a reset) is re-aligned, not fused
  (:class:`~firmware_model.fusion.frames.FrameAligner`); the odometry goes
  on beside it, for the log; with ``[localisation] gyro`` a yaw-rate gyro's
  samples are fused too (the heading increment over each interval, the
  gyro's bias a state: :mod:`firmware_model.fusion.gyro`);
- with ``[estimator]`` latency compensation, the pose predicted to when this
  cycle's command will act (:class:`~firmware_model.latency.LatencyCompensator`).

Time arrives as an argument; nothing here does I/O.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from firmware_model.feedback import DriveFeedback
from firmware_model.fusion.config import LocalisationConfig
from firmware_model.fusion.filter import FUSED, Geometry, PoseFusion, PoseMeasurement
from firmware_model.fusion.frames import FrameAligner
from firmware_model.fusion.gyro import YawRateSample
from firmware_model.fusion.output import BlendedPose
from firmware_model.kinematics import wheels_to_body
from firmware_model.latency import EstimatorConfig, LatencyCompensator
from firmware_model.odometry import EncoderOdometry, plausible_increment, timed_samples_between
from firmware_model.robot_config import RobotConfig

Pose = tuple[float, float, float]
Increment = tuple[float, float, float]
_NAN = math.nan


def newest_encoder_time(left: DriveFeedback, right: DriveFeedback) -> float | None:
    """Time of the newest encoder sample that both wheels have (the older of the two)."""
    tl, tr = left.encoder_time_s, right.encoder_time_s
    if tl is None or tr is None:
        return None
    return tl if tl < tr else tr


def configured_geometry(robot: RobotConfig) -> Geometry:
    """The geometry of the ``[robot]`` section (no uncertainty of its own)."""
    left, right = robot.radii_m
    return Geometry(left, right, robot.track_width_m)


def floored(m: PoseMeasurement, cfg: LocalisationConfig) -> PoseMeasurement:
    """``m`` with the configured variance for what its source left unknown, and never below the floors.

    A variance that is not a positive finite number (MAVLink's "unknown" is
    NaN) takes ``default_*_sigma``; a smaller one than ``min_*_sigma``'s is
    raised to it, keeping the position covariance's correlation.
    """
    def var(v: float, default_sigma: float, min_sigma: float) -> float:
        if not (math.isfinite(v) and v > 0.0):
            return default_sigma * default_sigma
        return max(v, min_sigma * min_sigma)

    vx = var(m.var_x1_m2, cfg.default_position_sigma_m, cfg.min_position_sigma_m)
    vy = var(m.var_x2_m2, cfg.default_position_sigma_m, cfg.min_position_sigma_m)
    cov = m.cov_x1x2_m2
    if not math.isfinite(cov) or vx != m.var_x1_m2 or vy != m.var_x2_m2:
        ok = math.isfinite(cov) and m.var_x1_m2 > 0 and m.var_x2_m2 > 0
        rho = cov / math.sqrt(m.var_x1_m2 * m.var_x2_m2) if ok else 0.0
        cov = max(-0.99, min(0.99, rho)) * math.sqrt(vx * vy)
    vth = var(m.var_theta_rad2, cfg.default_heading_sigma_rad, cfg.min_heading_sigma_rad)
    if vx == m.var_x1_m2 and vy == m.var_x2_m2 and cov == m.cov_x1x2_m2 and vth == m.var_theta_rad2:
        return m   # nothing raised or filled in (a new record of the same values costs as much as the rest)
    return PoseMeasurement(m.t_s, m.x1_m, m.x2_m, m.theta_rad, vx, cov, vy, vth)


class EncoderEstimate:
    """The pose the controller gets, from the wheel encoders and an external pose, cycle by cycle.

    Parameters
    ----------
    robot
        The geometry odometry integrates with (wheel radii, track width).
    start_pose
        The pose odometry (and the fusion) starts from ``(x1_m, x2_m, theta_rad)``.
    estimator_cfg, period_s
        The ``[estimator]`` section (latency compensation, when enabled, and
        ``reorigin_silence_s``) and the controller's period.
    localisation_cfg
        The ``[localisation]`` section (off: odometry alone).
    geometry
        The geometry the fusion starts from (a calibration); ``None``: the
        configured one.

    Attributes
    ----------
    odometry
        The encoder odometry (its ``pose`` is the odometry at the newest sample).
    fusion
        The fusion (``None``: ``[localisation]`` off).
    latency
        The latency compensator (``None``: disabled).
    reorigins
        Samples taken as a new odometry origin so far.
    """

    def __init__(self, robot: RobotConfig, start_pose: Pose, estimator_cfg: EstimatorConfig,
                 period_s: float, localisation_cfg: LocalisationConfig | None = None,
                 geometry: Geometry | None = None) -> None:
        left, right = robot.radii_m
        self.odometry = EncoderOdometry(left, robot.track_width_m,
                                        wheel_radius_right_m=None if right == left else right)
        self.odometry.reset(*start_pose)
        self.latency = LatencyCompensator(estimator_cfg, period_s) if estimator_cfg.enabled else None
        self.localisation = localisation_cfg if localisation_cfg is not None else LocalisationConfig()
        self.fusion: PoseFusion | None = None
        #: The geometry the fusion started from (``None``: the configured one).
        self.start_geometry = geometry
        self.blend = BlendedPose(self.localisation.blend_tau_s)
        if self.localisation.enabled:
            self.fusion = PoseFusion(geometry or configured_geometry(robot), self.localisation.tuning(),
                                     pose=start_pose)
        self._reorigin_silence_s = estimator_cfg.reorigin_silence_s
        self._stepped = False  # a cycle ran before (its command is in flight)
        self._last_encoder_time: float | None = None
        self._last_angles: tuple[float, float] | None = None
        self._reorigin_pending = False
        self.reorigins = 0
        #: External poses received (fused or not), and when the newest was.
        self.poses_received = 0
        self.last_received_s: float | None = None
        #: Since when every pose received was rejected (``None``: the newest was fused, or none came).
        self.rejecting_since_s: float | None = None
        #: Gyro samples received, and when the newest came.
        self.rates_received = 0
        self.last_rate_s: float | None = None
        #: The time of the first cycle (the pose timeout counts from it until a pose comes).
        self.first_step_s: float | None = None
        #: The normalised innovation squared of the newest pose fused or rejected (NaN before one).
        self.last_nis = _NAN
        #: Each source's frame onto the estimate's (a source's reset re-aligned, not fused).
        self.frames = FrameAligner()
        # The fused estimate at each cycle's newest sample, as far back as the fusion's horizon.
        self._history: deque[tuple[float, Pose]] = deque(
            maxlen=math.ceil(self.localisation.horizon_s / period_s) + 4)

    @property
    def pose(self) -> Pose:
        """The pose the controller tracks at the newest sample: fused and blended, or the odometry's."""
        if self.fusion is None:
            return self.odometry.pose
        return self.blend.pose(self.fusion.pose)

    def pose_watch(self) -> tuple[float | None, float | None]:
        """``(pose_time_s, rejecting_since_s)`` for the supervisor's pose triggers; ``(None, None)``: fusion off.

        ``pose_time_s`` is when the newest external pose was received, or
        the first cycle's time before the first one.
        """
        if self.fusion is None:
            return None, None
        t = self.last_received_s if self.last_received_s is not None else self.first_step_s
        return t, self.rejecting_since_s

    def estimate_at(self, t_s: float) -> Pose:
        """The fused estimate at a past time ``t_s`` (interpolated between cycles; the oldest kept before)."""
        assert self.fusion is not None
        newer = (self.fusion.time_s, self.fusion.pose)
        for older in reversed(self._history):
            if older[0] <= t_s:
                t0, p0 = older
                t1, p1 = newer
                f = min((t_s - t0) / (t1 - t0), 1.0) if t1 > t0 else 1.0
                dth = (p1[2] - p0[2] + math.pi) % (2.0 * math.pi) - math.pi
                return p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1]), p0[2] + f * dth
            newer = older
        return newer[1]

    def reset_blend(self) -> None:
        """Hand the controller the fused estimate itself from now on (the controller is reset from it)."""
        self.blend.clear()

    def step(self, drives: tuple[DriveFeedback, DriveFeedback], enc_t: float | None, now: float, dt: float,
             prev_cmd: tuple[float, float], robot: RobotConfig,
             external: Sequence[PoseMeasurement] = (), yaw_rates: Sequence[YawRateSample] = ()) -> Pose:
        """The pose for this cycle: at the newest sample (time ``enc_t``), fused, delay predicted.

        ``prev_cmd`` is the (left, right) command the previous cycle streamed
        (in flight since ``now - dt``), ``robot`` the geometry and limits now,
        ``external`` the external poses and ``yaw_rates`` the gyro samples
        that arrived since the last cycle (on the robot's clock). Returns the
        latency-compensated pose when the ``[estimator]`` section asks, else
        the (fused) pose at the sample.
        """
        if self.first_step_s is None:
            self.first_step_s = now
        increments = self._odometry_step(drives, enc_t, now, robot)
        if self.fusion is not None:
            self._fuse(self.fusion, increments, external, now, dt, yaw_rates)
        pose = self.pose
        latency = self.latency
        if latency is not None:
            # Latency compensation: the pose when this cycle's command will act,
            # the commands in flight integrated with (6) from the sample.
            if self._stepped:
                latency.note_command(now - dt, *wheels_to_body(*prev_cmd, robot))
            if enc_t is not None:
                pose = latency.predict(pose, enc_t, now)
        self._stepped = True
        return pose

    def _odometry_step(self, drives: tuple[DriveFeedback, DriveFeedback], enc_t: float | None, now: float,
                       robot: RobotConfig) -> list[Increment]:
        """Integrate the encoder samples since the last cycle; their ``(time, dphi_l, dphi_r)`` for the fusion."""
        left, right = drives
        increments: list[Increment] = []
        silence, t_l, t_r = self._reorigin_silence_s, left.heartbeat_time_s, right.heartbeat_time_s
        if t_l is None or not now - t_l <= silence or t_r is None or not now - t_r <= silence:
            self._reorigin_pending = True  # a drive went silent: it may come back rebooted
        if enc_t is None or enc_t == self._last_encoder_time:
            return increments
        angles = (left.wheel_angle_rad, right.wheel_angle_rad)
        vmax = robot.max_wheel_speed_radps
        last, t_last = self._last_angles, self._last_encoder_time
        if self._reorigin_pending or not plausible_increment(last, t_last, angles, enc_t, vmax):
            # A drive came back after a silence (a reboot restarts its
            # count at 0), or a wheel "moved" faster than it can (a finite
            # but corrupt sample): keep the pose, take this sample as the
            # new origin; counted. (Motion during a silence is lost.)
            if last is not None:
                self.odometry.reset(*self.odometry.pose)
                self.reorigins += 1
            self._reorigin_pending = False
        elif last is not None and t_last is not None:
            # Each wheel's speed is taken as constant between two updates (an arc); at one update
            # a period a hard acceleration within it bends that arc, so every sample of the stream
            # is integrated: each must follow plausibly from the one before, as the newest must.
            pairs = timed_samples_between(left.encoder_samples, right.encoder_samples, last, t_last, vmax)
            self.odometry.update_many(pairs)
            if self.fusion is not None:   # the fusion takes the increments; odometry alone needs none
                p_l, p_r = last
                for t, a_l, a_r in pairs:
                    increments.append((t, a_l - p_l, a_r - p_r))
                    p_l, p_r = a_l, a_r
                increments.append((enc_t, angles[0] - p_l, angles[1] - p_r))
        self._last_encoder_time = enc_t
        self._last_angles = angles
        self.odometry.update(*angles)
        return increments

    def _fuse(self, fusion: PoseFusion, increments: list[Increment], external: Sequence[PoseMeasurement],
              now: float, dt: float, yaw_rates: Sequence[YawRateSample]) -> None:
        """Predict over this cycle's increments, fuse what arrived, let the corrections in."""
        before = fusion.pose
        fusion.predict(increments)
        self.blend.move(before, fusion.pose)
        if yaw_rates:
            self.rates_received += len(yaw_rates)
            self.last_rate_s = now
        gyro = fusion.take_yaw_rates(yaw_rates, now)
        if gyro is not None and gyro.verdict == FUSED:
            self.blend.correct(gyro.correction)
        cfg = self.localisation
        for m in external:
            self.poses_received += 1
            self.last_received_s = now
            aligned = self.frames.align(m, self.estimate_at)
            if aligned is None:   # the first pose of a source's new frame: it set the alignment
                continue
            out = fusion.fuse(floored(aligned, cfg), now)
            if math.isfinite(out.nis):
                self.last_nis = out.nis
            if out.verdict == FUSED:
                self.blend.correct(out.correction)
                self.rejecting_since_s = None
            elif self.rejecting_since_s is None:
                self.rejecting_since_s = now
        self.blend.advance(dt)
        self._history.append((fusion.time_s, fusion.pose))

    def uncertainty(self) -> tuple[float, float]:
        """``(position sigma along its worst direction, heading sigma)`` of the fused pose; NaN without fusion."""
        if self.fusion is None:
            return _NAN, _NAN
        return self.fusion.position_sigma_m(), self.fusion.heading_sigma_rad()

    def geometry(self) -> Geometry | None:
        """The geometry the fusion integrates with now (``None`` without fusion)."""
        return self.fusion.geometry if self.fusion is not None else None
