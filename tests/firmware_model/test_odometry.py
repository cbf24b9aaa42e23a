"""Golden and property tests of exact-arc encoder odometry.

Geometry throughout: wheel radius r = 0.05 m, track width b = 0.30 m, so a
wheel angle of phi rad rolls r phi metres, and the heading turns by
r (phi_right - phi_left) / b.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_model.odometry import EncoderOdometry, integrate_arc, paired_samples, wrapped_delta

R, B = 0.05, 0.30


def approx_pose(x1: float, x2: float, th: float) -> tuple:
    return (pytest.approx(x1, abs=1e-12), pytest.approx(x2, abs=1e-12), pytest.approx(th, abs=1e-12))


@pytest.mark.parametrize("phi, heading, expected", [
    # Both wheels +2 rad: 0.1 m along the heading, no turn.
    (2.0, 0.0, (0.1, 0.0, 0.0)),
    (2.0, math.pi / 2, (0.0, 0.1, math.pi / 2)),
    # Both wheels -2 rad: 0.1 m backwards.
    (-2.0, 0.0, (-0.1, 0.0, 0.0)),
])
def test_straight_runs_both_directions(phi: float, heading: float, expected: tuple) -> None:
    assert integrate_arc(0.0, 0.0, heading, phi, phi, R, B) == approx_pose(*expected)


@pytest.mark.parametrize("left, right, dth", [(-3.0, 3.0, 1.0), (3.0, -3.0, -1.0)])
def test_spin_in_place_both_directions(left: float, right: float, dth: float) -> None:
    # Mean arc 0, dtheta = 0.05 * (right - left) / 0.3 = +-1 rad; position fixed.
    assert integrate_arc(0.2, -0.1, 0.5, left, right, R, B) == approx_pose(0.2, -0.1, 0.5 + dth)


def test_quarter_arc_forward_left() -> None:
    # Midpoint radius 1 m, quarter turn: the right wheel runs (1 + b/2) pi/2,
    # the left (1 - b/2) pi/2, so dtheta = (pi/2)(1.15 - 0.85)/0.3 = pi/2 and
    # the mean arc is pi/2. Around the centre (0, 1) from the origin heading
    # +X1: ends at (1, 1) heading pi/2.
    right = 1.15 * (math.pi / 2) / R
    left = 0.85 * (math.pi / 2) / R
    assert integrate_arc(0.0, 0.0, 0.0, left, right, R, B) == approx_pose(1.0, 1.0, math.pi / 2)


def test_quarter_arc_reversing() -> None:
    # The same wheel angles negated: mean arc -pi/2, dtheta = -pi/2. The chord
    # is 2 d sin(dth/2)/dth = 2 (-pi/2)(-sqrt(2)/2)/(-pi/2) = -sqrt(2), along
    # gamma = -pi/4: (-1, +1). Backing round the same circle (centre (0, 1)),
    # heading -pi/2.
    right = -1.15 * (math.pi / 2) / R
    left = -0.85 * (math.pi / 2) / R
    assert integrate_arc(0.0, 0.0, 0.0, left, right, R, B) == approx_pose(-1.0, 1.0, -math.pi / 2)


def test_quarter_arc_forward_right() -> None:
    # Mirror image of the left arc: left wheel on the outside; centre (0, -1):
    # ends at (1, -1) heading -pi/2.
    left = 1.15 * (math.pi / 2) / R
    right = 0.85 * (math.pi / 2) / R
    assert integrate_arc(0.0, 0.0, 0.0, left, right, R, B) == approx_pose(1.0, -1.0, -math.pi / 2)


def test_int32_counter_wrap_forward_and_backward() -> None:
    # Signed int32 counts, 8192 counts per wheel turn. Forward: 2**31 - 100 ->
    # -2**31 + 100 is +200 counts (through the wrap), i.e. 200/8192 turn =
    # 0.15340 rad, rolling 0.05 * 0.15340 = 7.670e-3 m straight ahead.
    rad_per_count = 2 * math.pi / 8192
    odo = EncoderOdometry(R, B, rad_per_unit=rad_per_count, counter_modulus=2 ** 32)
    odo.update(2 ** 31 - 100, 2 ** 31 - 100)
    x1, x2, th = odo.update(-2 ** 31 + 100, -2 ** 31 + 100)
    assert (x1, x2, th) == approx_pose(R * 200 * rad_per_count, 0.0, 0.0)
    # And back through the wrap the other way: -200 counts, home again.
    assert odo.update(2 ** 31 - 100, 2 ** 31 - 100) == approx_pose(0.0, 0.0, 0.0)


def test_turns_counter_in_unit_interval_wraps_both_ways() -> None:
    # Angle in turns kept in [0, 1): 0.95 -> 0.05 is +0.1 turn (0.2 pi rad,
    # 0.05 * 0.2 pi = 0.031416 m); 0.05 -> 0.95 is -0.1 turn.
    odo = EncoderOdometry(R, B, rad_per_unit=2 * math.pi, counter_modulus=1.0)
    odo.update(0.95, 0.95)
    assert odo.update(0.05, 0.05)[0] == pytest.approx(R * 0.2 * math.pi, abs=1e-12)
    assert odo.update(0.95, 0.95)[0] == pytest.approx(0.0, abs=1e-12)


def test_wrapped_delta_examples() -> None:
    assert wrapped_delta(-2 ** 31 + 5, 2 ** 31 - 10, 2 ** 32) == 15
    assert wrapped_delta(0.01, 0.98, 1.0) == pytest.approx(0.03, abs=1e-15)
    assert wrapped_delta(5.0, 2.0, None) == 3.0


def test_first_update_is_the_origin_and_bad_counts_are_rejected() -> None:
    odo = EncoderOdometry(R, B)
    odo.reset(1.0, 2.0, 0.3)
    assert odo.update(100.0, -50.0) == (1.0, 2.0, 0.3)       # origin only
    assert odo.update(math.nan, -50.0) == (1.0, 2.0, 0.3)
    assert odo.rejected == 1
    # Next good reading carries the whole increment: +2 rad each, 0.1 m.
    x1, x2, th = odo.update(102.0, -48.0)
    assert (x1, x2, th) == approx_pose(1.0 + 0.1 * math.cos(0.3), 2.0 + 0.1 * math.sin(0.3), 0.3)


@settings(max_examples=200, deadline=None)
@given(left=st.floats(-40.0, 40.0), right=st.floats(-40.0, 40.0), n=st.integers(2, 50),
       th=st.floats(-4.0, 4.0))
def test_many_small_increments_equal_one_large_one(left: float, right: float, n: int,
                                                   th: float) -> None:
    # Exact arcs compose: n equal increments of a constant-speed motion land
    # where the single total increment does (Euler-style odometry would not).
    pose = (0.0, 0.0, th)
    for _ in range(n):
        pose = integrate_arc(*pose, left / n, right / n, R, B)
    whole = integrate_arc(0.0, 0.0, th, left, right, R, B)
    for a, b in zip(pose, whole, strict=True):
        assert a == pytest.approx(b, abs=1e-11)


# ------------------------------------------------------------------ every sample of the stream

def test_paired_samples_pairs_both_wheels_by_time_and_leaves_out_each_newest() -> None:
    left = [(0.00, 0.0), (0.01, 0.1), (0.02, 0.3), (0.03, 0.6)]
    right = [(0.0002, 0.0), (0.0101, 0.2), (0.0203, 0.5), (0.0301, 0.9)]
    assert paired_samples(left, right, 0.0) == [(0.01, 0.1, 0.2), (0.02, 0.3, 0.5)]
    assert paired_samples(left, right, 0.015) == [(0.02, 0.3, 0.5)]
    assert paired_samples(left, right, 0.03) == []
    # A right sample lost: its left partner is left out, the others still pair.
    assert paired_samples(left, [right[0], right[2], right[3]], 0.0) == [(0.02, 0.3, 0.5)]


def test_integrating_every_sample_follows_a_hard_start_that_one_arc_per_period_misses() -> None:
    # One wheel ramps from rest at 125 rad/s^2 for 86 ms and then holds, the
    # other turns steadily: the curvature changes within the 0.2 s period, so
    # the true path is no single arc.
    r, b, dt = 0.05, 0.3, 0.001
    x = y = th = 0.0
    al = ar = 0.0
    samples_l, samples_r = [(0.0, 0.0)], [(0.0, 0.0)]
    for i in range(1, 201):
        t = i * dt
        wl = min(125.0 * t, 10.79)
        wr = 3.0
        x, y, th = integrate_arc(x, y, th, wl * dt, wr * dt, r, b)
        al += wl * dt
        ar += wr * dt
        if i % 10 == 0:
            samples_l.append((t, al))
            samples_r.append((t, ar))
    once = EncoderOdometry(r, b)
    once.update(0.0, 0.0)
    once.update(al, ar)
    every = EncoderOdometry(r, b)
    every.update(0.0, 0.0)
    for _, a_l, a_r in paired_samples(samples_l, samples_r, 0.0):
        every.update(a_l, a_r)
    every.update(al, ar)
    err_once = math.hypot(once.pose[0] - x, once.pose[1] - y)
    err_every = math.hypot(every.pose[0] - x, every.pose[1] - y)
    assert once.pose[2] == pytest.approx(th) and every.pose[2] == pytest.approx(th)   # heading: counts
    assert err_once > 5e-4 and err_every < 0.01 * err_once   # 0.82 mm against 2.2 um



@pytest.mark.parametrize("modulus, right_radius", [(None, None), (2**32, None), (1.0, 0.051)])
def test_update_many_is_update_of_each_sample_in_turn_bit_for_bit(modulus: float | None,
                                                                  right_radius: float | None) -> None:
    # The batch is the per-sample loop written once: the same pose to the last bit, the same
    # rejections (a NaN sample is refused and counted, the next good one carries its increment),
    # whatever the counter's wrap and with a radius per wheel.
    counts = [0.0, 0.3, 0.7, math.nan, 1.2, 1.9, 2.05]
    if modulus is not None:
        counts = [c % modulus if math.isfinite(c) else c for c in counts]
    samples = [(0.01 * i, c, 0.8 * c) for i, c in enumerate(counts)]
    one = EncoderOdometry(R, B, counter_modulus=modulus, wheel_radius_right_m=right_radius)
    many = EncoderOdometry(R, B, counter_modulus=modulus, wheel_radius_right_m=right_radius)
    for _, left, right in samples:
        one.update(left, right)
    assert many.update_many(samples) == one.pose
    assert many.rejected == one.rejected == 1
    one.update(2.5, 2.0)
    many.update(2.5, 2.0)
    assert many.pose == one.pose
