"""The gyro in PoseFusion: its integral, the heading-increment update (G1)-(G5), the bias state, late fusion."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from firmware_model.fusion import FUSED, FusionTuning, Geometry, GyroTuning, PoseFusion, PoseMeasurement
from firmware_model.fusion.gyro import BIAS, CLONE, GyroIntegrator, HeadingIncrement, YawRateSample
from firmware_model.fusion.motion import step
from firmware_model.fusion.update import heading_update

R0, B0 = 0.05, 0.30
NOMINAL = Geometry(R0, R0, B0)
ENC_DT = 0.01
GYRO = GyroTuning(noise_density=2e-4, bias_walk=1e-5, initial_bias_sigma_radps=0.02, max_gap_s=0.05)
#: A board that calibrated its gyro at rest when it booted (ArduPilot, PX4): a few mrad/s left.
CALIBRATED = GyroTuning(noise_density=2e-4, bias_walk=1e-5, initial_bias_sigma_radps=0.003, max_gap_s=0.05)


def _turn_rate(t: float) -> float:
    return 0.6 * math.sin(2 * math.pi * t / 12.0)


def _wheels(t: float, stops: bool = False) -> tuple[float, float]:
    """The wheel increments over one encoder sample: 0.3 m/s, a turn rate swinging +-0.6 rad/s.

    With ``stops`` the robot stands still for the first 2 s of every 6 s.
    """
    if stops and t % 6.0 < 2.0:
        return 0.0, 0.0
    v, w = 0.3, _turn_rate(t)
    return (v - 0.5 * w * B0) / R0 * ENC_DT, (v + 0.5 * w * B0) / R0 * ENC_DT


def _gyro_drive(fusion: PoseFusion | None, true_geometry: tuple[float, float, float], *, duration_s: float,
                bias_radps: float = 0.0, noise_density: float = 2e-4, seed: int = 5,
                stops: bool = False) -> list[float]:
    """Drive the true robot; feed its encoder increments and (when the fusion has one) a gyro at 100 Hz.

    The gyro sample at t is the true heading change over its 10 ms divided by 10 ms, plus the bias and
    white noise of density ``noise_density`` (sigma = density * sqrt(100 Hz)). Returns the heading error
    (fused minus true) at each 50 ms cycle.
    """
    rng = random.Random(seed)
    true: tuple[float, ...] = (0.0, 0.0, 0.0, *true_geometry)
    samples: list[tuple[float, float, float]] = []
    rates: list[YawRateSample] = []
    errors: list[float] = []
    sigma = noise_density * math.sqrt(1.0 / ENC_DT)
    assert fusion is not None
    for k in range(1, round(duration_s / ENC_DT) + 1):
        t = k * ENC_DT
        dl, dr = _wheels(t, stops)
        th0 = true[2]
        true = step(true, dl, dr)  # type: ignore[arg-type]
        samples.append((t, dl, dr))
        rates.append(YawRateSample(t, (true[2] - th0) / ENC_DT + bias_radps + rng.gauss(0.0, sigma)))
        if k % 5 == 0:
            fusion.predict(samples)
            fusion.take_yaw_rates(rates, t)
            samples, rates = [], []
            errors.append(fusion.pose[2] - true[2])
    return errors


def test_the_integrator_is_the_sum_of_rate_times_interval_linear_between_samples() -> None:
    # Samples at 0, 0.01, 0.02 with rates (ignored: a run's first), 1.0, 3.0 rad/s:
    # Theta(0.01) = 0.01, Theta(0.02) = 0.01 + 0.03 = 0.04, Theta(0.015) = (0.01 + 0.04) / 2.
    g = GyroIntegrator(max_gap_s=0.05)
    for t, w in ((0.0, 9.0), (0.01, 1.0), (0.02, 3.0)):
        g.add(YawRateSample(t, w))
    assert g.angle_at(0.02) - g.angle_at(0.0) == pytest.approx(0.04, abs=1e-15)
    assert g.angle_at(0.015) == pytest.approx(0.025, abs=1e-15)
    assert g.covers(0.0) and g.covers(0.02) and not g.covers(0.021)


def test_a_gap_or_a_non_finite_sample_starts_a_new_run() -> None:
    g = GyroIntegrator(max_gap_s=0.05)
    for t in (0.0, 0.01, 0.1):   # 90 ms > 50 ms: a gap
        g.add(YawRateSample(t, 1.0))
    assert (g.start_s, g.gaps) == (0.1, 1)
    g.add(YawRateSample(0.11, math.nan))
    assert (g.start_s, g.refused) == (None, 1)


def test_the_heading_update_is_the_kalman_update_of_h_then_the_clone_is_retaken() -> None:
    # (G2)-(G4) by the textbook: H = e_theta + dt e_b - e_c, K = P H^T / (H P H^T + R),
    # x+ = x + K (z - H x), P+ = (I - K H) P; then (G5) copies theta's row and column to the clone's.
    rng = np.random.default_rng(1)
    a = rng.normal(size=(8, 8))
    p = a @ a.T * 1e-4 + np.eye(8) * 1e-5
    x = (0.1, 0.2, 0.3, R0, R0, B0, 0.01, 0.25)
    inc = HeadingIncrement(0.06, 0.05, 4e-9)
    h = np.zeros(8)
    h[2], h[BIAS], h[CLONE] = 1.0, 0.05, -1.0
    s = h @ p @ h + inc.var_rad2
    k = p @ h / s
    y = 0.06 - (0.3 - 0.25 + 0.01 * 0.05)
    x_ref = np.array(x) + k * y
    p_ref = (np.eye(8) - np.outer(k, h)) @ p
    x_ref[CLONE] = x_ref[2]
    p_ref[CLONE, :] = p_ref[2, :]
    p_ref[:, CLONE] = p_ref[:, 2]
    result = heading_update(x, p, inc)
    assert result is not None
    x_new, p_new, y_out, nis = result
    assert y_out == pytest.approx(y, abs=1e-15) and nis == pytest.approx(y * y / s, rel=1e-12)
    assert np.allclose(x_new, x_ref, rtol=0, atol=1e-14)
    assert np.allclose(p_new, 0.5 * (p_ref + p_ref.T), rtol=0, atol=1e-16)


def test_a_gyro_holds_the_heading_the_wheels_lose_to_a_geometry_error() -> None:
    # Left wheel 1 % large, right 1 % small, track 3 % wide: the wheels' heading runs off by
    # 2 * 0.01 * v / b = 0.02 rad/s on top of 3 % of every turn, about 0.6 rad in 30 s. With the gyro
    # (no bias) and the geometry learnt, the heading stays within a few hundredths of a radian. (At a
    # constant speed the radius difference and a bias turn the heading alike: the bias's prior, a
    # board calibrated at rest, is what tells them apart here.)
    truth = (R0 * 1.01, R0 * 0.99, B0 * 1.03)
    wheels_only = PoseFusion(NOMINAL, FusionTuning())   # no gyro: its samples unused
    dead = _gyro_drive(wheels_only, truth, duration_s=30.0)
    with_gyro = PoseFusion(NOMINAL, FusionTuning(gyro=CALIBRATED))
    fused = _gyro_drive(with_gyro, truth, duration_s=30.0)
    assert max(abs(e) for e in dead) > 0.5
    assert max(abs(e) for e in fused) < 0.1 * max(abs(e) for e in dead)
    assert with_gyro.counts.gyro_fused > 500 and with_gyro.counts.gyro_rejected == 0


def test_the_bias_is_learnt_where_the_robot_stands_still() -> None:
    # A 0.02 rad/s bias (1.1 deg/s, an uncalibrated MEMS gyro) on a true geometry. At a constant speed
    # a bias and a radius difference turn the heading alike; standing still (2 s of every 6 s) the
    # wheels say the robot does not turn, which leaves the gyro's reading to the bias: learnt to well
    # under its initial sigma of 0.02 rad/s.
    f = PoseFusion(NOMINAL, FusionTuning(gyro=GYRO))
    errors = _gyro_drive(f, (R0, R0, B0), duration_s=30.0, bias_radps=0.02, stops=True)
    bias = f.gyro_bias
    assert bias is not None
    assert abs(bias[0] - 0.02) < 2e-3 and bias[1] < 2e-3
    assert max(abs(e) for e in errors[100:]) < 0.02


def test_the_track_width_relative_to_the_radii_is_learnt_from_the_gyro() -> None:
    # Track 3 % wide: the gyro sees how far the robot turns, the wheels how far they turned, so b / r
    # is learnt (the scale is not: nothing measures distance); its error is well under 1 %.
    f = PoseFusion(NOMINAL, FusionTuning(gyro=GYRO))
    _gyro_drive(f, (R0, R0, B0 * 1.03), duration_s=60.0)
    g = f.geometry
    ratio = (g.track_width_m / (0.5 * (g.wheel_radius_left_m + g.wheel_radius_right_m))) / (B0 * 1.03 / R0)
    assert abs(ratio - 1.0) < 0.01


def _replay_case(late: bool) -> PoseFusion:
    """Gyro increments every cycle, one pose stamped at 0.5 s: fused on time, or at 1.0 s (late)."""
    f = PoseFusion(NOMINAL, FusionTuning(gyro=GYRO))
    m = PoseMeasurement(0.5, 0.16, 0.01, 0.02, 1e-4, 0.0, 1e-4, 1e-3)
    for c in range(20):
        t_end = (c + 1) * 5 * ENC_DT
        ts = [t_end - (4 - i) * ENC_DT for i in range(5)]
        f.predict([(t, *_wheels(t)) for t in ts])
        f.take_yaw_rates([YawRateSample(t, _turn_rate(t) + 0.003) for t in ts], t_end)
        if c == 9 and not late:
            assert f.fuse(m, 0.5).verdict == FUSED
    if late:
        assert f.fuse(m, 1.0).verdict == FUSED
    return f


def test_a_late_pose_keeps_the_gyro_fusions_made_after_its_stamp() -> None:
    # On time, node 0.5 s has [gyro, pose] and every later node its gyro update. Late, the pose goes into
    # node 0.5 s after its gyro update, and the replay fuses each later node's gyro increment again
    # (the same z over the same interval, at the same linearisation): the same arithmetic.
    on_time, late = _replay_case(False), _replay_case(True)
    assert late.counts.late == 1
    assert late.pose == pytest.approx(on_time.pose, abs=1e-12)
    assert late.gyro_bias == pytest.approx(on_time.gyro_bias, abs=1e-12)
    assert late.covariance == pytest.approx(on_time.covariance, abs=1e-15)


def test_reset_keeps_the_bias_and_restarts_the_clone_at_the_new_heading() -> None:
    f = PoseFusion(NOMINAL, FusionTuning(gyro=GYRO))
    _gyro_drive(f, (R0, R0, B0), duration_s=10.0, bias_radps=0.02)
    bias = f.gyro_bias
    f.reset((1.0, 2.0, 0.5), 10.0)
    assert f.pose == (1.0, 2.0, 0.5) and f.gyro_bias == bias
    assert f._x[CLONE] == 0.5   # noqa: SLF001 - the clone is the new heading


def test_without_a_gyro_samples_are_ignored_and_the_state_has_six_entries() -> None:
    f = PoseFusion(NOMINAL, FusionTuning())
    assert f.take_yaw_rates([YawRateSample(0.01, 1.0)], 0.01) is None
    assert f.gyro_bias is None and f.covariance.shape == (6, 6)
