"""FirmwareLoop with [localisation] on: the controller tracks the fused pose, and so the world.

A true robot whose left wheel is 0.5 % larger than configured drives the
figure-eight in AUTO behind perfect drives; the loop reads its encoders and,
with fusion, a noisy external pose at 10 Hz, 50 ms late. The wheel odometry
alone is precise and wrong: the robot follows its odometry and drifts in the
world; fused, it follows the world.
"""

from __future__ import annotations

import math
import random

from firmware_model.controller_config import ControllerConfig
from firmware_model.estimate import floored
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, DriveFeedback
from firmware_model.fusion.calibration import calibration_tables, geometry_from_tables
from firmware_model.fusion.config import LocalisationConfig
from firmware_model.fusion.filter import Geometry, PoseMeasurement
from firmware_model.fusion.frames import SourcePose, Transform
from firmware_model.fusion.gyro import YawRateSample
from firmware_model.latency import EstimatorConfig
from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.odometry import integrate_arc
from firmware_model.reference import build_reference, initial_pose
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.supervisor_io import NO_REQUESTS, DriveAction, Mode, OperatorRequests

T = 0.05
ROBOT = RobotConfig()
SCENARIO = ScenarioConfig(duration_s=30.0)


#: A frame change of the external source: a pose ``p`` of the world is ``R(0.5) p_new + (0.7, -0.4)``.
NEW_FRAME: Transform = (0.7, -0.4, 0.5)


def _in_new_frame(x1: float, x2: float, th: float) -> tuple[float, float, float]:
    dx, dy, dth = NEW_FRAME
    c, s = math.cos(dth), math.sin(dth)
    return c * (x1 - dx) + s * (x2 - dy), -s * (x1 - dx) + c * (x2 - dy), th - dth


def _drive(localisation: LocalisationConfig, *, seed: int = 5, reset_at_s: float | None = None,
           commands: list[tuple[float, float]] | None = None, poses: bool = True) -> tuple[float, FirmwareLoop]:
    """True RMS position error against the reference (after 5 s) of a run, and the loop.

    ``reset_at_s``: the source sends its heading too, and from then on its poses are in
    :data:`NEW_FRAME`, numbered frame 1 (MAVLink's reset_counter); ``commands`` collects the
    wheel commands; ``poses`` False: no external pose. With ``[localisation] gyro`` on, a perfect
    gyro: each cycle one sample, the true heading change over the cycle divided by the period.
    """
    ref = build_reference(SCENARIO, T)
    start = initial_pose(SCENARIO, ref)
    loop = FirmwareLoop(ROBOT, ControllerConfig(period_s=T), FailsafeConfig(), ref, start,
                        estimator_cfg=EstimatorConfig(), scenario_cfg=SCENARIO, localisation_cfg=localisation)
    rng = random.Random(seed)
    pose, angles, cmd, arm_s = start, [0.0, 0.0], (0.0, 0.0), None
    r_true = (ROBOT.wheel_radius_m * 1.005, ROBOT.wheel_radius_m)
    pending: list[tuple[float, PoseMeasurement]] = []
    errors: list[float] = []
    requests = OperatorRequests(arm=True, mode=Mode.AUTO)
    theta_before = pose[2]
    for k in range(round(SCENARIO.duration_s / T) + 40):
        now = k * T
        rates = (YawRateSample(now, (pose[2] - theta_before) / T),) if localisation.gyro and k > 0 else ()
        theta_before = pose[2]
        armed = arm_s is not None
        fb = tuple(DriveFeedback(heartbeat_time_s=now, axis_state=AXIS_STATE_CLOSED_LOOP_CONTROL if armed
                                 else AXIS_STATE_IDLE, closed_loop_confirmed=armed, arm_request_time_s=arm_s,
                                 encoder_time_s=now, wheel_angle_rad=angles[i], wheel_speed_radps=cmd[i],
                                 bus_voltage_v=24.0) for i in range(2))
        if k % 2 == 0 and poses and reset_at_s is None:   # 10 Hz, 2 cm, 50 ms late, stamped when true
            pending.append((now + 0.05, PoseMeasurement(now, pose[0] + rng.gauss(0, 0.02), pose[1] + rng.gauss(0, 0.02),
                                                        None, 4e-4, 0.0, 4e-4)))
        elif k % 2 == 0 and poses:   # the same with a heading (1 deg), in a new frame after the reset
            x1, x2, th = pose[0] + rng.gauss(0, 0.02), pose[1] + rng.gauss(0, 0.02), pose[2] + rng.gauss(0, 0.0175)
            frame = None
            if now >= reset_at_s:
                x1, x2, th = _in_new_frame(x1, x2, th)
                frame = 1
            pending.append((now + 0.05, SourcePose(now, x1, x2, th, 4e-4, 0.0, 4e-4, 0.0175 ** 2, "test", frame)))
        arrived = tuple(m for t, m in pending if t <= now + 1e-9)
        pending = [(t, m) for t, m in pending if t > now + 1e-9]
        out = loop.step(LoopInputs(now, fb, 0, None, None, requests, None, arrived, rates))  # type: ignore[arg-type]
        requests = NO_REQUESTS
        if out.drive_action is DriveAction.REQUEST_ARM:
            arm_s = now
        cmd = out.wheel_cmd_radps if out.wheel_cmd_radps is not None else (0.0, 0.0)
        if commands is not None:
            commands.append(cmd)
        dl, dr = cmd[0] * T, cmd[1] * T
        pose = integrate_arc(*pose, dl, dr, r_true[0], ROBOT.track_width_m, r_true[1])
        angles = [angles[0] + dl, angles[1] + dr]
        ref_k = out.status.ref_k
        if ref_k >= 100:
            xd, yd, _ = ref.pose(ref_k)
            errors.append(math.hypot(pose[0] - xd, pose[1] - yd))
    return math.sqrt(sum(e * e for e in errors) / len(errors)), loop


