"""The geometry fit on data made by the exact model: recovered, uncertain as it says, refused when unobservable."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from firmware_model.fusion import Geometry
from firmware_model.fusion.motion import step
from hil_sim.calibration_data import CalibrationInputError, PoseTrack, Recording, WheelAngles
from hil_sim.calibration_fit import estimate_time_offset, fit_geometry, online_estimate

R0, B0 = 0.05, 0.30
TRUE = (R0 * 1.005, R0, B0 * 1.02)   # the case: left radius +0.5 %, track +2 %
ENC_DT = 0.01


def _wheel_rates(t: float, turning: bool) -> tuple[float, float]:
    """0.3 m/s; with ``turning``, a turn rate that swings +-0.8 rad/s every 10 s (both ways), straights between."""
    v = 0.3
    w = 0.8 * math.sin(2 * math.pi * t / 10.0) if turning and (t % 10.0) < 6.0 else 0.0
    return (v - 0.5 * w * B0) / R0, (v + 0.5 * w * B0) / R0


def _record(duration_s: float = 60.0, *, turning: bool = True, pose_sigma_m: float = 0.0,
            heading_sigma_rad: float = 0.0, seed: int = 1) -> Recording:
    """Drive the true robot (the fusion's exact arc), encoder angles at 100 Hz, poses at 20 Hz."""
    rng = random.Random(seed)
    s: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.3, *TRUE)
    t, left, right = [0.0], [0.0], [0.0]
    poses = [(0.0, 0.0, 0.0, 0.3)]
    for k in range(1, round(duration_s / ENC_DT) + 1):
        wl, wr = _wheel_rates(k * ENC_DT, turning)
        s = step(s, wl * ENC_DT, wr * ENC_DT)
        t.append(k * ENC_DT)
        left.append(left[-1] + wl * ENC_DT)
        right.append(right[-1] + wr * ENC_DT)
        if k % 5 == 0:
            poses.append((k * ENC_DT, s[0] + rng.gauss(0, pose_sigma_m), s[1] + rng.gauss(0, pose_sigma_m),
                          s[2] + rng.gauss(0, heading_sigma_rad)))
    p = np.array(poses)
    return Recording("synthetic", WheelAngles(np.array(t), np.array(left), np.array(right)),
                     PoseTrack(p[:, 0], p[:, 1], p[:, 2], p[:, 3]), "model", "model")


def test_exact_data_gives_the_true_geometry() -> None:
    # The fit's model is the data's: only rounding and the window's sub-sample arcs remain.
    g = fit_geometry([_record()]).geometry
    assert g.wheel_radius_left_m == pytest.approx(TRUE[0], rel=1e-7)
    assert g.wheel_radius_right_m == pytest.approx(TRUE[1], rel=1e-7)
    assert g.track_width_m == pytest.approx(TRUE[2], rel=1e-7)
    assert g.sigma_left_m < 1e-8


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_with_noisy_poses_the_error_is_within_three_of_its_sigmas(seed: int) -> None:
    # Motion-capture-like poses: 2 mm and 2 mrad noise. The sigma says how far off the estimate is
    # (conservatively: windows sharing an end pose have anti-correlated errors, which it ignores).
    fit = fit_geometry([_record(pose_sigma_m=0.002, heading_sigma_rad=0.002, seed=seed)], window_s=2.0)
    g = fit.geometry
    for est, sigma, true in ((g.wheel_radius_left_m, g.sigma_left_m, TRUE[0]),
                             (g.wheel_radius_right_m, g.sigma_right_m, TRUE[1]),
                             (g.track_width_m, g.sigma_track_m, TRUE[2])):
        assert abs(est - true) < 3.0 * sigma
        assert sigma < 0.002 * true   # 2 mm / 0.6 m per window over 30 windows: about 0.1 %


def test_two_recordings_are_fitted_together() -> None:
    one = fit_geometry([_record(30.0, pose_sigma_m=0.002, seed=4)], window_s=2.0)
    two = fit_geometry([_record(30.0, pose_sigma_m=0.002, seed=4), _record(30.0, pose_sigma_m=0.002, seed=5)],
                       window_s=2.0)
    assert two.windows == 2 * one.windows
    assert two.geometry.sigma_track_m < one.geometry.sigma_track_m


def test_a_run_that_never_turns_is_refused() -> None:
    # Straight only: dtheta = v Phi_r - u Phi_l with Phi_l = Phi_r * r_r/r_l in every window: singular.
    with pytest.raises(CalibrationInputError, match="turn"):
        fit_geometry([_record(30.0, turning=False)])


def test_too_short_a_run_is_refused() -> None:
    with pytest.raises(CalibrationInputError, match="too short"):
        fit_geometry([_record(2.0)])


def test_the_online_estimator_learns_what_the_fit_finds() -> None:
    # The robot's own EKF over the same data (issue 26's online estimate) agrees with the batch fit.
    rec = _record(60.0)
    fit = fit_geometry([rec]).geometry
    online = online_estimate([rec], Geometry(R0, R0, B0))
    assert online.wheel_radius_left_m == pytest.approx(fit.wheel_radius_left_m, rel=2e-4)
    assert online.wheel_radius_right_m == pytest.approx(fit.wheel_radius_right_m, rel=2e-4)
    assert online.track_width_m == pytest.approx(fit.track_width_m, rel=5e-4)


def test_the_pose_clock_offset_is_found_to_the_millisecond() -> None:
    # Poses stamped 3.217 s late on another clock; the robot stands for 1 s first (a run's arming).
    rec = _record(40.0)
    still = 100
    t = np.concatenate((rec.wheels.t_s[:still], rec.wheels.t_s + rec.wheels.t_s[still]))
    wheels = WheelAngles(t, np.concatenate((np.zeros(still), rec.wheels.left_rad)),
                         np.concatenate((np.zeros(still), rec.wheels.right_rad)))
    p = rec.poses
    late = PoseTrack(np.concatenate(([0.0], p.t_s + 1.0)) + 3.217, np.concatenate(([p.x1_m[0]], p.x1_m)),
                     np.concatenate(([p.x2_m[0]], p.x2_m)), np.concatenate(([p.theta_rad[0]], p.theta_rad)))
    assert estimate_time_offset(wheels, late) == pytest.approx(-3.217, abs=1e-3)
