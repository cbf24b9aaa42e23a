"""A source's own frame aligned onto the estimate's: how a reset of the source moves nothing.

A visual or lidar odometry that loses track starts again in a new frame
(MAVLink counts these in ``reset_counter``): its poses are then shifted and
rotated from the old ones by a transform nobody knows. Fused as they are,
they would move the estimate by that transform, and the controller would
drive the robot there: a jump in the wheel commands of the size of the
frame change. Blending the correction in slowly (:mod:`~firmware_model.
fusion.output`) only spreads that drive over a few tenths of a second; the
robot still leaves the path, because the path is in the old frame.

So a new frame is *re-aligned* (:class:`FrameAligner`): the first
:data:`ALIGN_POSES` poses of a new frame are each compared with the estimate
at their own time stamp, the rigid transform that maps the ones onto the
others best (the mean rotation, then the mean translation under it) is
kept, and every later pose of that frame is mapped through it before it is
fused. The aligning poses are not fused (they say nothing about where the
robot is that the estimate did not already say); averaging them keeps one
noisy heading from turning the whole frame (1 deg is 3.5 cm two metres
on). The estimate does not move, and neither do the wheel commands. After
the reset the source constrains the drift relative to where the robot was
at the reset; what the estimate got wrong before it stays (the uncertainty
the filter carries says how much).

A source whose first frame is the robot's world (motion capture, a map, the
bench's emulated source) sends ``frame = None`` until its first reset; one
whose very first frame is its own (a visual odometry started wherever the
robot stood) sends a frame number from its first pose and is aligned onto
the start pose there. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from firmware_model.fusion.filter import PoseMeasurement

Pose = tuple[float, float, float]
#: ``(dx1_m, dx2_m, dtheta_rad)``: a pose ``p`` of the source's frame is ``R(dtheta) p + (dx1, dx2)`` in ours.
Transform = tuple[float, float, float]
IDENTITY: Transform = (0.0, 0.0, 0.0)
#: Poses of a new frame compared with the estimate before its transform is used (none of them fused):
#: 1 s of a 10 Hz source, 5 s of a 2 Hz one (10 rather than 5: 1.11x the RMS of no reset rather than 1.22x,
#: six seeds of tests/firmware_model/test_loop_fusion.py, measured with the blend's first time constant).
ALIGN_POSES = 10


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class SourcePose(PoseMeasurement):
    """A :class:`~firmware_model.fusion.filter.PoseMeasurement` that says which source and frame it is in.

    Attributes
    ----------
    source
        The source's name (``"mavlink"``): each source's frames are its own.
    frame
        The source's frame: ``None`` for the robot's world, a number
        (MAVLink's ``reset_counter``) for a frame of the source's own; a
        pose whose frame differs from the previous pose's starts a new one.
    """

    source: str = ""
    frame: int | None = None


def transform_onto(pairs: list[tuple[PoseMeasurement, Pose]]) -> Transform:
    """The rigid transform that maps each measurement of ``pairs`` best onto its estimate.

    The rotation is the mean of the heading differences (none when a
    measurement has no heading: a translation only), the translation the
    mean of ``estimate - R m`` under it.
    """
    dths = [_wrap(e[2] - m.theta_rad) for m, e in pairs if m.theta_rad is not None]
    dth = math.atan2(sum(map(math.sin, dths)), sum(map(math.cos, dths))) if dths else 0.0
    c, s = math.cos(dth), math.sin(dth)
    n = len(pairs)
    return (sum(e[0] - (c * m.x1_m - s * m.x2_m) for m, e in pairs) / n,
            sum(e[1] - (s * m.x1_m + c * m.x2_m) for m, e in pairs) / n, dth)


def transformed(t: Transform, m: PoseMeasurement) -> PoseMeasurement:
    """``m`` mapped through ``t``: position rotated and shifted, covariance rotated, heading turned."""
    dx, dy, dth = t
    c, s = math.cos(dth), math.sin(dth)
    a, b, d = m.var_x1_m2, m.cov_x1x2_m2, m.var_x2_m2
    # R C R^T for R = [[c, -s], [s, c]]
    var1 = c * c * a - 2.0 * c * s * b + s * s * d
    cov = c * s * (a - d) + (c * c - s * s) * b
    var2 = s * s * a + 2.0 * c * s * b + c * c * d
    theta = None if m.theta_rad is None else _wrap(m.theta_rad + dth)
    return PoseMeasurement(m.t_s, c * m.x1_m - s * m.x2_m + dx, s * m.x1_m + c * m.x2_m + dy, theta,
                           var1, cov, var2, m.var_theta_rad2)


class FrameAligner:
    """Each source's current frame and its transform onto the estimate's (see the module docstring).

    Attributes
    ----------
    aligned
        New frames aligned so far (the first pose of each, not fused).
    """

    def __init__(self) -> None:
        self._frames: dict[str, _Frame] = {}
        self.aligned = 0

    def align(self, m: PoseMeasurement, estimate_at: Callable[[float], Pose]) -> PoseMeasurement | None:
        """``m`` in the estimate's frame; ``None`` when ``m`` is one of a new frame's aligning poses.

        ``estimate_at(t_s)`` is the estimate at a past time. A measurement
        that is not a :class:`SourcePose`, or not finite (the filter counts
        it), passes unchanged.
        """
        if not isinstance(m, SourcePose) or not m.finite():
            return m
        f = self._frames.get(m.source)
        if f is None:
            f = self._frames[m.source] = _Frame(None, IDENTITY, None)   # the world, until a frame number
        if m.frame != f.frame:
            f.frame, f.aligning = m.frame, []
            self.aligned += 1
        if f.aligning is not None:
            f.aligning.append((m, estimate_at(m.t_s)))
            if len(f.aligning) < ALIGN_POSES:
                return None
            f.transform, f.aligning = transform_onto(f.aligning), None
            return None
        return m if f.transform == IDENTITY else transformed(f.transform, m)


@dataclass(slots=True)
class _Frame:
    """A source's frame now: its number, its transform, the poses aligning it (``None``: aligned)."""

    frame: int | None
    transform: Transform
    aligning: list[tuple[PoseMeasurement, Pose]] | None
