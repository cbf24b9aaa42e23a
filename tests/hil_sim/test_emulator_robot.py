"""RobotBody: true pose from actual wheel speeds (golden cases, true geometry, slip)."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.robot import RobotBody

ROBOT = RobotConfig(wheel_radius_m=0.05, track_width_m=0.30)
H = 0.001


def body(**changes: object) -> RobotBody:
    cfg = dataclasses.replace(EmulatorConfig(), **changes)  # type: ignore[arg-type]
    return RobotBody(ROBOT, cfg, random.Random(7))


def run_constant(b: RobotBody, wl: float, wr: float, n: int) -> None:
    b.run([wl] * n, [wr] * n, H)


def test_equal_wheel_speeds_drive_straight() -> None:
    b = body()
    run_constant(b, 10.0, 10.0, 2000)
    # 10 rad/s * 0.05 m = 0.5 m/s for 2 s = 1.0 m along x, no turn.
    assert b.pose == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    assert b.distance_m == pytest.approx(1.0, abs=1e-12)


def test_straight_line_follows_the_initial_heading() -> None:
    b = RobotBody(ROBOT, EmulatorConfig(), random.Random(0), initial_pose=(1.0, 2.0, math.pi / 2))
    run_constant(b, 4.0, 4.0, 1000)
    # 0.2 m/s for 1 s heading +y.
    assert b.pose == pytest.approx((1.0, 2.2, math.pi / 2), abs=1e-12)


def test_opposite_wheel_speeds_spin_in_place() -> None:
    b = body()
    run_constant(b, -6.0, 6.0, 1000)
    # w = (v_r - v_l) / b = (0.3 - (-0.3)) / 0.3 = 2 rad/s for 1 s; v = 0.
    assert b.pose == pytest.approx((0.0, 0.0, 2.0), abs=1e-12)


def test_constant_unequal_speeds_close_a_full_circle() -> None:
    b = body()
    # v_l = 0.2, v_r = 0.4 m/s: v = 0.3 m/s, w = 0.2 / 0.3 rad/s, radius v / w = 0.45 m.
    w = 0.2 / 0.3
    n = round(2 * math.pi / w / H)  # 9425 sub-steps: 2 pi / w = 9.42478 s
    run_constant(b, 4.0, 8.0, n)
    t = n * H
    # Exact arc: x = R sin(w t), y = R (1 - cos(w t)).
    assert b.x_m == pytest.approx(0.45 * math.sin(w * t), abs=1e-9)
    assert b.y_m == pytest.approx(0.45 * (1 - math.cos(w * t)), abs=1e-9)
    assert b.theta_rad == pytest.approx(w * t, abs=1e-12)


def test_arc_is_exact_for_large_heading_steps() -> None:
    b = body()
    # One sub-step of 0.5 s at w = 2 rad/s (1 rad turn, beyond the series branch), v = 0.3 m/s.
    b.run([0.0], [12.0], 0.5)
    r = 0.3 / 2.0
    assert b.pose == pytest.approx((r * math.sin(1.0), r * (1 - math.cos(1.0)), 1.0), abs=1e-12)


def test_larger_true_wheel_radius_goes_further() -> None:
    b = body(wheel_radius_scale=(1.02, 1.02))
    run_constant(b, 10.0, 10.0, 1000)
    # 10 rad/s * 0.051 m for 1 s.
    assert b.x_m == pytest.approx(0.51, abs=1e-12)


def test_unequal_true_radii_curve_a_straight_command() -> None:
    b = body(wheel_radius_scale=(1.0, 1.01))
    run_constant(b, 10.0, 10.0, 1000)
    # v_r - v_l = 10 * 0.05 * 0.01 = 0.005 m/s over b = 0.3 m: w = 1/60 rad/s for 1 s.
    assert b.theta_rad == pytest.approx(1.0 / 60.0, abs=1e-12)


def test_wider_true_track_turns_slower() -> None:
    b = body(track_width_scale=1.5)
    run_constant(b, -6.0, 6.0, 1000)
    # 0.6 m/s difference over 0.45 m.
    assert b.theta_rad == pytest.approx(0.6 / 0.45, abs=1e-12)


def test_mean_slip_shortens_the_path() -> None:
    b = body(slip_ratio=(0.1, 0.1))
    run_constant(b, 10.0, 10.0, 1000)
    assert b.x_m == pytest.approx(0.45, abs=1e-12)


def test_slip_noise_is_seeded() -> None:
    cfg = EmulatorConfig(slip_noise=0.05)

    def final(seed: int) -> tuple[float, float, float]:
        b = RobotBody(ROBOT, cfg, random.Random(seed))
        run_constant(b, 10.0, 10.0, 500)
        return b.pose

    assert final(1) == final(1)
    assert final(1) != final(2)
    # Noise on both wheels makes the heading wander off zero.
    assert final(1)[2] != 0.0


def _reference_run(b: RobotBody, rng: random.Random, omega_left: list[float], omega_right: list[float],
                   h_s: float, scale: tuple[float, float]) -> tuple[float, ...]:
    """RobotBody.run as it was with rng.gauss called per draw: (x, y, theta, v, w, distance)."""
    x, y, th = b.pose
    dist = 0.0
    r0, r1 = b.wheel_radius_m[0] * scale[0], b.wheel_radius_m[1] * scale[1]
    s0, s1 = b._slip
    noise = b._slip_noise
    inv_b = 1.0 / b.track_width_m
    v = w = 0.0
    for wl, wr in zip(omega_left, omega_right, strict=True):
        vl = wl * r0 * (1.0 - (s0 + rng.gauss(0.0, noise)))
        vr = wr * r1 * (1.0 - (s1 + rng.gauss(0.0, noise)))
        v = 0.5 * (vl + vr)
        w = (vr - vl) * inv_b
        d = w * h_s
        ds = v * h_s
        chord = ds * (1.0 - d * d / 24.0) if -1e-2 < d < 1e-2 else ds * math.sin(0.5 * d) / (0.5 * d)
        m = th + 0.5 * d
        x += chord * math.cos(m)
        y += chord * math.sin(m)
        th += d
        dist += abs(ds)
    return (x, y, th, v, w, b.distance_m + dist)


class _SubclassedRandom(random.Random):
    def gauss(self, mu: float = 0.0, sigma: float = 1.0) -> float:
        return super().gauss(mu, sigma)


@pytest.mark.parametrize("draws_before", [0, 1, 2])
@pytest.mark.parametrize("generator", [random.Random, _SubclassedRandom])
def test_slip_noise_draws_are_those_of_random_gauss_bit_for_bit(draws_before: int,
                                                                 generator: type[random.Random]) -> None:
    # The inline draws (random.Random's own gauss, nothing left in gauss_next) and the one-by-one
    # draws (a draw left over, a subclass) give the floats rng.gauss gives, and leave the generator
    # in the state it leaves: compared with the loop that called it, to the bit.
    cfg = EmulatorConfig(slip_noise=0.03, slip_ratio=(0.01, 0.02), wheel_radius_scale=(1.02, 0.99),
                         track_width_scale=1.01)
    feed = random.Random(5)
    rng, twin = generator(11), generator(11)
    for _ in range(draws_before):
        rng.gauss()
        twin.gauss()
    b = RobotBody(ROBOT, cfg, rng, initial_pose=(0.3, -0.2, 0.7))
    for n in (1, 7, 10, 33):
        omega_left = [feed.uniform(-12.0, 12.0) for _ in range(n)]
        omega_right = [feed.uniform(-12.0, 12.0) for _ in range(n)]
        expected = _reference_run(b, twin, omega_left, omega_right, H, (0.9, 1.1))
        b.run(omega_left, omega_right, H, scale=(0.9, 1.1))
        assert (*b.pose, b.speed_mps, b.yaw_rate_radps, b.distance_m) == expected
        assert rng.getstate() == twin.getstate()