def test_fused_the_robot_tracks_the_world_where_odometry_alone_drifts() -> None:
    odometry_only, _ = _drive(LocalisationConfig(enabled=False))
    fused, loop = _drive(LocalisationConfig(enabled=True))
    # Measured (these seeds): 0.139 m on odometry alone, 0.027 m fused (0.012 m with blend_tau_s = "none":
    # the 3 s blend trades accuracy for smooth commands, here mostly while the geometry is learnt in
    # the first seconds); the claim is a factor of 4 at least.
    assert fused < 0.25 * odometry_only
    assert fused < 0.03
    g = loop.estimate.geometry()
    assert g is not None and abs(g.wheel_radius_left_m / (ROBOT.wheel_radius_m * 1.005) - 1) < 0.003
    status = loop.step(LoopInputs(100.0, loop_feedback_idle(), 0, None, None, NO_REQUESTS)).status
    assert status.position_sigma_m > 0 and math.isfinite(status.wheel_radius_left_est_m)


def test_a_gyro_alone_keeps_the_heading_the_odometry_loses() -> None:
    # No external pose: the 0.5 % radius difference turns the odometry's heading by 2 * 0.0025 * v / b
    # = 0.005 rad/s, which the figure-eight turns into metres of drift; the gyro (fused through the
    # loop's yaw_rates) holds the heading, leaving the along-track scale error (0.25 %) and the bias's
    # ambiguity with that radius difference at constant speed (the bias prior of a calibrated board).
    # Measured (this seed): 0.139 m on odometry alone, 0.017 m with the gyro; the claim is 3x (the
    # issue's target in the robustness study).
    odometry_only, _ = _drive(LocalisationConfig(enabled=False))
    gyro_only, loop = _drive(LocalisationConfig(enabled=True, gyro=True), poses=False)
    assert gyro_only < odometry_only / 3
    fusion = loop.estimate.fusion
    assert fusion is not None and fusion.counts.gyro_fused > 500 and fusion.counts.fused == 0
    assert loop.estimate.rates_received > 500


def loop_feedback_idle() -> tuple[DriveFeedback, DriveFeedback]:
    fb = DriveFeedback(heartbeat_time_s=100.0, axis_state=AXIS_STATE_IDLE, encoder_time_s=None)
    return fb, fb


