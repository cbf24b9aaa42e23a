"""BlendedPose and SourceClock: corrections let in smoothly; a source's stamps on the robot's clock."""

from __future__ import annotations

import math
import random

import pytest

from firmware_model.fusion import BlendedPose, SourceClock


def test_a_correction_does_not_move_the_controllers_pose_at_once() -> None:
    b = BlendedPose(0.5)
    before = b.pose((1.0, 2.0, 0.3))
    b.correct((0.05, -0.02, 0.01))           # the estimate jumped by this much
    after = b.pose((1.05, 1.98, 0.31))
    assert after == pytest.approx(before, abs=1e-15)


def test_the_correction_comes_in_critically_damped_with_the_time_constant() -> None:
    # o(t) = o0 (1 + t / tau) exp(-t / tau) from rest: after one tau, 2 / e of the step is still pending.
    b = BlendedPose(0.5)
    b.correct((0.1, 0.0, 0.0))
    for _ in range(10):
        b.advance(0.05)
    assert b.offset[0] == pytest.approx(0.1 * 2.0 * math.exp(-1.0), rel=1e-12)


def test_the_rate_of_the_controllers_pose_does_not_step_at_a_correction() -> None:
    # First differences of the pending offset: the one across the correction equals the one before
    # it (both 0 from rest) to first order in dt, where a first-order lag would step by o0 dt / tau.
    b = BlendedPose(1.0)
    b.correct((0.01, 0.0, 0.0))
    seen = [b.offset[0]]
    for _ in range(3):
        b.advance(0.05)
        seen.append(b.offset[0])
    first_step = seen[1] - seen[0]
    assert abs(first_step) < 0.1 * 0.01 * 0.05 / 1.0   # ~ o0 (dt / tau)^2 / 2, not o0 dt / tau


def test_a_heading_correction_does_not_turn_the_direction_the_controllers_pose_moves_in() -> None:
    b = BlendedPose(1.0)
    b.correct((0.0, 0.0, 0.1))   # the estimate's heading jumped by 0.1 rad: the controller's did not
    before, after = (0.0, 0.0, 0.1), (math.cos(0.1), math.sin(0.1), 0.1)   # then the estimate went 1 m on
    b.move(before, after)
    assert b.pose(after) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)   # the controller went 1 m along its own


def test_without_a_time_constant_the_estimate_is_handed_over_as_it_is() -> None:
    b = BlendedPose(None)
    b.correct((0.1, 0.1, 0.1))
    assert b.pose((1.0, 1.0, 1.0)) == (1.0, 1.0, 1.0)


def test_configured_clock_offset_maps_stamps_and_never_past_arrival() -> None:
    c = SourceClock(offset_s=100.0)
    assert c.to_robot(1.0, 101.2) == pytest.approx(101.0)
    assert c.to_robot(2.0, 101.5) == 101.5     # stamped "after" it arrived: clamped to arrival


def test_estimated_offset_finds_the_fastest_delivery_less_the_known_delay() -> None:
    # Source clock 1000 s behind; deliveries take 50-60 ms, of which the source's own 50 ms is known.
    rng = random.Random(1)
    c = SourceClock(offset_s=None, delay_s=0.05)
    out = []
    for k in range(200):
        t_true = 0.1 * k
        lat = 0.05 + rng.uniform(0.0, 0.01)
        out.append(c.to_robot(t_true - 1000.0, t_true + lat) - t_true)
    # After a few samples the minimum is within a millisecond of the fastest (50 ms) delivery.
    assert max(abs(e) for e in out[50:]) < 0.002


def test_a_source_reboot_restarts_the_offset_estimate() -> None:
    c = SourceClock(offset_s=None)
    c.to_robot(500.0, 10.0)
    assert c.estimate_s == pytest.approx(-490.0)
    c.to_robot(0.1, 10.2)                      # the source's clock restarted from zero
    assert c.restarts == 1
    assert c.estimate_s == pytest.approx(10.1)


def test_the_estimate_follows_a_drifting_clock_after_a_window() -> None:
    # The source clock runs 1 % slow: t_rx - t_src grows 10 ms a second. The minimum must rise.
    c = SourceClock(offset_s=None, window_s=1.0)
    for k in range(100):
        t = 0.1 * k
        c.to_robot(0.99 * t, t)
    # The minimum rises once per window to the smallest difference seen in the window before,
    # so it lags the true 0.01 t by at most two windows: between 0.01 (9.9 - 2) and 0.01 * 9.9.
    est = c.estimate_s
    assert est is not None and 0.01 * 7.9 - 1e-9 <= est <= 0.099 + 1e-9
