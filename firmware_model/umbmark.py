"""The UMBmark calibration path: a square driven counter-clockwise, then clockwise.

Borenstein and Feng's UMBmark test (J. Borenstein, L. Feng, "Measurement and
correction of systematic odometry errors in mobile robots", IEEE Trans.
Robotics and Automation 12(6), 1996) drives a square of side ``L`` both ways
and compares where the robot ends with where its odometry says it is. The two
systematic errors of a differential drive show apart in it: a wrong *track
width* (their type A) turns every corner by too much or too little, the same
sign both ways round; *unequal wheel radii* (type B) curve every straight,
which adds to the corners' error one way round and subtracts the other.

Here the square is one continuous reference for the tracking controller
(the paper's laws track a path at speed; a spin on the spot is not one): from
the origin heading +x1, the square ``(0,0) (L,0) (L,L) (0,L)`` counter-
clockwise, then ``(L,0) (L,-L) (0,-L)`` clockwise back to the origin and on
to ``(L,0)``: four left corners and four right corners, each blended like a
``waypoints`` corner (``corner_radius_m``). What matters for calibration is
that both turning directions and long straights are in one run: with an
external pose record (:mod:`hil_sim.calibrate`) that separates the track
width from the radii, as UMBmark's two loops do.
"""

from __future__ import annotations

from firmware_model.reference_paths import CurvaturePath, waypoint_path

#: Side of the square (m); Borenstein and Feng used 4 m, a lab 2 to 4.
UMBMARK_SIDE_M = 3.0


def umbmark_waypoints(side_m: float = UMBMARK_SIDE_M) -> tuple[tuple[float, float], ...]:
    """The corners of the counter-clockwise then clockwise square, from the origin (module docstring)."""
    s = side_m
    return ((0.0, 0.0), (s, 0.0), (s, s), (0.0, s), (0.0, 0.0), (s, 0.0), (s, -s), (0.0, -s), (0.0, 0.0),
            (s, 0.0))


def umbmark_path(side_m: float, corner_radius_m: float) -> CurvaturePath:
    """The UMBmark square as a curvature-continuous path (corners blended with ``corner_radius_m``)."""
    return waypoint_path(umbmark_waypoints(side_m), corner_radius_m)
