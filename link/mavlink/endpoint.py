"""The onboard MAVLink endpoint, serviced from the firmware loop.

:class:`MavlinkEndpoint` makes the robot look like a MAVLink vehicle to
MAVProxy and QGroundControl (what they need: reference
``mavlink-vehicle.md``). The loop calls :meth:`MavlinkEndpoint.service` once
per cycle, between cycles, with its time and a frozen
:class:`~link.mavlink.records.VehicleStatus`; the call never blocks (all
sockets are non-blocking, at most ``max_rx_messages`` messages are handled
per call, telemetry is sent when due) and never raises: bad input is
counted in :attr:`MavlinkEndpoint.counters` and dropped.

It returns the ground station's requests. Commands the loop decides on
(arm, mode, mission start, ...) carry a token; the loop answers each with
:meth:`MavlinkEndpoint.complete_command` when it knows the outcome (arming:
when the drives confirm). Until then the ground station gets COMMAND_ACK
IN_PROGRESS from the next service() call, and FAILED after
``command_timeout_s``. Parameter sets are validated and applied by the
loop's ``apply_params`` callback inside service(), so a change lands between
two cycles and PARAM_VALUE always reports the value in effect.

See ``docs/mavlink.md`` for the message set, frames and conventions.
"""

from __future__ import annotations

import collections
import itertools
import time
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink import streams as st
from link.mavlink import telemetry as tm
from link.mavlink.commands import LOOP_COMMANDS, PendingCommands, as_int, loop_request, mode_request, set_current
from link.mavlink.config import MavlinkConfig
from link.mavlink.guided import guided_setpoint
from link.mavlink.mission import LocalOrigin, MissionProtocol
from link.mavlink.params import ApplyFn, ParameterTable
from link.mavlink.records import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    CommandRequest,
    CommandResult,
    GcsRequest,
    Severity,
    VehicleStatus,
)
from link.mavlink.signing import advance_timestamp, install_signing, load_signing_key, signing_timestamp
from link.mavlink.statustext import StatusTexts
from link.mavlink.tlog import TlogWriter
from link.mavlink.transport import Transport, open_transport

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: ground stations only adopt vehicles with it
HEARTBEAT_EARLY_S = 0.1  # a mode or arming change is announced at once, at most this often
M = mavlink2

_MISSION_KINDS = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                            "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_ACK"})
_FTP_NAK, _FTP_ACK, _FTP_ERR_UNKNOWN_COMMAND = 129, 128, 7
_Reply = tuple[int, list[Any]]  # MAV_RESULT and the messages to send after the ACK


def _version() -> tuple[int, int, int]:
    try:
        parts = [int(p) for p in metadata.version("difftrack").split(".")[:3]]
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0, 0)
    parts += [0] * (3 - len(parts))
    return parts[0], parts[1], parts[2]


