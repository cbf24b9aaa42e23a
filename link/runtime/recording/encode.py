"""JSON text of the recording's messages, built by hand for speed (the writer thread runs these each cycle).

Floats are written with ``repr`` (the shortest text that reads back to the
same float, as ``trace.csv`` writes them), so a pose read back from
``run.mcap`` equals the trace's to the float; a non-finite float (NaN: not
known) is ``null``, since JSON has no NaN. Strings that could hold anything
(log messages, names) go through :func:`json.dumps`; the frame ids and
entity ids written here are this module's own and need no escaping.

Rotations are about the z axis of the poses' frame (``local_ned``: down),
by ``theta`` from north towards east: the quaternion ``(0, 0, sin(theta/2),
cos(theta/2))``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

NS_PER_S = 1_000_000_000
_sin, _cos = math.sin, math.cos

# Foxglove's log levels (foxglove.Log).
INFO, WARNING, ERROR = 2, 3, 4


def num(x: float) -> str:
    """A float as JSON: its shortest round-tripping text, ``null`` when it is not finite."""
    x = float(x)
    return repr(x) if x - x == 0.0 else "null"  # inf - inf and nan - nan are nan


def flag(b: bool) -> str:
    """A boolean as JSON."""
    return "true" if b else "false"


def text(s: str) -> str:
    """A string as JSON (quoted, escaped)."""
    return json.dumps(s)


def stamp(t_ns: int) -> str:
    """A time in ns as Foxglove's ``{"sec", "nsec"}``."""
    sec, nsec = divmod(t_ns, NS_PER_S)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


def time_ns(t_s: float) -> int:
    """Seconds on the run's clock as whole ns (never negative: MCAP times are unsigned)."""
    return max(0, round(t_s * NS_PER_S))


def _position_orientation(x: float, y: float, theta: float) -> tuple[str, str]:
    h = 0.5 * theta
    return (f'{{"x":{num(x)},"y":{num(y)},"z":0.0}}',
            f'{{"x":0.0,"y":0.0,"z":{num(_sin(h))},"w":{num(_cos(h))}}}')


def transform(st: str, parent: str, child: str, x: float, y: float, theta: float) -> str:
    """One ``foxglove.FrameTransform``: ``child`` at (x, y), turned by ``theta``, in ``parent``."""
    p, q = _position_orientation(x, y, theta)
    return (f'{{"timestamp":{st},"parent_frame_id":"{parent}","child_frame_id":"{child}",'
            f'"translation":{p},"rotation":{q}}}')


_HALF = math.sqrt(0.5)
#: ``map`` (east, north, up) -> ``local_ned`` (north, east, down): a half turn about the north-east diagonal.
_ENU_TO_NED = f'{{"x":{_HALF!r},"y":{_HALF!r},"z":0.0,"w":0.0}}'


def static_transform(st: str, parent: str, child: str) -> str:
    """The ``foxglove.FrameTransform`` from the display frame (ENU) to the poses' frame (NED)."""
    return (f'{{"timestamp":{st},"parent_frame_id":"{parent}","child_frame_id":"{child}",'
            f'"translation":{{"x":0.0,"y":0.0,"z":0.0}},"rotation":{_ENU_TO_NED}}}')


def frame_transforms(transforms: Iterable[str]) -> bytes:
    """A ``foxglove.FrameTransforms`` of ``transforms`` (each from :func:`transform`)."""
    return f'{{"transforms":[{",".join(transforms)}]}}'.encode()


def pose_in_frame(st: str, frame: str, x: float, y: float, theta: float) -> bytes:
    """A ``foxglove.PoseInFrame``."""
    p, q = _position_orientation(x, y, theta)
    return f'{{"timestamp":{st},"frame_id":"{frame}","pose":{{"position":{p},"orientation":{q}}}}}'.encode()


_IDENTITY = '{"position":{"x":0.0,"y":0.0,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}'
_NO_PRIMITIVES = '"arrows":[],"cubes":[],"spheres":[],"cylinders":[],"triangles":[],"texts":[],"models":[]'


def color(r: float, g: float, b: float, a: float = 1.0) -> str:
    """A ``foxglove.Color``."""
    return f'{{"r":{num(r)},"g":{num(g)},"b":{num(b)},"a":{num(a)}}}'


def line_entity(st: str, frame: str, entity_id: str, points: Iterable[tuple[float, float]], rgba: str,
                thickness_m: float) -> str:
    """A ``foxglove.SceneEntity`` holding one line strip through ``points`` (kept for ever)."""
    pts = ",".join(f'{{"x":{num(a)},"y":{num(b)},"z":0.0}}' for a, b in points)
    line = (f'{{"type":0,"pose":{_IDENTITY},"thickness":{num(thickness_m)},"scale_invariant":false,'
            f'"points":[{pts}],"color":{rgba},"colors":[],"indices":[]}}')
    return (f'{{"timestamp":{st},"frame_id":"{frame}","id":"{entity_id}","lifetime":{{"sec":0,"nsec":0}},'
            f'"frame_locked":false,"metadata":[],"lines":[{line}],{_NO_PRIMITIVES}}}')


def scene_update(entities: Iterable[str]) -> bytes:
    """A ``foxglove.SceneUpdate`` adding (or replacing) ``entities``."""
    return f'{{"deletions":[],"entities":[{",".join(entities)}]}}'.encode()


def log(st: str, level: int, name: str, message: str) -> bytes:
    """A ``foxglove.Log``."""
    return (f'{{"timestamp":{st},"level":{level},"message":{text(message)},"name":{text(name)},'
            f'"file":"","line":0}}').encode()


def record(st: str, fields: Iterable[tuple[str, str]]) -> bytes:
    """A flat ``difftrack.*`` record: ``(name, JSON value)`` pairs after its timestamp."""
    body = "".join(f',"{name}":{value}' for name, value in fields)
    return f'{{"timestamp":{st}{body}}}'.encode()


def can_frame(st: str, arbitration_id: int, extended: bool, remote: bool, error: bool, dlc: int,
              data: bytes, rx: bool) -> bytes:
    """A ``difftrack.CanFrame``."""
    return (f'{{"timestamp":{st},"id":{arbitration_id},"extended":{flag(extended)},"remote":{flag(remote)},'
            f'"error":{flag(error)},"dlc":{dlc},"rx":{flag(rx)},"data":[{",".join(map(str, data))}]}}').encode()


def clean(value: Any) -> Any:
    """A decoded message's value as JSON can hold it: non-finite floats ``None``, bytes and tuples lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, Sequence) and not isinstance(value, str):
        return [clean(v) for v in value]
    return value


def mavlink_message(st: str, *, rx: bool, msgid: int, name: str, sysid: int, compid: int, seq: int,
                    fields: Mapping[str, Any], packet: bytes) -> bytes:
    """A ``difftrack.MavlinkMessage``."""
    return (f'{{"timestamp":{st},"rx":{flag(rx)},"msgid":{msgid},"name":{text(name)},"sysid":{sysid},'
            f'"compid":{compid},"seq":{seq},"fields":{json.dumps(clean(fields), allow_nan=False)},'
            f'"packet":"{packet.hex()}"}}').encode()
