"""A Foxglove layout for a run: the map, the errors, the wheels, the supervisor (docs/foxglove-layout.json).

``python -m link.runtime.recording.layout > docs/foxglove-layout.json``
writes it (a test checks that the shipped file is this module's, and that
every message path in it names a field of its channel's schema). It is a
layout as Foxglove exports one (*Layouts*, *Import from file*): panels by id
(``configById``, the id's prefix the panel's type) and their arrangement
(``layout``); each panel's settings are named as in the Foxglove SDK's own
description of them (``foxglove.layouts``, a test compares):

- **3D**, from above (an orthographic camera looking down ``map``'s z: north
  up, east right): the reference path, the driven paths (true green,
  estimated orange), the poses as arrows and the robot's frames;
- **Plot** of the errors: position and cross-track (true where known),
  the paper's output errors e1, e2 (Eq. (7));
- **Plot** of the wheels: commanded and reported, left and right;
- **State transitions** of the supervisor's state and the law tracked;
- **Log** of the supervisor's events.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from link.runtime.recording.channels import MAP_FRAME

Panel = dict[str, Any]

#: The plots' series: (panel, [(message path, label)]).
PLOTS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "Plot!errors": ("errors", [
        ("/errors.position_error_m", "position error [m]"),
        ("/errors.cross_track_error_m", "cross-track error [m]"),
        ("/errors.e1_full", "e1 (Eq. 7)"),
        ("/errors.e2_full", "e2 (Eq. 7)"),
    ]),
    "Plot!wheels": ("wheels [rad/s]", [
        ("/wheels.cmd_left_radps", "left commanded"),
        ("/wheels.reported_left_radps", "left reported"),
        ("/wheels.cmd_right_radps", "right commanded"),
        ("/wheels.reported_right_radps", "right reported"),
    ]),
}
#: The state transitions' series.
STATES: list[tuple[str, str]] = [("/status.state", "supervisor"), ("/status.law", "law")]
#: The 3D panel's topics and how each is drawn.
SCENE_TOPICS: dict[str, dict[str, Any]] = {
    "/path/reference": {"visible": True},
    "/path/driven": {"visible": True},
    "/pose/estimate": {"visible": True, "type": "arrow", "color": "#ff8c00ff"},
    "/pose/true": {"visible": True, "type": "arrow", "color": "#1ab233ff"},
    "/pose/odometry": {"visible": True, "type": "arrow", "color": "#3366ffff"},
    "/pose/reference": {"visible": True, "type": "arrow", "color": "#999999ff"},
}
LOG_TOPIC = "/supervisor"


def _map_panel() -> Panel:
    return {
        "foxglovePanelTitle": "map (north up, east right)",
        "cameraState": {"distance": 6.0, "perspective": False, "phi": 0.0, "thetaOffset": 0.0,
                        "target": [0.0, 0.0, 0.0], "targetOffset": [0.0, 0.0, 0.0],
                        "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0, "near": 0.5, "far": 5000.0},
        "followMode": "follow-none",
        "followTf": MAP_FRAME,
        "scene": {},
        "transforms": {},
        "topics": SCENE_TOPICS,
        "layers": {"grid": {"visible": True, "label": "Grid (1 m)", "instanceId": "grid",
                            "layerId": "foxglove.Grid", "frameId": MAP_FRAME, "size": 10, "divisions": 10,
                            "lineWidth": 1, "color": "#248eff", "position": [0.0, 0.0, 0.0],
                            "rotation": [0.0, 0.0, 0.0], "order": 1}},
    }


def _plot(title: str, series: list[tuple[str, str]]) -> Panel:
    return {"foxglovePanelTitle": title,
            "paths": [{"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}
                      for path, label in series],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp"}


def layout() -> dict[str, Any]:
    """The layout (see the module docstring)."""
    config: dict[str, Panel] = {"3D!map": _map_panel()}
    config.update({panel: _plot(title, series) for panel, (title, series) in PLOTS.items()})
    config["StateTransitions!state"] = {
        "foxglovePanelTitle": "supervisor",
        "paths": [{"value": path, "timestampMethod": "receiveTime", "label": label} for path, label in STATES],
        "isSynced": True}
    config["RosOut!supervisor"] = {"foxglovePanelTitle": "supervisor events", "searchTerms": [], "minLogLevel": 1,
                                   "topicToRender": LOG_TOPIC}
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"direction": "row", "splitPercentage": 50, "first": "3D!map",
                   "second": {"direction": "column", "splitPercentage": 36, "first": "Plot!errors",
                              "second": {"direction": "column", "splitPercentage": 55, "first": "Plot!wheels",
                                         "second": {"direction": "row", "splitPercentage": 45,
                                                    "first": "StateTransitions!state",
                                                    "second": "RosOut!supervisor"}}}},
    }


def message_paths() -> list[str]:
    """Every message path the layout reads (``/topic.field``), for checking against the channels' schemas."""
    return [p for _, series in PLOTS.values() for p, _ in series] + [p for p, _ in STATES]


def layout_json() -> str:
    """The layout as the shipped file holds it."""
    return json.dumps(layout(), indent=2) + "\n"


def main() -> int:
    """Print the layout (``python -m link.runtime.recording.layout > docs/foxglove-layout.json``)."""
    sys.stdout.write(layout_json())
    return 0

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
