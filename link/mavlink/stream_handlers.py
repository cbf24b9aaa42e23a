"""Telemetry: the streamed messages, and the commands about them.

:data:`BUILDERS` says what each message id is built from (a
:data:`Builder`, ``(vehicle, t_boot_ms) -> Frame``, or ``None`` when there
is nothing to send); :func:`send_due` sends the streams due this round
(:class:`~link.mavlink.streams.StreamTable` keeps their grids), and
MAV_CMD_REQUEST_MESSAGE sends one instance of any of them at once. The
commands answered here (REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES,
GET_HOME_POSITION, SET/GET_MESSAGE_INTERVAL) are listed in
:data:`~link.mavlink.dispatch.ANSWERS`; REQUEST_DATA_STREAM (ArduPilot's
stream groups, :data:`STREAM_GROUPS`, which QGroundControl and MAVProxy
set rates with) is a message handler here. A new streamed message is a
builder here plus its rate in :mod:`link.mavlink.streams` (and its group
in :data:`STREAM_GROUPS` if ArduPilot has it in one).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink import streams as st
from link.mavlink import telemetry as tm
from link.mavlink.commands import as_int
from link.mavlink.records import MODE_GUIDED

if TYPE_CHECKING:
    from link.mavlink.vehicle import Reply, Vehicle

M = mavlink2
#: Builds message ``msg_id`` as of now: ``(vehicle, t_boot_ms) -> Frame``, ``None``: nothing to send.
Builder = Callable[["Vehicle", int], "tm.Frame | None"]


def _heartbeat(v: Vehicle, t_ms: int) -> tm.Frame:
    status = v.status()
    v.shown = (status.armed, status.mode, tm.system_state(status))
    return v.telemetry.heartbeat(t_ms, status)


def _position_target(v: Vehicle, t_ms: int) -> tm.Frame | None:
    """The guided setpoint in effect, while in GUIDED."""
    if v.guided_echo is None or v.status().mode != MODE_GUIDED:
        v.guided_echo = None
        return None
    return v.telemetry.position_target(t_ms, v.guided_echo)


BUILDERS: dict[int, Builder] = {
    st.HEARTBEAT: _heartbeat,
    st.SYS_STATUS: lambda v, t: v.telemetry.sys_status(t, v.status(), v.counters["rx_bad"]),
    st.SYSTEM_TIME: lambda v, t: v.telemetry.system_time(t, v.out.wall_clock()),
    st.MISSION_CURRENT: lambda v, t: v.telemetry.mission_current(v.status(), v.waypoint_count),
    st.LOCAL_POSITION_NED: lambda v, t: v.telemetry.local_position(t, v.status()),
    st.GLOBAL_POSITION_INT: lambda v, t: v.telemetry.global_position(t, v.status()),
    st.ATTITUDE: lambda v, t: v.telemetry.attitude(t, v.status()),
    st.NAV_CONTROLLER_OUTPUT: lambda v, t: v.telemetry.nav_controller(t, v.status()),
    st.POSITION_TARGET_LOCAL_NED: _position_target,
    st.WHEEL_DISTANCE: lambda v, t: v.telemetry.wheel_distance(t, v.status()),
    st.HOME_POSITION: lambda v, t: v.telemetry.home_position(t),
    st.CURRENT_MODE: lambda v, t: v.telemetry.current_mode(t, v.status()),
    st.AUTOPILOT_VERSION: lambda v, t: v.telemetry.autopilot_version(t),
}


def send_due(v: Vehicle, now_s: float) -> None:
    """A round's step: look at the status when due, send the streams due."""
    if now_s >= v.next_poll_s:
        v.status()  # looks at the status: mode change, mission progress, control
    due = v.streams.due(now_s)
    if not due:
        return
    t_ms = v.boot_ms()
    send = v.send_frame
    builders = BUILDERS
    for msg_id in due:
        builder = builders.get(msg_id)
        frame = builder(v, t_ms) if builder is not None else None
        if frame is not None:
            send(frame)


def request_message(v: Vehicle, p: tuple[float, ...]) -> Reply:
    """MAV_CMD_REQUEST_MESSAGE (p1 message id, p2 index): one instance now, or UNSUPPORTED at once."""
    msg_id, index = as_int(p[0]), as_int(p[1]) or 0
    if msg_id == st.AVAILABLE_MODES:
        count = len(v.modes)
        if index == 0:
            return M.MAV_RESULT_ACCEPTED, [v.telemetry.available_modes(i) for i in range(1, count + 1)]
        if 1 <= index <= count:
            return M.MAV_RESULT_ACCEPTED, [v.telemetry.available_modes(index)]
        return M.MAV_RESULT_DENIED, []
    builder = BUILDERS.get(msg_id) if msg_id is not None else None
    frame = builder(v, v.boot_ms()) if builder is not None else None
    return (M.MAV_RESULT_ACCEPTED, [frame]) if frame is not None else (M.MAV_RESULT_UNSUPPORTED, [])