def test_without_fusion_the_status_says_nothing_was_estimated() -> None:
    _, loop = _drive(LocalisationConfig(enabled=False))
    status = loop.step(LoopInputs(100.0, loop_feedback_idle(), 0, None, None, NO_REQUESTS)).status
    assert math.isnan(status.position_sigma_m) and math.isnan(status.track_width_est_m)
    assert (status.x1_odom_m, status.x2_odom_m) == loop.odometry.pose[:2]


def test_a_measurement_without_covariance_gets_the_configured_one_and_the_floor_holds() -> None:
    cfg = LocalisationConfig(default_position_sigma_m=0.05, min_position_sigma_m=0.01)
    unknown = floored(PoseMeasurement(1.0, 0.0, 0.0, 0.1, math.nan, math.nan, math.nan, math.nan), cfg)
    assert (unknown.var_x1_m2, unknown.var_x2_m2, unknown.cov_x1x2_m2) == (0.05 ** 2, 0.05 ** 2, 0.0)
    assert unknown.var_theta_rad2 == cfg.default_heading_sigma_rad ** 2
    # 1 mm claimed, 1 cm floor: raised, keeping the correlation coefficient (0.5).
    tiny = floored(PoseMeasurement(1.0, 0.0, 0.0, None, 1e-6, 5e-7, 1e-6), cfg)
    assert tiny.var_x1_m2 == tiny.var_x2_m2 == 1e-4 and math.isclose(tiny.cov_x1x2_m2, 0.5e-4)


def test_a_calibration_round_trips_through_its_tables() -> None:
    g = Geometry(0.05025, 0.04999, 0.306, 1e-5, 2e-5, 3e-4)
    tables = calibration_tables(g)
    assert tables["robot"]["wheel_radius_m"] == 0.5 * (0.05025 + 0.04999)
    assert geometry_from_tables(tables, "cal.toml") == g


def _peak_second_difference(commands: list[tuple[float, float]], start: int) -> float:
    return max(abs(a[i] - 2 * b[i] + c[i]) for a, b, c in zip(commands[start:], commands[start + 1:],
                                                               commands[start + 2:], strict=False)
               for i in (0, 1))


def test_a_source_reset_is_re_aligned_no_jump_in_the_wheel_commands_and_the_world_still_tracked() -> None:
    cfg = LocalisationConfig(enabled=True)
    steady: list[tuple[float, float]] = []
    reset: list[tuple[float, float]] = []
    rms_steady, _ = _drive(cfg, reset_at_s=math.inf, commands=steady)
    rms_reset, loop = _drive(cfg, reset_at_s=15.0, commands=reset)
    # The new frame is 0.8 m and 29 deg away: fused as it came it would be refused by the gate (or
    # drive the robot 0.8 m off its path). Re-aligned on its first pose, nothing moves: the wheel
    # commands' second difference from the reset on (step 300) stays what it is without a reset.
    assert loop.estimate.frames.aligned == 1
    assert _peak_second_difference(reset, 300) <= 1.5 * _peak_second_difference(steady, 300)
    assert loop.estimate.fusion is not None and loop.estimate.fusion.counts.rejected <= 1   # as without reset
    # The world is still tracked: what the estimate got wrong at the reset stays (the new frame says
    # nothing about the old), so a little worse; measured 1.10x here, 1.06x..1.31x over six seeds.
    assert rms_reset < 1.5 * rms_steady


def test_with_fusion_on_and_no_source_the_loop_warns_once_the_pose_timeout_has_passed() -> None:
    ref = build_reference(SCENARIO, T)
    loop = FirmwareLoop(ROBOT, ControllerConfig(period_s=T), FailsafeConfig(), ref, initial_pose(SCENARIO, ref),
                        estimator_cfg=EstimatorConfig(), scenario_cfg=SCENARIO,
                        localisation_cfg=LocalisationConfig(enabled=True))
    warned = []
    for k in range(30):   # 1.5 s; the timeout is 1 s, counted from the first cycle
        fb = DriveFeedback(heartbeat_time_s=k * T, axis_state=AXIS_STATE_IDLE, encoder_time_s=k * T)
        out = loop.step(LoopInputs(k * T, (fb, fb), 0, None, None, NO_REQUESTS))
        warned += [(k, e.triggers) for e in out.events if e.triggers]
    assert warned == [(21, ("pose_source_stale",))]   # 1.05 s > 1 s at k = 21 (k = 20 is at the limit)
