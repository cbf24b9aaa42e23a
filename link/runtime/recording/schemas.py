"""The JSON schemas of a recording's channels: Foxglove's well-known ones and difftrack's own.

Every channel of ``run.mcap`` (and of the live view) is JSON-encoded
(message encoding ``json``) and carries a JSON Schema (schema encoding
``jsonschema``). Foxglove recognises its well-known messages by the schema's
*name* (``foxglove.FrameTransforms``, ``foxglove.PoseInFrame``,
``foxglove.SceneUpdate``, ``foxglove.Log``): the schemas below describe
the fields of those messages as Foxglove's schema reference defines them,
the parts this project fills (a :data:`foxglove.SceneEntity` here holds
lines; its other primitive lists are declared and sent empty). The
``difftrack.*`` schemas are this project's: the wheels, the errors, the
whole status record, a CAN frame, a MAVLink message; PlotJuggler and
Foxglove's plot and raw-message panels read their fields by name.

:data:`SCHEMAS` maps each schema name to its JSON Schema (a dict);
:func:`schema_bytes` is what a recording stores.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from firmware_model.status import StatusRecord

Schema = dict[str, Any]


def _number(description: str) -> Schema:
    return {"type": "number", "description": description}


def _obj(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    """An object of ``properties``, every one of them required (as the messages here always send them)."""
    return {"title": title, "description": description, "type": "object", "properties": properties,
            "required": list(properties)}


TIME: Schema = {"type": "object", "title": "time", "description": "Seconds and nanoseconds on the run's clock",
                "properties": {"sec": {"type": "integer", "minimum": 0},
                               "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                "required": ["sec", "nsec"]}
DURATION: Schema = {"type": "object", "title": "duration", "description": "Zero: for ever",
                    "properties": {"sec": {"type": "integer"},
                                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                    "required": ["sec", "nsec"]}
VECTOR3 = _obj("foxglove.Vector3", "A vector in 3D space", {a: _number(f"{a} component") for a in "xyz"})
POINT3 = _obj("foxglove.Point3", "A point in 3D space", {a: _number(f"{a} coordinate") for a in "xyz"})
QUATERNION = _obj("foxglove.Quaternion", "A rotation (x, y, z, w)", {a: _number(f"{a} value") for a in "xyzw"})
POSE = _obj("foxglove.Pose", "A position and an orientation", {"position": VECTOR3, "orientation": QUATERNION})
COLOR = _obj("foxglove.Color", "A colour, each component in [0, 1]", {c: _number(c) for c in "rgba"})

FRAME_TRANSFORM = _obj("foxglove.FrameTransform", "Where the child frame is in the parent frame", {
    "timestamp": TIME,
    "parent_frame_id": {"type": "string", "description": "The parent frame"},
    "child_frame_id": {"type": "string", "description": "The child frame"},
    "translation": VECTOR3,
    "rotation": QUATERNION,
})
FRAME_TRANSFORMS = _obj("foxglove.FrameTransforms", "Several frame transforms", {
    "transforms": {"type": "array", "items": FRAME_TRANSFORM},
})
POSE_IN_FRAME = _obj("foxglove.PoseInFrame", "A pose in a frame at a time", {
    "timestamp": TIME, "frame_id": {"type": "string", "description": "The frame of the pose"}, "pose": POSE,
})
LINE_PRIMITIVE = _obj("foxglove.LinePrimitive", "A line through points", {
    "type": {"type": "integer", "description": "0 line strip, 1 line loop, 2 line list"},
    "pose": POSE,
    "thickness": _number("Line thickness"),
    "scale_invariant": {"type": "boolean", "description": "Thickness in pixels (true) or metres (false)"},
    "points": {"type": "array", "items": POINT3},
    "color": COLOR,
    "colors": {"type": "array", "items": COLOR, "description": "Per-point colours (empty: color)"},
    "indices": {"type": "array", "items": {"type": "integer"}, "description": "Point indices (empty: in order)"},
})
_UNUSED_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models")
SCENE_ENTITY = _obj("foxglove.SceneEntity", "Primitives sharing one frame", {
    "timestamp": TIME,
    "frame_id": {"type": "string", "description": "The frame of the primitives"},
    "id": {"type": "string", "description": "Replaces an earlier entity of the same id on the topic"},
    "lifetime": DURATION,
    "frame_locked": {"type": "boolean", "description": "Follow the frame as it moves"},
    "metadata": {"type": "array", "items": _obj("foxglove.KeyValuePair", "A key and its value", {
        "key": {"type": "string"}, "value": {"type": "string"}})},
    "lines": {"type": "array", "items": LINE_PRIMITIVE},
    **{name: {"type": "array", "description": f"{name} (none here)"} for name in _UNUSED_PRIMITIVES},
})
SCENE_UPDATE = _obj("foxglove.SceneUpdate", "Scene entities added or replaced, and deleted", {
    "deletions": {"type": "array", "description": "Entities deleted (none here)"},
    "entities": {"type": "array", "items": SCENE_ENTITY},
})
LOG = _obj("foxglove.Log", "A log message", {
    "timestamp": TIME,
    "level": {"type": "integer", "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
    "message": {"type": "string"},
    "name": {"type": "string", "description": "Who logged it"},
    "file": {"type": "string"},
    "line": {"type": "integer", "minimum": 0},
})

# -- difftrack's own ----------------------------------------------------------------------------------------

_NULLABLE = ["number", "null"]


def _flat(title: str, description: str, fields: dict[str, tuple[str | list[str], str]],
          extra: dict[str, Schema] | None = None) -> Schema:
    """A flat record: ``fields`` name -> (JSON type, description), then ``extra``; NaN is sent as ``null``."""
    props: dict[str, Schema] = {"timestamp": TIME}
    props.update({name: {"type": kind, "description": text} for name, (kind, text) in fields.items()})
    props.update(extra or {})
    return _obj(title, description, props)


WHEELS = _flat("difftrack.Wheels", "The wheels, (left, right), rad/s: commanded, reported by the drives, true", {
    "cmd_left_radps": (_NULLABLE, "Setpoint streamed to the left drive (null: none sent)"),
    "cmd_right_radps": (_NULLABLE, "Setpoint streamed to the right drive (null: none sent)"),
    "reported_left_radps": (_NULLABLE, "Left drive's encoder speed estimate (null: none yet)"),
    "reported_right_radps": (_NULLABLE, "Right drive's encoder speed estimate (null: none yet)"),
    "true_left_radps": (_NULLABLE, "The bench's true left wheel speed (null: no truth)"),
    "true_right_radps": (_NULLABLE, "The bench's true right wheel speed (null: no truth)"),
    "demanded_peak_radps": (_NULLABLE, "The larger wheel speed asked before the limits"),
    "saturated": ("boolean", "The limits clipped the command"),
})
ERRORS = _flat("difftrack.Errors", "The tracking errors: the paper's output errors and the distances to the path", {
    "e1_full": (_NULLABLE, "Output error e1 of the full law, Eq. (7)"),
    "e2_full": (_NULLABLE, "Output error e2 of the full law, Eq. (7)"),
    "e1_comp": (_NULLABLE, "Output error of the complementary law, Eq. (13)"),
    "position_error_m": (_NULLABLE, "Distance to the reference step: true where known, else estimated"),
    "cross_track_error_m": (_NULLABLE, "Distance to the reference path: true where known, else estimated"),
    "position_error_est_m": (_NULLABLE, "Distance to the reference step from the estimate"),
    "cross_track_error_est_m": (_NULLABLE, "Distance to the reference path from the estimate"),
    "heading_error_rad": (_NULLABLE, "theta_est - thetad"),
    "true": ("boolean", "position_error_m and cross_track_error_m are the truth's"),
})

_JSON_TYPES: dict[str, str | list[str]] = {"int": "integer", "float": _NULLABLE, "bool": "boolean", "str": "string",
                                           "State": "string"}


def _status_schema() -> Schema:
    """Every field of :class:`~firmware_model.status.StatusRecord`, by name (the trace's columns of it)."""
    fields = {f.name: (_JSON_TYPES[str(f.type)], f"StatusRecord.{f.name}")
              for f in dataclasses.fields(StatusRecord)}
    fields["t_run_s"] = (_NULLABLE, "Time from the run's first cycle (the trace's t_s)")
    return _flat("difftrack.Status", "The firmware's status record of one cycle", fields)


CAN_FRAME = _flat("difftrack.CanFrame", "One CAN frame as the drive client sent or took it (can.log's record)", {
    "id": ("integer", "Arbitration id"),
    "extended": ("boolean", "29-bit id"),
    "remote": ("boolean", "Remote (RTR) frame"),
    "error": ("boolean", "Error frame"),
    "dlc": ("integer", "Data length code"),
    "rx": ("boolean", "Received (true) or sent (false)"),
}, {"data": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 255}, "description": "Data bytes"}})
MAVLINK_MESSAGE = _flat("difftrack.MavlinkMessage", "One MAVLink message to or from the ground station", {
    "rx": ("boolean", "Received from the ground station (true) or sent by the robot (false)"),
    "msgid": ("integer", "Message id"),
    "name": ("string", "Message name (UNKNOWN_<id> when it cannot be decoded)"),
    "sysid": ("integer", "Sender's system id"),
    "compid": ("integer", "Sender's component id"),
    "seq": ("integer", "Sender's sequence number"),
    "fields": ("object", "The message's fields as pymavlink decodes them"),
    "packet": ("string", "The packet as sent over the wire, hex"),
})

#: Schema name -> JSON Schema.
SCHEMAS: dict[str, Schema] = {s["title"]: s for s in (
    FRAME_TRANSFORMS, POSE_IN_FRAME, SCENE_UPDATE, LOG, WHEELS, ERRORS, _status_schema(), CAN_FRAME,
    MAVLINK_MESSAGE)}


def schema_bytes(name: str) -> bytes:
    """The JSON Schema ``name`` as a recording stores it (compact, keys in declaration order)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode("utf-8")