def autopilot_capabilities(v: Vehicle, p: tuple[float, ...]) -> Reply:
    """MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (legacy): AUTOPILOT_VERSION."""
    return M.MAV_RESULT_ACCEPTED, [v.telemetry.autopilot_version(v.boot_ms())]


def home_position(v: Vehicle, p: tuple[float, ...]) -> Reply:
    """MAV_CMD_GET_HOME_POSITION: HOME_POSITION (the local origin)."""
    return M.MAV_RESULT_ACCEPTED, [v.telemetry.home_position(v.boot_ms())]


def set_message_interval(v: Vehicle, p: tuple[float, ...]) -> Reply:
    """MAV_CMD_SET_MESSAGE_INTERVAL (p1 message id, p2 microseconds, -1 off, 0 default)."""
    return v.streams.set_interval(as_int(p[0]), p[1], v.now_s), []


def get_message_interval(v: Vehicle, p: tuple[float, ...]) -> Reply:
    """MAV_CMD_GET_MESSAGE_INTERVAL: MESSAGE_INTERVAL after the ACK."""
    msg_id = as_int(p[0])
    interval = v.streams.interval_us(msg_id)
    return M.MAV_RESULT_ACCEPTED, [(M.MAVLink_message_interval_message, (msg_id or 0, interval))]


# ------------------------------------------------------------------ REQUEST_DATA_STREAM (ArduPilot)
#: ArduPilot's stream groups, as REQUEST_DATA_STREAM names them (MAV_DATA_STREAM id -> the group's
#: SR*_ parameter and the messages of ours it holds, after ArduPilot's Rover: libraries/GCS_MAVLink's
#: stream table). The groups without a message of ours (RAW_SENS, RC_CHAN, RAW_CTRL, EXTRA2) are
#: still groups: a request for them is taken and changes nothing. PARAMS and ADSB have no
#: MAV_DATA_STREAM id; HEARTBEAT, HOME_POSITION and CURRENT_MODE are in no group.
STREAM_GROUPS: dict[int, tuple[str, tuple[int, ...]]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_SENS", ()),
    # SYS_STATUS, MISSION_CURRENT (ArduPilot's CURRENT_WAYPOINT), NAV_CONTROLLER_OUTPUT; our
    # POSITION_TARGET_LOCAL_NED where ArduPilot sends its POSITION_TARGET_GLOBAL_INT.
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("EXT_STAT", (st.SYS_STATUS, st.MISSION_CURRENT, st.NAV_CONTROLLER_OUTPUT,
                                                     st.POSITION_TARGET_LOCAL_NED)),
    M.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHAN", ()),
    M.MAV_DATA_STREAM_RAW_CONTROLLER: ("RAW_CTRL", ()),
    M.MAV_DATA_STREAM_POSITION: ("POSITION", (st.GLOBAL_POSITION_INT, st.LOCAL_POSITION_NED)),
    # ATTITUDE; WHEEL_DISTANCE is in EXTRA1 on a Rover (ArduPilot 4.7; EXTRA3 before).
    M.MAV_DATA_STREAM_EXTRA1: ("EXTRA1", (st.ATTITUDE, st.WHEEL_DISTANCE)),
    M.MAV_DATA_STREAM_EXTRA2: ("EXTRA2", ()),
    M.MAV_DATA_STREAM_EXTRA3: ("EXTRA3", (st.SYSTEM_TIME,)),
}


def on_request_data_stream(v: Vehicle, msg: Any, now_s: float) -> None:
    """REQUEST_DATA_STREAM as ArduPilot takes it: every message of the group at ``req_message_rate``
    Hz (ALL: every group; rate 0 or ``start_stop`` 0 stops the group; another ``start_stop``, or a
    stream id that is no group, changes nothing). No answer is sent. A group's rate replaces
    what SET_MESSAGE_INTERVAL set for its messages, and a later SET_MESSAGE_INTERVAL replaces it
    for one message (both set the same per-message interval)."""
    if msg.start_stop not in (0, 1):
        return
    rate_hz = int(msg.req_message_rate) if msg.start_stop == 1 else 0
    if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
        ids = [msg_id for _, group in STREAM_GROUPS.values() for msg_id in group]
    elif msg.req_stream_id in STREAM_GROUPS:
        ids = list(STREAM_GROUPS[msg.req_stream_id][1])
    else:
        return
    interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
    for msg_id in ids:
        v.streams.set_interval(msg_id, interval_us, now_s)
