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
import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2

from link.mavlink import telemetry as tm
from link.mavlink.config import MavlinkConfig
from link.mavlink.mission import LocalOrigin, MissionProtocol
from link.mavlink.params import ApplyFn, ParameterTable
from link.mavlink.records import (
    MODE_AUTO, MODE_GUIDED, MODE_HOLD, MODE_NAMES, ArmDisarm, CommandRequest, CommandResult,
    Estop, GcsRequest, GuidedSetpoint, MissionSetCurrent, MissionStart, MissionUploaded,
    SetMode, Severity, VehicleStatus,
)
from link.mavlink.signing import advance_timestamp, install_signing, load_signing_key, signing_timestamp
from link.mavlink.tlog import TlogWriter
from link.mavlink.transport import Transport, open_transport

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: ground stations only adopt vehicles with it
HEARTBEAT_PERIOD_S = 1.0
HEARTBEAT_EARLY_S = 0.1
FORCE_ARM_MAGIC = 21196
STATUSTEXT_QUEUE = 16
SAY_COOLDOWN_S = 5.0
M = mavlink2

_IN_PROGRESS = M.MAV_RESULT_IN_PROGRESS
_MISSION_KINDS = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                            "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_ACK"})
_GUIDED_FRAMES = frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED,
                            M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED})
_BODY_FRAMES = frozenset({M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED})
_STANDARD_TO_CUSTOM = {M.MAV_STANDARD_MODE_POSITION_HOLD: MODE_HOLD, M.MAV_STANDARD_MODE_MISSION: MODE_AUTO}
_FTP_NAK, _FTP_ACK, _FTP_ERR_UNKNOWN_COMMAND = 129, 128, 7


def _int(value: float) -> int | None:
    """``value`` as an int if it is a finite whole-ish number, else ``None``."""
    return int(round(value)) if isinstance(value, (int, float)) and math.isfinite(value) else None


def _version() -> tuple[int, int, int]:
    try:
        parts = [int(p) for p in metadata.version("difftrack").split(".")[:3]]
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0, 0)
    parts += [0] * (3 - len(parts))
    return parts[0], parts[1], parts[2]


@dataclass(slots=True)
class _Stream:
    interval_s: float | None
    default_s: float | None
    next_s: float = 0.0


