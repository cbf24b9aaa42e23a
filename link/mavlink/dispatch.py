"""The endpoint's dispatch tables: which function handles which message, which command.

:data:`HANDLERS` maps a received message's type name (pymavlink's
``msg.get_type()``) to its :data:`~link.mavlink.vehicle.Handler`, a
function ``(v, msg, now_s) -> None`` in the room of its concern;
:data:`ANSWERS` maps a MAV_CMD the endpoint answers itself (COMMAND_LONG or
COMMAND_INT, not one the loop decides on) to an
:data:`~link.mavlink.vehicle.Answer`, ``(v, (p1, ..., p7)) -> (MAV_RESULT,
frames to send after the ACK)``. A message with no entry is counted
(``rx_ignored``); a command with none is UNSUPPORTED.

Adding a message handler
------------------------
One small function plus one table entry. Write ``on_<message>(v, msg,
now_s)`` in the room of its concern (a new ``<concern>_handlers.py`` for a
new concern: an external pose from ODOMETRY or VISION_POSITION_ESTIMATE
would be ``pose_handlers.py``), and add ``"<MESSAGE>": on_<message>`` below.
The handler sees the :class:`~link.mavlink.vehicle.Vehicle`: ``v.status()``
(this round's status), ``v.may_command(src, now_s)`` (refuse a station not
in control), ``v.send`` / ``v.out.ack`` (replies), ``v.texts`` (STATUSTEXT),
``v.counters`` (count what it refuses) and ``v.requests`` (append a record
for the loop, :mod:`link.mavlink.records`). It runs inside the control
cycle: no blocking, bounded work; what it raises is counted
(``handler_errors``) and dropped, never passed to the loop. Messages for
another system or component and bad packets never reach it
(:class:`~link.mavlink.inbox.Inbox`). State it keeps across rounds belongs
in a named field of the vehicle (or of a class the vehicle holds), rate
limits included (a PARAM_SET budget would be one). A command the endpoint
answers itself is one function ``(v, p) -> Reply`` plus one entry in
:data:`ANSWERS`.

The rooms
---------
- :mod:`~link.mavlink.link_handlers`: HEARTBEAT, TIMESYNC, FTP, SETUP_SIGNING;
- :mod:`~link.mavlink.command_handlers`: COMMAND_LONG/INT, SET_MODE, MISSION_SET_CURRENT;
- :mod:`~link.mavlink.mission_handlers`: the MISSION_* protocol;
- :mod:`~link.mavlink.param_handlers`: the PARAM_* protocol;
- :mod:`~link.mavlink.guided_handlers`: SET_POSITION_TARGET_LOCAL_NED;
- :mod:`~link.mavlink.stream_handlers`: telemetry streams, the commands about them, and
  REQUEST_DATA_STREAM (ArduPilot's stream groups).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink import command_handlers as cmd
from link.mavlink import guided_handlers as guided
from link.mavlink import link_handlers as link
from link.mavlink import mission_handlers as mission
from link.mavlink import param_handlers as param
from link.mavlink import stream_handlers as stream
from link.mavlink.vehicle import Answer, Handler

M = mavlink2

HANDLERS: dict[str, Handler] = {
    # the link
    "HEARTBEAT": link.on_heartbeat,
    "TIMESYNC": link.on_timesync,
    "FILE_TRANSFER_PROTOCOL": link.on_file_transfer,
    "SETUP_SIGNING": link.on_setup_signing,
    # commands
    "COMMAND_LONG": cmd.on_command_long,
    "COMMAND_INT": cmd.on_command_int,
    "SET_MODE": cmd.on_set_mode,
    "MISSION_SET_CURRENT": cmd.on_mission_set_current,
    # the mission protocol (the writes only from a station in control)
    "MISSION_COUNT": mission.on_mission_write,
    "MISSION_CLEAR_ALL": mission.on_mission_write,
    "MISSION_ITEM": mission.on_mission,
    "MISSION_ITEM_INT": mission.on_mission,
    "MISSION_REQUEST_LIST": mission.on_mission,
    "MISSION_REQUEST": mission.on_mission,
    "MISSION_REQUEST_INT": mission.on_mission,
    "MISSION_ACK": mission.on_mission,
    # the parameter protocol
    "PARAM_REQUEST_LIST": param.on_param_request_list,
    "PARAM_REQUEST_READ": param.on_param_request_read,
    "PARAM_SET": param.on_param_set,
    # guided setpoints
    "SET_POSITION_TARGET_LOCAL_NED": guided.on_set_position_target,
    # telemetry rates by ArduPilot's stream groups
    "REQUEST_DATA_STREAM": stream.on_request_data_stream,
}

ANSWERS: dict[int, Answer] = {
    M.MAV_CMD_REQUEST_MESSAGE: stream.request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: stream.autopilot_capabilities,
    M.MAV_CMD_GET_HOME_POSITION: stream.home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: stream.set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: stream.get_message_interval,
}