class MavlinkEndpoint:
    """A MAVLink vehicle endpoint on ``cfg.url``.

    Parameters
    ----------
    cfg
        Endpoint configuration (``[mavlink]``).
    params
        The parameter table (indices and count fixed for the session).
    apply_params
        The loop's validator: called with ``{config key: value}`` for every
        PARAM_SET that passes the table's own checks; returns ``None`` once
        the value is in effect or a short reason to refuse. ``None`` accepts
        anything within the table's ranges.
    modes
        ArduRover mode numbers the loop implements; others are refused.
    tlog_path
        Where to write the telemetry log of both directions, or ``None``.
    wall_clock
        Unix time source for SYSTEM_TIME, tlog stamps and signing
        timestamps (loop time comes as ``now_s`` arguments).
    transport
        An already open transport (tests); by default ``cfg.url`` is opened.

    Raises
    ------
    link.errors.BusSpecError
        When the url cannot be opened.
    link.mavlink.signing.SigningKeyError
        When signing is configured and the key file is unusable.
    """

    def __init__(self, cfg: MavlinkConfig, params: ParameterTable, *,
                 apply_params: ApplyFn | None = None,
                 modes: Sequence[int] = (MODE_HOLD, MODE_AUTO, MODE_GUIDED),
                 tlog_path: str | Path | None = None,
                 wall_clock: Callable[[], float] = time.time,
                 transport: Transport | None = None) -> None:
        self.cfg = cfg
        self.params = params
        self._apply = apply_params
        self.modes = tuple(modes)
        self._wall = wall_clock
        key = load_signing_key(cfg.signing_key_path) if cfg.signing_key_path is not None else None
        self._transport = transport if transport is not None else open_transport(cfg.url)
        self.mav = M.MAVLink(None, srcSystem=cfg.system_id, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if key is not None:
            install_signing(self.mav, key, initial_timestamp=signing_timestamp(wall_clock()))
        self._tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self.origin = LocalOrigin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
        self._texts = StatusTexts(cfg.statustext_rate_hz, cfg.statustext_burst)
        self._mission = MissionProtocol(
            self.mav, self._send, self._texts.say, self.origin, max_items=cfg.mission_max_items,
            max_range_m=cfg.mission_max_range_m, item_timeout_s=cfg.mission_item_timeout_s,
            retries=cfg.mission_retries)
        self._streams = st.StreamTable(cfg)
        self._pending = PendingCommands(cfg.command_timeout_s)
        self._version = _version()
        self._tokens = itertools.count(1)
        self._boot_s: float | None = None
        self._now_s = 0.0
        self._last_s: float | None = None
        self._calls = 0
        self._status = VehicleStatus()
        self._param_queue: collections.deque[int] = collections.deque()
        self._param_tokens = 1.0
        self._guided_echo: Any = None
        self._last_mission_seq: int | None = None
        self._last_reached = -1
        self._shown: tuple[bool, int, int] | None = None
        self.gcs_last_seen_s: float | None = None
        self._counters: dict[str, int] = collections.defaultdict(int)
        self._handlers: dict[str, Callable[[Any, float, list[GcsRequest]], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "PARAM_REQUEST_LIST": self._on_param_list,
            "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_SET": self._on_param_set,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_guided,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "TIMESYNC": self._on_timesync,
            "SETUP_SIGNING": self._on_setup_signing,
        }

    # --- public API ---------------------------------------------------------

    @property
    def signing_enabled(self) -> bool:
        """Signing is on (a key was loaded)."""
        return self.mav.signing.secret_key is not None

    @property
    def waypoints(self) -> tuple[tuple[float, float], ...]:
        """The stored mission's waypoints (items 1..n), ``(x1_m, x2_m)``."""
        return self._mission.waypoints

    @property
    def transport(self) -> Transport:
        """The byte transport (its local address or port helps tests)."""
        return self._transport

    @property
    def pending_commands(self) -> int:
        """Requests handed to the loop and not answered yet."""
        return len(self._pending)

    @property
    def counters(self) -> dict[str, int]:
        """Counts for the report: traffic, refusals, bad input, signing."""
        out = dict(self._counters)
        out.update(self._mission.counters)
        out.update(tx_dropped=self._transport.dropped, statustext_sent=self._texts.sent,
                   statustext_dropped=self._texts.dropped)
        sig = self.mav.signing
        out.update(signed_good=sig.goodsig_count, signed_bad=sig.badsig_count,
                   unsigned_accepted=sig.unsigned_count, signing_rejected=sig.reject_count)
        return out

    def service(self, now_s: float, status: VehicleStatus) -> list[GcsRequest]:
        """Do one bounded round of link work; return the new requests.

        Parameters
        ----------
        now_s
            Loop time (simulated or monotonic), seconds, non-decreasing.
        status
            This cycle's vehicle status.
        """
        requests: list[GcsRequest] = []
        if self._boot_s is None:
            self._boot_s = now_s
        self._now_s, self._status = now_s, status
        self._calls += 1
        steps: tuple[Callable[[], None], ...] = (
            lambda: self._receive(now_s, requests), lambda: self._mission.poll(now_s),
            lambda: self._poll_pending(now_s), lambda: self._track_mission(status),
            lambda: self._take_events(status), lambda: self._send_params(now_s),
            lambda: self._send_telemetry(now_s, status),
            lambda: self._texts.drain(now_s, self._send_text), self._flush)
        for step in steps:
            try:
                step()
            except Exception:  # never let the link break the loop: count and carry on
                self._counters["internal_errors"] += 1
        self._last_s = now_s
        return requests

    def complete_command(self, request: CommandRequest, result: CommandResult,
                         reason: str | None = None) -> bool:
        """Answer a command request returned by service().

        Sends COMMAND_ACK with ``result`` to whoever asked (and a STATUSTEXT
        with ``reason`` when it was not accepted). Returns ``False`` when the
        request is unknown or was already answered or timed out.
        """
        pending = self._pending.pop(request.token)
        if pending is None:
            return False
        try:
            if pending.command is not None:
                self._ack(pending.command, int(result), pending.requester)
            if result != CommandResult.ACCEPTED:
                name = type(request).__name__
                self._texts.say(f"{name}: {reason or CommandResult(result).name}", Severity.WARNING)
        except Exception:
            self._counters["internal_errors"] += 1
        return True

    def close(self) -> None:
        """Close the transport and the tlog."""
        self._transport.close()
        if self._tlog is not None:
            self._tlog.close()

    def __enter__(self) -> MavlinkEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- sending ------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        try:
            buf = msg.pack(self.mav)
        except Exception:
            self._counters["tx_errors"] += 1
            return
        self.mav.seq = (self.mav.seq + 1) % 256
        if self._transport.write(buf):
            self._counters["tx_packets"] += 1
        if self._tlog is not None:
            self._tlog.write(self._wall(), buf)

    def _send_text(self, severity: int, text: bytes) -> None:
        self._send(self.mav.statustext_encode(severity, text))

    def _ack(self, command: int, result: int, dst: tuple[int, int], progress: int = 0) -> None:
        self._send(self.mav.command_ack_encode(command, result, progress, 0, dst[0], dst[1]))

    def _flush(self) -> None:
        self._transport.flush()
        if self._tlog is not None:
            self._tlog.maybe_flush(self._wall())
        advance_timestamp(self.mav, self._wall())

    # --- receiving ----------------------------------------------------------

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = M.HEADER_LEN_V1 + 2
        self.mav.have_prefix_error = False

    def _parse(self, data: bytes) -> Any:
        try:
            return self.mav.parse_char(data)
        except Exception:
            self._counters["rx_bad"] += 1
            self._reset_parser()
            return None

    def _receive(self, now_s: float, requests: list[GcsRequest]) -> None:
        if self._transport.reset_parser:
            self._transport.reset_parser = False
            self._reset_parser()
        handled = 0
        while handled < self.cfg.max_rx_messages:
            msg = self._parse(b"")  # complete packets left from the last call come first
            if msg is None:
                chunks = self._transport.receive(1)
                if not chunks:
                    return
                self._counters["rx_bytes"] += len(chunks[0])
                if self._transport.datagrams and self.mav.buf_len() > 0:
                    # the previous datagram ended inside a packet: those bytes are
                    # garbage, and must not swallow the start of this datagram
                    self._counters["rx_bad"] += 1
                    self._reset_parser()
                msg = self._parse(chunks[0])
                if msg is None:
                    continue
            handled += 1
            self._dispatch(msg, now_s, requests)

    def _dispatch(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self._counters["rx_refused_signature" if "signature" in reason else "rx_bad"] += 1
            return
        if kind.startswith("UNKNOWN_"):
            self._counters["rx_unknown"] += 1
            return
        self._counters["rx_packets"] += 1
        if self._tlog is not None and kind != "SETUP_SIGNING":
            self._tlog.write(self._wall(), msg.get_msgbuf())
        target_sys = getattr(msg, "target_system", None)
        target_comp = getattr(msg, "target_component", None)
        if (target_sys not in (None, 0, self.cfg.system_id)
                or target_comp not in (None, 0, COMPONENT_ID)):
            self._counters["rx_not_for_us"] += 1
            return
        try:
            if kind in _MISSION_KINDS:
                done = self._mission.handle(msg, now_s)
                if done is not None:
                    self._last_reached = -1
                    requests.append(done)
                return
            handler = self._handlers.get(kind)
            if handler is None:
                self._counters["rx_ignored"] += 1
                return
            handler(msg, now_s, requests)
        except Exception:
            self._counters["handler_errors"] += 1

    # --- small protocols ----------------------------------------------------

    def _on_heartbeat(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.gcs_last_seen_s = now_s

    def _on_ftp(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        """NAK every MAVLink FTP request (ERR_UnknownCommand): no FTP here."""
        payload = list(msg.payload)
        opcode = payload[3]
        if opcode in (_FTP_ACK, _FTP_NAK):
            return
        seq = (payload[0] | (payload[1] << 8)) + 1
        reply = [seq & 0xFF, (seq >> 8) & 0xFF, payload[2], _FTP_NAK, 1, opcode, 0, 0, 0, 0, 0, 0,
                 _FTP_ERR_UNKNOWN_COMMAND] + [0] * 238
        self._send(self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), reply))
        self._counters["ftp_naks"] += 1

    def _on_timesync(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        if msg.tc1 == 0:  # a request; a nonzero tc1 is someone's reply
            self._send(self.mav.timesync_encode(int(now_s * 1e9), msg.ts1))
            self._counters["timesync_replies"] += 1

    def _on_setup_signing(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        self._counters["setup_signing_ignored"] += 1
        self._texts.say_once("setup_signing", "SETUP_SIGNING ignored: key is set onboard", now_s)

    # --- parameters ---------------------------------------------------------

    def _param_value(self, index: int) -> Any:
        spec = self.params.specs[index]
        return self.mav.param_value_encode(spec.name.encode("ascii"), self.params.wire_value(index),
                                           spec.wire_type, len(self.params), index)

    def _on_param_list(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        self._param_queue = collections.deque(range(len(self.params)))

    def _on_param_read(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        index: int | None = msg.param_index
        if index is None or index < 0:
            index = self.params.index_of(msg.param_id)
            if index is None:
                self._texts.say_once(f"read:{msg.param_id}", f"Unknown parameter {msg.param_id}", now_s)
                return
        if 0 <= index < len(self.params):
            self._send(self._param_value(index))

    def _on_param_set(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        name = str(msg.param_id)
        index: int | None
        reason: str | None
        if not 1 <= msg.param_type <= 10:
            index, reason = self.params.index_of(name), "bad param_type"
        else:
            index, reason = self.params.set(name, float(msg.param_value), self._apply)
        if reason is None:
            self._counters["param_sets_accepted"] += 1
        else:
            self._counters["param_sets_refused"] += 1
            self._texts.say(f"{name}: {reason}" if index is not None else f"Unknown parameter {name}",
                            Severity.WARNING)
        if index is not None:
            self._send(self._param_value(index))  # always the value actually stored

    def _send_params(self, now_s: float) -> None:
        """Answer PARAM_REQUEST_LIST at ``param_rate_hz`` (a burst of 0.1 s at most)."""
        if not self._param_queue:
            self._param_tokens = 1.0
            return
        dt = max(now_s - self._last_s, 0.0) if self._last_s is not None else 0.0
        rate = self.cfg.param_rate_hz
        self._param_tokens = min(self._param_tokens + rate * dt, max(rate * 0.1, 1.0))
        while self._param_queue and self._param_tokens >= 1.0:
            self._send(self._param_value(self._param_queue.popleft()))
            self._param_tokens -= 1.0

    # --- commands -----------------------------------------------------------

    def _on_command_long(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg.command, p, (msg.get_srcSystem(), msg.get_srcComponent()), now_s, requests)

    def _on_command_int(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(msg.command, p, (msg.get_srcSystem(), msg.get_srcComponent()), now_s, requests)

    def _command(self, command: int, p: tuple[float, ...], src: tuple[int, int], now_s: float,
                 requests: list[GcsRequest]) -> None:
        """Answer at once, or hand the command to the loop (ACK when it completes)."""
        try:
            if command in LOOP_COMMANDS:
                outcome = loop_request(command, p, next(self._tokens), modes=self.modes,
                                       waypoint_count=len(self.waypoints))
                if not isinstance(outcome, tuple):
                    self._register(outcome, command, src, now_s, requests)
                    return
                result, reason = outcome
                if reason is not None:
                    self._texts.say(reason, Severity.WARNING)
                reply: _Reply = (result, [])
            else:
                reply = self._answer(command, p)
        except Exception:
            self._counters["handler_errors"] += 1
            reply = (M.MAV_RESULT_FAILED, [])
        if reply[0] == M.MAV_RESULT_UNSUPPORTED:
            self._counters["commands_unsupported"] += 1
        self._ack(command, reply[0], src)
        for followup in reply[1]:
            self._send(followup)

    def _answer(self, command: int, p: tuple[float, ...]) -> _Reply:
        """Commands the endpoint answers itself."""
        status = self._status
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(as_int(p[0]), as_int(p[1]) or 0, status)
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, [self._build(st.AUTOPILOT_VERSION, status)]
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [self._build(st.HOME_POSITION, status)]
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._streams.set_interval(as_int(p[0]), p[1], self._now_s), []
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = as_int(p[0])
            interval = self._streams.interval_us(msg_id)
            return M.MAV_RESULT_ACCEPTED, [self.mav.message_interval_encode(msg_id or 0, interval)]
        return M.MAV_RESULT_UNSUPPORTED, []

    def _register(self, request: CommandRequest, command: int | None, src: tuple[int, int],
                  now_s: float, requests: list[GcsRequest]) -> None:
        if self._pending.full:
            self._counters["commands_rejected_busy"] += 1
            if command is not None:
                self._ack(command, M.MAV_RESULT_TEMPORARILY_REJECTED, src)
            return
        earlier = self._pending.add(request, command, src, now_s, self._calls)
        if earlier is not None:
            self._counters["commands_duplicate"] += 1  # a ground-station retry
            if command is not None and earlier.in_progress:
                self._ack(command, M.MAV_RESULT_IN_PROGRESS, src)
            return
        self._counters["commands_to_loop"] += 1
        requests.append(request)

    def _poll_pending(self, now_s: float) -> None:
        expired, progress = self._pending.poll(now_s, self._calls)
        for pending in expired:
            self._counters["commands_timed_out"] += 1
            if pending.command is not None:
                self._ack(pending.command, M.MAV_RESULT_FAILED, pending.requester)
            self._texts.say(f"{type(pending.request).__name__}: timed out", Severity.WARNING)
        for pending in progress:
            assert pending.command is not None
            self._ack(pending.command, M.MAV_RESULT_IN_PROGRESS, pending.requester, progress=255)

    def _on_set_mode(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        """SET_MODE (message 11); ArduPilot acknowledges it with COMMAND_ACK(command=11)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_DENIED, src)
            return
        outcome = mode_request(next(self._tokens), int(msg.custom_mode), self.modes)
        if isinstance(outcome, tuple):
            if outcome[1] is not None:
                self._texts.say(outcome[1], Severity.WARNING)
            self._ack(M.MAVLINK_MSG_ID_SET_MODE, outcome[0], src)
        else:
            self._register(outcome, M.MAVLINK_MSG_ID_SET_MODE, src, now_s, requests)

    def _on_mission_set_current(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        outcome = set_current(next(self._tokens), msg.seq, len(self.waypoints))
        if isinstance(outcome, tuple):
            if outcome[1] is not None:
                self._texts.say(outcome[1], Severity.WARNING)
            return
        self._register(outcome, None, (msg.get_srcSystem(), msg.get_srcComponent()), now_s, requests)

    # --- guided -------------------------------------------------------------

    def _on_guided(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        status = self._status
        if not (status.armed and status.mode == MODE_GUIDED):
            self._counters["guided_refused"] += 1
            self._texts.say_once("guided", "Guided setpoint ignored: not armed in GUIDED", now_s)
            return
        setpoint = guided_setpoint(msg, now_s, status)
        if setpoint is None:
            self._counters["guided_refused"] += 1
            self._texts.say_once("guided_bad", "Guided setpoint refused: frame or mask", now_s)
            return
        self._guided_echo = msg
        self._counters["guided_accepted"] += 1
        requests.append(setpoint)

    # --- telemetry ----------------------------------------------------------

    def _build(self, msg_id: int, status: VehicleStatus) -> Any:
        """Message ``msg_id`` as of now, ``None`` when there is nothing to send."""
        boot = self._boot_s if self._boot_s is not None else self._now_s
        ctx = tm.Context(boot, self._now_s, self.origin, self.modes, self._version)
        mav = self.mav
        if msg_id == st.HEARTBEAT:
            return tm.heartbeat(mav, status)
        if msg_id == st.SYS_STATUS:
            return tm.sys_status(mav, status, self._counters["rx_bad"])
        if msg_id == st.SYSTEM_TIME:
            return tm.system_time(mav, ctx, self._wall())
        if msg_id == st.MISSION_CURRENT:
            return tm.mission_current(mav, status, len(self.waypoints))
        if msg_id == st.LOCAL_POSITION_NED:
            return tm.local_position(mav, ctx, status)
        if msg_id == st.ATTITUDE:
            return tm.attitude(mav, ctx, status)
        if msg_id == st.NAV_CONTROLLER_OUTPUT:
            return tm.nav_controller(mav, status)
        if msg_id == st.POSITION_TARGET_LOCAL_NED:
            return self._guided_target(ctx, status)
        if msg_id == st.WHEEL_DISTANCE:
            return tm.wheel_distance(mav, ctx, status)
        if msg_id == st.HOME_POSITION:
            return tm.home_position(mav, ctx)
        if msg_id == st.CURRENT_MODE:
            return tm.current_mode(mav, status)
        if msg_id == st.AUTOPILOT_VERSION:
            return tm.autopilot_version(mav, ctx)
        return None

    def _guided_target(self, ctx: tm.Context, status: VehicleStatus) -> Any:
        """POSITION_TARGET_LOCAL_NED: the active guided setpoint, as received."""
        echo = self._guided_echo
        if echo is None or status.mode != MODE_GUIDED:
            self._guided_echo = None
            return None
        return self.mav.position_target_local_ned_encode(
            tm.boot_ms(ctx), echo.coordinate_frame, echo.type_mask, echo.x, echo.y, echo.z,
            echo.vx, echo.vy, echo.vz, echo.afx, echo.afy, echo.afz, echo.yaw, echo.yaw_rate)

    def _request_message(self, msg_id: int | None, index: int, status: VehicleStatus) -> _Reply:
        """MAV_CMD_REQUEST_MESSAGE: one instance now, or UNSUPPORTED at once."""
        if msg_id == st.AVAILABLE_MODES:
            if index == 0:
                return M.MAV_RESULT_ACCEPTED, [tm.available_modes(self.mav, self.modes, i)
                                               for i in range(1, len(self.modes) + 1)]
            if 1 <= index <= len(self.modes):
                return M.MAV_RESULT_ACCEPTED, [tm.available_modes(self.mav, self.modes, index)]
            return M.MAV_RESULT_DENIED, []
        msg = self._build(msg_id, status) if msg_id is not None else None
        return (M.MAV_RESULT_ACCEPTED, [msg]) if msg is not None else (M.MAV_RESULT_UNSUPPORTED, [])

    def _send_telemetry(self, now_s: float, status: VehicleStatus) -> None:
        shown = (status.armed, status.mode, tm.system_state(status))
        if self._shown is not None and shown != self._shown:
            self._streams.send_heartbeat_now(now_s, HEARTBEAT_EARLY_S)
        for msg_id in self._streams.due(now_s):
            msg = self._build(msg_id, status)
            if msg is not None:
                self._send(msg)
                if msg_id == st.HEARTBEAT:
                    self._shown = shown

    def _track_mission(self, status: VehicleStatus) -> None:
        """MISSION_CURRENT when the current item changes; MISSION_ITEM_REACHED once per item."""
        count = len(self.waypoints)
        current = tm.mission_current(self.mav, status, count)
        if current.seq != self._last_mission_seq:
            self._last_mission_seq = current.seq
            self._send(current)
        reached = status.mission_reached_index
        if reached is None or reached < self._last_reached:
            self._last_reached = -1  # a new run
        if reached is not None:
            for index in range(self._last_reached + 1, min(reached, count - 1) + 1):
                self._send(self.mav.mission_item_reached_encode(index + 1))
            self._last_reached = max(self._last_reached, reached)

    def _take_events(self, status: VehicleStatus) -> None:
        for event in status.events:
            self._texts.say(event.text, event.severity)