@dataclass(slots=True)
class _Pending:
    request: CommandRequest
    command: int | None  # None: from a message with no COMMAND_ACK (MISSION_SET_CURRENT)
    requester: tuple[int, int]
    deadline_s: float
    created_call: int
    in_progress: bool = False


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
        accepted-looking PARAM_SET; returns ``None`` once the value is in
        effect or a short reason to refuse. ``None`` accepts anything the
        table's ranges allow.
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
        self._mission = MissionProtocol(
            self.mav, self._send, self._say, self.origin, max_items=cfg.mission_max_items,
            max_range_m=cfg.mission_max_range_m, item_timeout_s=cfg.mission_item_timeout_s,
            retries=cfg.mission_retries)
        self._version = _version()
        self._tokens = itertools.count(1)
        self._pending: dict[int, _Pending] = {}
        self._boot_s: float | None = None
        self._now_s = 0.0
        self._calls = 0
        self._status = VehicleStatus()
        self._param_queue: collections.deque[int] = collections.deque()
        self._param_tokens = 0.0
        self._text_queue: collections.deque[tuple[str, int]] = collections.deque()
        self._text_tokens = float(cfg.statustext_burst)
        self._text_dropped_unreported = 0
        self._said: dict[str, float] = {}
        self._last_budget_s: float | None = None
        self._guided_echo: Any = None
        self._last_mission_seq: int | None = None
        self._last_reached = -1
        self._shown: tuple[bool, int, int] | None = None
        self.gcs_last_seen_s: float | None = None
        self._streams = self._default_streams()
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
    def counters(self) -> dict[str, int]:
        """Counts for the report: traffic, refusals, bad input, signing."""
        out = dict(self._counters)
        out.update(self._mission.counters)
        out["tx_dropped"] = self._transport.dropped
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
        for step in (lambda: self._receive(now_s, requests), lambda: self._mission.poll(now_s),
                     lambda: self._poll_pending(now_s), lambda: self._track_mission(status),
                     lambda: self._take_events(status), lambda: self._send_params(now_s),
                     lambda: self._send_telemetry(now_s, status), lambda: self._send_texts(now_s),
                     self._flush):
            try:
                step()
            except Exception:  # never let the link break the loop: count and carry on
                self._counters["internal_errors"] += 1
        return requests

    def complete_command(self, request: CommandRequest, result: CommandResult,
                         reason: str | None = None) -> bool:
        """Answer a command request returned by service().

        Sends COMMAND_ACK with ``result`` to whoever asked (and a STATUSTEXT
        with ``reason`` when it was not accepted). Returns ``False`` when the
        request is unknown or was already answered or timed out.
        """
        pending = self._pending.pop(request.token, None)
        if pending is None:
            return False
        try:
            if pending.command is not None:
                self._ack(pending.command, int(result), pending.requester)
            if result != CommandResult.ACCEPTED:
                name = type(request).__name__
                self._say(f"{name}: {reason or CommandResult(result).name}", Severity.WARNING)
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

    def _ack(self, command: int, result: int, dst: tuple[int, int], progress: int = 0) -> None:
        self._send(self.mav.command_ack_encode(command, result, progress, 0, dst[0], dst[1]))

    def _say(self, text: str, severity: Severity = Severity.INFO) -> None:
        """Queue a STATUSTEXT; a full queue drops the newest info-level text."""
        if len(self._text_queue) >= STATUSTEXT_QUEUE:
            victim = next((i for i, (_, sev) in enumerate(self._text_queue) if sev >= Severity.NOTICE), None)
            if victim is None and severity >= Severity.NOTICE:
                self._text_dropped_unreported += 1
                self._counters["statustext_dropped"] += 1
                return
            del self._text_queue[victim if victim is not None else 0]
            self._text_dropped_unreported += 1
            self._counters["statustext_dropped"] += 1
        self._text_queue.append((text, int(severity)))

    def _say_once(self, key: str, text: str, severity: Severity = Severity.WARNING) -> None:
        """:meth:`_say`, at most once per :data:`SAY_COOLDOWN_S` for ``key``."""
        last = self._said.get(key)
        if last is None or self._now_s - last >= SAY_COOLDOWN_S:
            self._said[key] = self._now_s
            self._say(text, severity)

    def _send_texts(self, now_s: float) -> None:
        rate, burst = self.cfg.statustext_rate_hz, float(self.cfg.statustext_burst)
        if self._last_budget_s is not None:
            self._text_tokens = min(burst, self._text_tokens + rate * max(now_s - self._last_budget_s, 0.0))
        while self._text_tokens >= 1.0 and (self._text_queue or self._text_dropped_unreported):
            if self._text_queue:
                text, severity = self._text_queue.popleft()
            else:
                text, severity = f"{self._text_dropped_unreported} messages suppressed", int(Severity.NOTICE)
                self._text_dropped_unreported = 0
            data = text.encode("ascii", "replace")[:50]
            self._send(self.mav.statustext_encode(severity, data))
            self._counters["statustext_sent"] += 1
            self._text_tokens -= 1.0

    def _flush(self) -> None:
        self._last_budget_s = self._now_s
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
            msg = self._parse(b"")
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
        try:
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
        self._say_once("setup_signing", "SETUP_SIGNING ignored: key is set onboard")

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
                self._say_once(f"read:{msg.param_id}", f"Unknown parameter {msg.param_id}")
                return
        if 0 <= index < len(self.params):
            self._send(self._param_value(index))

    def _on_param_set(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        name = str(msg.param_id)
        if not 1 <= msg.param_type <= 10:
            index, reason = self.params.index_of(name), "bad param_type"
        else:
            index, reason = self.params.set(name, float(msg.param_value), self._apply)
        if reason is None:
            self._counters["param_sets_accepted"] += 1
        else:
            self._counters["param_sets_refused"] += 1
            self._say(f"{name}: {reason}" if index is not None else f"Unknown parameter {name}",
                      Severity.WARNING)
        if index is not None:
            self._send(self._param_value(index))  # always the value actually stored

    def _send_params(self, now_s: float) -> None:
        if not self._param_queue:
            self._param_tokens = 1.0
            return
        dt = max(now_s - (self._last_budget_s if self._last_budget_s is not None else now_s), 0.0)
        self._param_tokens = min(self._param_tokens + self.cfg.param_rate_hz * dt,
                                 max(self.cfg.param_rate_hz * 0.1, 1.0))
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
        try:
            outcome = self._decide(command, p)
        except Exception:
            self._counters["handler_errors"] += 1
            outcome = (M.MAV_RESULT_FAILED, [])
        if isinstance(outcome, tuple):
            result, followups = outcome
            if result == M.MAV_RESULT_UNSUPPORTED:
                self._counters["commands_unsupported"] += 1
            self._ack(command, result, src)
            for followup in followups:
                self._send(followup)
            return
        self._register(outcome, command, src, now_s, requests)

    def _register(self, request: CommandRequest, command: int | None, src: tuple[int, int],
                  now_s: float, requests: list[GcsRequest]) -> None:
        same = dataclasses.replace(request, token=0)
        for pending in self._pending.values():
            if (pending.command == command and pending.requester == src
                    and dataclasses.replace(pending.request, token=0) == same):
                self._counters["commands_duplicate"] += 1  # a ground-station retry
                if command is not None and pending.in_progress:
                    self._ack(command, _IN_PROGRESS, src)
                return
        self._pending[request.token] = _Pending(request, command, src, now_s + self.cfg.command_timeout_s,
                                                self._calls)
        self._counters["commands_to_loop"] += 1
        requests.append(request)

    def _poll_pending(self, now_s: float) -> None:
        for token, pending in list(self._pending.items()):
            if now_s >= pending.deadline_s:
                del self._pending[token]
                self._counters["commands_timed_out"] += 1
                if pending.command is not None:
                    self._ack(pending.command, M.MAV_RESULT_FAILED, pending.requester)
                self._say(f"{type(pending.request).__name__}: timed out", Severity.WARNING)
            elif not pending.in_progress and pending.created_call < self._calls and pending.command is not None:
                pending.in_progress = True
                self._ack(pending.command, _IN_PROGRESS, pending.requester, progress=255)

    def _decide(self, command: int, p: tuple[float, ...]) -> tuple[int, list[Any]] | CommandRequest:
        """Immediate ``(MAV_RESULT, messages to send after the ACK)``, or a request for the loop."""
        token = next(self._tokens)
        status = self._status
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return M.MAV_RESULT_DENIED, []
            return ArmDisarm(token, arm=p[0] == 1.0, force=p[1] == FORCE_ARM_MAGIC)
        if command == M.MAV_CMD_DO_SET_MODE:
            mode = _int(p[1])
            if _int(p[0]) is None or not (int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) or mode is None:
                return M.MAV_RESULT_DENIED, []
            return self._mode_request(token, mode)
        if command == M.MAV_CMD_DO_SET_STANDARD_MODE:
            mode = _STANDARD_TO_CUSTOM.get(_int(p[0]) or -1)
            return self._mode_request(token, mode) if mode is not None else (M.MAV_RESULT_DENIED, [])
        if command == M.MAV_CMD_MISSION_START:
            return self._mission_start(token, p)
        if command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq, count = _int(p[0]), len(self.waypoints)
            if seq is None or count == 0 or not 0 <= seq <= count:
                return M.MAV_RESULT_DENIED, []
            return MissionSetCurrent(token, max(seq, 1) - 1)
        if command == M.MAV_CMD_DO_FLIGHTTERMINATION:
            return Estop(token) if p[0] >= 0.5 else (M.MAV_RESULT_DENIED, [])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(_int(p[0]), _int(p[1]) or 0, status)
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, [self._one_shot(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, status)]
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [self._one_shot(M.MAVLINK_MSG_ID_HOME_POSITION, status)]
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(_int(p[0]), p[1]), []
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = _int(p[0])
            stream = self._streams.get(msg_id) if msg_id is not None else None
            interval_us = 0 if stream is None else (-1 if stream.interval_s is None else int(stream.interval_s * 1e6))
            return M.MAV_RESULT_ACCEPTED, [self.mav.message_interval_encode(msg_id or 0, interval_us)]
        return M.MAV_RESULT_UNSUPPORTED, []

    def _mode_request(self, token: int, mode: int) -> tuple[int, list[Any]] | CommandRequest:
        if mode not in self.modes:
            self._say(f"Mode {MODE_NAMES.get(mode, mode)} not available", Severity.WARNING)
            return M.MAV_RESULT_DENIED, []
        return SetMode(token, mode)

    def _mission_start(self, token: int, p: tuple[float, ...]) -> tuple[int, list[Any]] | CommandRequest:
        count = len(self.waypoints)
        first, last = _int(p[0]) or 0, _int(p[1]) or 0
        if count == 0:
            self._say("No mission to start", Severity.WARNING)
            return M.MAV_RESULT_DENIED, []
        first_index = max(first, 1) - 1
        last_index = None if last <= 0 or last >= count else last - 1
        if first_index >= count or (last_index is not None and last_index < first_index):
            return M.MAV_RESULT_DENIED, []
        return MissionStart(token, first_index, last_index)

    def _on_set_mode(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_DENIED, src)
            return
        outcome = self._mode_request(next(self._tokens), int(msg.custom_mode))
        if isinstance(outcome, tuple):
            self._ack(M.MAVLINK_MSG_ID_SET_MODE, outcome[0], src)
        else:  # ArduPilot acknowledges SET_MODE with COMMAND_ACK(command=11)
            self._register(outcome, M.MAVLINK_MSG_ID_SET_MODE, src, now_s, requests)

    def _on_mission_set_current(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        count = len(self.waypoints)
        if count == 0 or not 0 <= msg.seq <= count:
            self._say("Mission item does not exist", Severity.WARNING)
            return
        request = MissionSetCurrent(next(self._tokens), max(msg.seq, 1) - 1)
        self._register(request, None, (msg.get_srcSystem(), msg.get_srcComponent()), now_s, requests)

    # --- guided -------------------------------------------------------------

    def _on_guided(self, msg: Any, now_s: float, requests: list[GcsRequest]) -> None:
        status = self._status
        if not (status.armed and status.mode == MODE_GUIDED):
            self._counters["guided_refused"] += 1
            self._say_once("guided", "Guided setpoint ignored: not armed in GUIDED")
            return
        setpoint = self._guided_setpoint(msg, now_s, status)
        if setpoint is None:
            self._counters["guided_refused"] += 1
            self._say_once("guided_bad", "Guided setpoint refused: frame or mask")
            return
        self._guided_echo = msg
        self._counters["guided_accepted"] += 1
        requests.append(setpoint)

    def _guided_setpoint(self, msg: Any, now_s: float, s: VehicleStatus) -> GuidedSetpoint | None:
        """Convert a SET_POSITION_TARGET_LOCAL_NED to the world frame (x1 north, x2 east).

        Frames 1 (absolute) and 7 (offset from the robot) are NED axes; 8
        and 9 are taken as ArduPilot Rover does: body axes (forward, right),
        which is what MAVProxy's ``velocity``/``position`` commands send.
        """
        frame, mask = msg.coordinate_frame, msg.type_mask
        if frame not in _GUIDED_FRAMES:
            return None
        body = frame in _BODY_FRAMES
        cos_t, sin_t = math.cos(s.theta_rad), math.sin(s.theta_rad)
        use_pos, use_vel = not mask & 0b11, not mask & 0b11000
        yaw = msg.yaw if not mask & 1024 and math.isfinite(msg.yaw) else None
        yaw_rate = msg.yaw_rate if not mask & 2048 and math.isfinite(msg.yaw_rate) else None
        if use_pos:
            if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
                return None
            if frame == M.MAV_FRAME_LOCAL_NED:
                point = (msg.x, msg.y)
            elif body:
                point = (s.x1_m + msg.x * cos_t - msg.y * sin_t, s.x2_m + msg.x * sin_t + msg.y * cos_t)
            else:
                point = (s.x1_m + msg.x, s.x2_m + msg.y)
            return GuidedSetpoint(now_s, position_m=point)
        if use_vel:
            if not (math.isfinite(msg.vx) and math.isfinite(msg.vy)):
                return None
            if body:  # forward speed; a differential drive cannot move sideways
                return GuidedSetpoint(now_s, speed_mps=msg.vx, yaw_rate_radps=yaw_rate, heading_rad=yaw)
            speed = math.hypot(msg.vx, msg.vy)
            heading = yaw if yaw is not None else (math.atan2(msg.vy, msg.vx) if speed > 1e-6 else None)
            return GuidedSetpoint(now_s, speed_mps=speed, yaw_rate_radps=yaw_rate, heading_rad=heading)
        if yaw is not None or yaw_rate is not None:
            return GuidedSetpoint(now_s, speed_mps=0.0, yaw_rate_radps=yaw_rate, heading_rad=yaw)
        return None

    # --- telemetry ----------------------------------------------------------

    def _default_streams(self) -> dict[int, _Stream]:
        def every(rate_hz: float | None) -> _Stream:
            period = None if rate_hz is None else 1.0 / rate_hz
            return _Stream(period, period)
        c = self.cfg
        return {
            M.MAVLINK_MSG_ID_HEARTBEAT: every(1.0 / HEARTBEAT_PERIOD_S),
            M.MAVLINK_MSG_ID_SYS_STATUS: every(c.status_rate_hz),
            M.MAVLINK_MSG_ID_SYSTEM_TIME: every(c.status_rate_hz),
            M.MAVLINK_MSG_ID_MISSION_CURRENT: every(c.status_rate_hz),
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: every(c.position_rate_hz),
            M.MAVLINK_MSG_ID_ATTITUDE: every(c.position_rate_hz),
            M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: every(c.nav_rate_hz),
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: every(c.nav_rate_hz),
            M.MAVLINK_MSG_ID_WHEEL_DISTANCE: every(c.wheel_rate_hz),
            M.MAVLINK_MSG_ID_HOME_POSITION: every(None),
            M.MAVLINK_MSG_ID_CURRENT_MODE: every(None),
        }

    def _set_interval(self, msg_id: int | None, interval_us: float) -> int:
        stream = self._streams.get(msg_id) if msg_id is not None else None
        if stream is None:
            return int(M.MAV_RESULT_UNSUPPORTED)
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT or not math.isfinite(interval_us) or interval_us < -1:
            return int(M.MAV_RESULT_DENIED)  # the heartbeat stays at 1 Hz: link-loss detection needs it
        if interval_us == -1:
            stream.interval_s = None
        elif interval_us == 0:
            stream.interval_s = stream.default_s
        else:
            stream.interval_s = interval_us / 1e6
            stream.next_s = self._now_s
        return int(M.MAV_RESULT_ACCEPTED)

    def _context(self, now_s: float) -> tm.Context:
        boot = self._boot_s if self._boot_s is not None else now_s
        return tm.Context(boot, now_s, self.origin, self.modes, self._version)

    def _one_shot(self, msg_id: int, status: VehicleStatus) -> Any:
        """Build message ``msg_id`` now (``None`` when there is nothing to send)."""
        ctx = self._context(self._now_s)
        mav = self.mav
        builders: dict[int, Callable[[], Any]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: lambda: tm.heartbeat(mav, status),
            M.MAVLINK_MSG_ID_SYS_STATUS: lambda: tm.sys_status(mav, status, self._counters["rx_bad"]),
            M.MAVLINK_MSG_ID_SYSTEM_TIME: lambda: tm.system_time(mav, ctx, self._wall()),
            M.MAVLINK_MSG_ID_MISSION_CURRENT: lambda: tm.mission_current(mav, status, len(self.waypoints)),
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: lambda: tm.local_position(mav, ctx, status),
            M.MAVLINK_MSG_ID_ATTITUDE: lambda: tm.attitude(mav, ctx, status),
            M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: lambda: tm.nav_controller(mav, status),
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: lambda: self._guided_target(ctx, status),
            M.MAVLINK_MSG_ID_WHEEL_DISTANCE: lambda: tm.wheel_distance(mav, ctx, status),
            M.MAVLINK_MSG_ID_HOME_POSITION: lambda: tm.home_position(mav, ctx),
            M.MAVLINK_MSG_ID_CURRENT_MODE: lambda: tm.current_mode(mav, status),
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda: tm.autopilot_version(mav, ctx),
        }
        build = builders.get(msg_id)
        return build() if build is not None else None

    def _guided_target(self, ctx: tm.Context, status: VehicleStatus) -> Any:
        echo = self._guided_echo
        if echo is None or status.mode != MODE_GUIDED:
            self._guided_echo = None
            return None
        return self.mav.position_target_local_ned_encode(
            tm.boot_ms(ctx), echo.coordinate_frame, echo.type_mask, echo.x, echo.y, echo.z,
            echo.vx, echo.vy, echo.vz, echo.afx, echo.afy, echo.afz, echo.yaw, echo.yaw_rate)

    def _request_message(self, msg_id: int | None, index: int,
                         status: VehicleStatus) -> tuple[int, list[Any]]:
        if msg_id == M.MAVLINK_MSG_ID_AVAILABLE_MODES:
            if index == 0:
                return M.MAV_RESULT_ACCEPTED, [tm.available_modes(self.mav, self.modes, i)
                                               for i in range(1, len(self.modes) + 1)]
            if 1 <= index <= len(self.modes):
                return M.MAV_RESULT_ACCEPTED, [tm.available_modes(self.mav, self.modes, index)]
            return M.MAV_RESULT_DENIED, []
        if msg_id == M.MAVLINK_MSG_ID_PARAM_VALUE or msg_id is None:
            return M.MAV_RESULT_UNSUPPORTED, []
        msg = self._one_shot(msg_id, status)
        return (M.MAV_RESULT_ACCEPTED, [msg]) if msg is not None else (M.MAV_RESULT_UNSUPPORTED, [])

    def _send_telemetry(self, now_s: float, status: VehicleStatus) -> None:
        # A change of armed state, mode or system state goes out at once (at
        # most every HEARTBEAT_EARLY_S), so ground stations show it without
        # waiting up to a second for the regular heartbeat.
        shown = (status.armed, status.mode, tm.system_state(status))
        beat = self._streams[M.MAVLINK_MSG_ID_HEARTBEAT]
        if (self._shown is not None and shown != self._shown
                and now_s >= beat.next_s - HEARTBEAT_PERIOD_S + HEARTBEAT_EARLY_S):
            beat.next_s = now_s
        for msg_id, stream in self._streams.items():
            if stream.interval_s is None or now_s < stream.next_s:
                continue
            stream.next_s += stream.interval_s
            if stream.next_s <= now_s:  # late (a stall) or first time: no burst to catch up
                stream.next_s = now_s + stream.interval_s
            msg = self._one_shot(msg_id, status)
            if msg is not None:
                self._send(msg)
                if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
                    self._shown = shown

    def _track_mission(self, status: VehicleStatus) -> None:
        count = len(self.waypoints)
        current = tm.mission_current(self.mav, status, count)
        if current.seq != self._last_mission_seq:
            self._last_mission_seq = current.seq
            self._send(current)
        reached = status.mission_reached_index
        if reached is None or reached < self._last_reached:
            self._last_reached = -1
        if reached is not None:
            for index in range(self._last_reached + 1, min(reached, count - 1) + 1):
                self._send(self.mav.mission_item_reached_encode(index + 1))
            self._last_reached = max(self._last_reached, reached)

    def _take_events(self, status: VehicleStatus) -> None:
        for event in status.events:
            self._say(event.text, event.severity)
