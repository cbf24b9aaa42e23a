"""The source-frame alignment (firmware_model.fusion.frames): a reset's new frame mapped onto the estimate."""

from __future__ import annotations

import math

import pytest

from firmware_model.fusion.filter import PoseMeasurement
from firmware_model.fusion.frames import ALIGN_POSES, FrameAligner, SourcePose, transform_onto, transformed


def _pose(x1: float, x2: float, th: float | None, frame: int | None, t: float = 0.0) -> SourcePose:
    return SourcePose(t, x1, x2, th, 4e-4, 1e-4, 1e-4, 1e-3, "vio", frame)


def test_a_transform_maps_its_pose_onto_the_estimate_and_rotates_the_covariance() -> None:
    m = _pose(1.0, 0.0, 0.0, 3)
    est = (2.0, 1.0, math.pi / 2)
    t = transform_onto([(m, est)])
    assert t == pytest.approx((2.0, 0.0, math.pi / 2))   # R(90 deg) (1, 0) + (2, 0) = (2, 1)
    out = transformed(t, m)
    assert (out.x1_m, out.x2_m, out.theta_rad) == pytest.approx(est)
    # Rotated by 90 deg, x1's variance becomes x2's and the covariance changes sign.
    assert (out.var_x1_m2, out.cov_x1x2_m2, out.var_x2_m2) == pytest.approx((1e-4, -1e-4, 4e-4))


def test_without_a_heading_the_transform_is_a_translation() -> None:
    m = _pose(1.0, 1.0, None, 0)
    assert transform_onto([(m, (0.5, 2.0, 1.0))]) == pytest.approx((-0.5, 1.0, 0.0))


def test_the_world_frame_passes_unchanged_and_a_new_frame_is_aligned_on_its_first_poses() -> None:
    aligner = FrameAligner()
    world = _pose(1.0, 2.0, 0.1, None)
    assert aligner.align(world, lambda t: (9.0, 9.0, 9.0)) is world   # never aligned, never moved
    # A reset: frame 1 is the world shifted by (1, -1) and not turned. The estimate is where the world says.
    moved = [_pose(float(k), 0.0, 0.0, 1, t=float(k)) for k in range(ALIGN_POSES + 1)]
    outs = [aligner.align(m, lambda t: (t + 1.0, -1.0, 0.0)) for m in moved]
    assert outs[:ALIGN_POSES] == [None] * ALIGN_POSES and aligner.aligned == 1
    last = outs[-1]
    assert last is not None and (last.x1_m, last.x2_m) == pytest.approx((ALIGN_POSES + 1.0, -1.0))


def test_the_aligning_poses_are_averaged_so_one_noisy_heading_does_not_turn_the_frame() -> None:
    aligner = FrameAligner()
    # Headings of the aligning poses off by +-0.02 rad in turn: their mean rotation is none.
    for k in range(ALIGN_POSES):
        aligner.align(_pose(0.0, 0.0, 0.02 * (-1) ** k, 7), lambda t: (0.0, 0.0, 0.0))
    out = aligner.align(_pose(2.0, 0.0, 0.0, 7), lambda t: (0.0, 0.0, 0.0))
    assert out is not None and out.x2_m == pytest.approx(0.0, abs=1e-12)


def test_a_plain_measurement_and_a_non_finite_one_pass_unchanged() -> None:
    aligner = FrameAligner()
    plain = PoseMeasurement(0.0, 1.0, 1.0, None, 1e-4, 0.0, 1e-4)
    bad = _pose(math.nan, 0.0, 0.0, 4)
    assert aligner.align(plain, lambda t: (0.0, 0.0, 0.0)) is plain
    assert aligner.align(bad, lambda t: (0.0, 0.0, 0.0)) is bad and aligner.aligned == 0
