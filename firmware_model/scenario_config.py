"""Configuration of the reference trajectory and the start offset (TOML ``[scenario]``).

The shapes of ``kind`` and the sizes each uses are described in
:mod:`firmware_model.reference` (``scurve`` uses ``radius_m``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting

SCENARIO_KINDS = ("line", "circle", "figure8", "waypoints", "csv", "scurve", "mission_file", "umbmark")


@dataclass(frozen=True, slots=True)
class ScenarioConfig(Section):
    """The reference trajectory and the robot's start offset from it."""

    kind: str = setting(
        "figure8", choices=SCENARIO_KINDS,
        doc="The reference's shape: `line`, `circle`, `figure8`, `waypoints`, `scurve`, `csv` (poses or a path from "
            "a CSV file), `mission_file` (waypoints from a QGroundControl `.waypoints` file) or `umbmark` (a square "
            "both ways round, for calibration).")
    duration_s: float = setting(
        20.0, unit="s", lo=0.0, lo_open=True,
        doc="Length of the reference in time (a path that ends, waypoints, scurve, a CSV path or a mission, goes on "
            "straight past its end; timed CSV poses hold the last one).")
    speed_mps: float = setting(
        0.3, unit="m/s", lo=0.0, hi=100.0, lo_open=True,
        doc="Speed along the reference (a CSV with times keeps its own).")
    radius_m: float = setting(
        1.0, unit="m", lo=1e-3, hi=1e6, doc="Radius of the circle, and of the S-curve's turns and straight.")
    figure8_size_m: float = setting(
        1.5, unit="m", lo=1e-3, hi=1e6, doc="Half-width of the figure-eight (and the radius at its lobes' tips).")
    line_heading_rad: float = setting(0.0, unit="rad", doc="Heading of the line, from +x1.")
    waypoints: tuple[tuple[float, float], ...] = setting(
        ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)),
        doc="The `[x1, x2]` points (m) of `kind = \"waypoints\"`, at least two.")
    corner_radius_m: float = setting(
        0.3, unit="m", lo=1e-3, hi=1e6, doc="Radius of the blended corners of `waypoints` and `mission_file` paths.")
    csv_path: str = setting(
        "", doc="The CSV file of `kind = \"csv\"` (needed then; format in `docs/paths.md`).")
    mission_path: str = setting(
        "", doc="The mission file of `kind = \"mission_file\"` (needed then; QGroundControl / MAVProxy "
                "`QGC WPL 110` text, converted with the `[mavlink]` origin).")
    # A robot far off its path re-joins it along a plan as long as the offset.
    initial_offset_x1_m: float = setting(
        0.0, unit="m", lo=-100.0, hi=100.0, doc="Where the robot starts along x1, from the reference's start pose.")
    initial_offset_x2_m: float = setting(
        0.1, unit="m", lo=-100.0, hi=100.0, doc="Where the robot starts along x2, from the reference's start pose.")
    initial_offset_theta_rad: float = setting(
        0.0, unit="rad", lo=-100.0, hi=100.0, doc="The robot's start heading, from the reference's start heading.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("waypoints", "needs at least two [x, y] points when kind = \"waypoints\"",
             lambda c: c.kind != "waypoints" or len(c.waypoints) >= 2, "kind"),
        rule("csv_path", "needed when kind = \"csv\"", lambda c: c.kind != "csv" or bool(c.csv_path), "kind"),
        rule("mission_path", "needed when kind = \"mission_file\"",
             lambda c: c.kind != "mission_file" or bool(c.mission_path), "kind"),
    )
