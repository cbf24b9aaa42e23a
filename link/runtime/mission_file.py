"""Mission files as QGroundControl and MAVProxy write them: ``QGC WPL 110`` text.

A mission planned in a ground station (QGroundControl's "Save to file" in
the plain waypoints format, MAVProxy's ``wp save``) becomes the scenario's
path (``scenario.kind = "mission_file"``, ``scenario.mission_path``). The
rules are those of a mission uploaded over MAVLink
(:mod:`link.mavlink.mission`, ``docs/mavlink.md``):

- the first line is ``QGC WPL 110``; then one item per line, tab- (or
  space-) separated: ``seq current frame command p1 p2 p3 p4 x y z
  autocontinue``, ``seq`` counting 0, 1, 2, ...;
- item 0 is home and is not part of the path; items 1..n must be
  ``MAV_CMD_NAV_WAYPOINT`` (16);
- global frames (``x`` latitude, ``y`` longitude, in degrees) are converted
  to the local frame (x1 north, x2 east, m) through the origin
  ``[mavlink] origin_lat_deg, origin_lon_deg``; ``MAV_FRAME_LOCAL_NED`` (1)
  is metres north, east already;
- a waypoint farther than ``[mavlink] mission_max_range_m`` from the origin
  is refused (a plan made for somewhere else on Earth), and so is a file of
  more than ``[mavlink] mission_max_items`` items (home included), as an
  upload would be.

Every refusal is a :class:`~firmware_model.errors.ParameterError` under
``scenario.mission_path`` naming the line.
"""

from __future__ import annotations

import math

from firmware_model.errors import ParameterError
from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.mission import GLOBAL_FRAMES, LOCAL_FRAMES, LocalOrigin

KEY = "scenario.mission_path"
HEADER = "QGC WPL 110"
MAV_CMD_NAV_WAYPOINT = 16
_FIELDS = 12


def parse_mission_file(text: str, mavlink: MavlinkConfig, *, key: str = KEY) -> list[tuple[float, float]]:
    """The waypoints (items 1..n) of a ``QGC WPL 110`` file, in the local frame ``(x1_m, x2_m)``.

    Parameters
    ----------
    text
        The file's text.
    mavlink
        The origin of the local frame and the largest range accepted.
    key
        The configuration key errors are reported under.

    Raises
    ------
    ParameterError
        Not such a file, a line that is not an item, items out of order, a
        command other than NAV_WAYPOINT, a frame that is neither global nor
        local NED, a position out of range.
    """
    lines = ((n, raw.strip()) for n, raw in enumerate(text.splitlines(), start=1) if raw.strip())
    first = next(lines, None)
    if first is None or first[1].split() != HEADER.split():
        found = first[1][:40] if first is not None else "an empty file"
        raise ParameterError([(key, f"not a mission file: the first line must be {HEADER!r}, found {found!r}")])
    origin = LocalOrigin(mavlink.origin_lat_deg, mavlink.origin_lon_deg, mavlink.origin_alt_m)
    points: list[tuple[float, float]] = []
    for expected_seq, (lineno, line) in enumerate(lines):
        if expected_seq >= mavlink.mission_max_items:  # the limit of an upload: home included
            raise ParameterError([(key, f"line {lineno}: more items than mavlink.mission_max_items = "
                                   f"{mavlink.mission_max_items} (home included)")])
        point = _waypoint(line, lineno, expected_seq, origin, mavlink.mission_max_range_m, key)
        if point is not None:
            points.append(point)
    return points


def _waypoint(line: str, lineno: int, expected_seq: int, origin: LocalOrigin, max_range_m: float,
              key: str) -> tuple[float, float] | None:
    """The local waypoint of one item line (``None`` for home, item 0), or a refusal naming the line."""
    fields = line.split()
    if len(fields) != _FIELDS:
        raise ParameterError([(key, f"line {lineno}: expected {_FIELDS} fields, got {len(fields)}")])
    try:
        seq, _current, frame, command = (int(f) for f in fields[:4])
        x, y = float(fields[8]), float(fields[9])
    except ValueError:
        raise ParameterError([(key, f"line {lineno}: not a mission item: {line[:60]!r}")]) from None
    if seq != expected_seq:
        raise ParameterError([(key, f"line {lineno}: item {seq} where item {expected_seq} was expected")])
    if seq == 0:
        return None  # home: stored by a vehicle, not part of the path
    if command != MAV_CMD_NAV_WAYPOINT:
        raise ParameterError([(key, f"line {lineno}: item {seq} has command {command}; only NAV_WAYPOINT "
                               f"({MAV_CMD_NAV_WAYPOINT}) is supported")])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ParameterError([(key, f"line {lineno}: item {seq} has a position that is not finite")])
    if frame in GLOBAL_FRAMES:
        if abs(x) > 90.0 or abs(y) > 180.0:
            raise ParameterError([(key, f"line {lineno}: item {seq}: latitude {x} / longitude {y} out of range")])
        point = origin.to_local(x, y)
    elif frame in LOCAL_FRAMES:
        point = (x, y)
    else:
        raise ParameterError([(key, f"line {lineno}: item {seq} has frame {frame}; only global frames "
                               "and MAV_FRAME_LOCAL_NED (1) are supported")])
    distance = math.hypot(*point)
    if distance > max_range_m:
        raise ParameterError([(key, f"line {lineno}: item {seq} is {distance:.0f} m from the origin, beyond "
                               f"mavlink.mission_max_range_m = {max_range_m:g} m")])
    return point
