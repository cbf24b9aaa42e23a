"""What one cycle, one CAN frame, one MAVLink packet become in a recording: the writer thread's side.

:class:`CycleMessages` turns what the recorder queued (a cycle's status
record and the run's own figures of it, a frame, a packet) into the
messages of :data:`~link.runtime.recording.channels.CHANNELS`, each
``(channel, time ns, JSON bytes)``, and keeps what spans cycles: the
reference path last sent, the driven path's open segments
(:class:`Trail`), the supervisor's state. It runs off the cycle, in the
recorder's thread, and never sees a wall clock: its output depends on its
input only, so a lockstep run's recording is the same bytes every time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from firmware_model.reference import Reference
from firmware_model.status import StatusRecord
from firmware_model.supervisor_io import Event, State
from link.runtime.recording import encode as enc
from link.runtime.recording.channels import (
    BY_TOPIC,
    MAP_FRAME,
    ODOM_FRAME,
    PLANE_FRAME,
    ROBOT_FRAME,
    TRUE_FRAME,
    ChannelSpec,
)
from link.runtime.trace import TruthColumns

Message = tuple[ChannelSpec, int, bytes]
"""One message: its channel, its time (ns on the run's clock), its JSON."""

#: Seconds of run time per segment of the driven path (each a scene entity of its own).
SEGMENT_S = 1.0
#: With a live view: seconds of run time between two sendings of the reference path (so that a viewer
#: connecting late has it; a file's reader finds the one sent last, Foxglove's seeking does).
REFERENCE_EVERY_S = 5.0
#: At most this many points of the reference path in one line.
REFERENCE_MAX_POINTS = 2000
_LINE_M = 0.02

_TF, _EST, _TRUE, _ODOM, _REF = (BY_TOPIC[t] for t in ("/tf", "/pose/estimate", "/pose/true", "/pose/odometry",
                                                        "/pose/reference"))
_WHEELS, _ERRORS, _STATUS = BY_TOPIC["/wheels"], BY_TOPIC["/errors"], BY_TOPIC["/status"]
_REF_PATH, _DRIVEN, _SUPERVISOR = BY_TOPIC["/path/reference"], BY_TOPIC["/path/driven"], BY_TOPIC["/supervisor"]
_CAN, _MAVLINK = BY_TOPIC["/can"], BY_TOPIC["/mavlink"]

_GREY, _GREEN, _ORANGE = enc.color(0.6, 0.6, 0.6), enc.color(0.1, 0.7, 0.2), enc.color(1.0, 0.55, 0.0)
_NAN = math.nan


class CycleItem(NamedTuple):
    """One cycle as the recorder queued it (the cycle's own objects, frozen, and the run's figures of it).

    ``errors_est`` are the firmware's own position and cross-track errors
    (the trace's ``position_error_est_m``, ``cross_track_error_est_m``).
    """

    status: StatusRecord
    events: tuple[Event, ...]
    t_run_s: float
    reported_radps: tuple[float, float]
    errors_est: tuple[float, float]
    truth: TruthColumns | None
    reference: Reference


def _finite(*values: float) -> bool:
    return all(v - v == 0.0 for v in values)


def _status_value(value: Any) -> str:
    if isinstance(value, bool):
        return enc.flag(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, State):
        return enc.text(value.value)
    if isinstance(value, str):
        return enc.text(value)
    return enc.num(value)


_STATUS_FIELDS = StatusRecord.__slots__


class Trail:
    """A driven path as scene lines: one entity per :data:`SEGMENT_S` of run time, each joined to the last."""

    __slots__ = ("_color", "_points", "_prefix", "_segments", "_start_s")

    def __init__(self, prefix: str, rgba: str) -> None:
        self._prefix = prefix
        self._color = rgba
        self._points: list[tuple[float, float]] = []
        self._segments = 0
        self._start_s = _NAN

    def add(self, t_run_s: float, st: str, x1: float, x2: float) -> str | None:
        """One point; the closed segment's entity when this point ends one, else ``None``."""
        points = self._points
        if not points:
            self._start_s = t_run_s
        points.append((x1, x2))
        if t_run_s - self._start_s < SEGMENT_S or len(points) < 2:
            return None
        return self._close(st, t_run_s)

    def flush(self, st: str) -> str | None:
        """The open segment's entity (the run ended), if it has a line to draw."""
        return self._close(st, _NAN) if len(self._points) >= 2 else None

    def _close(self, st: str, t_run_s: float) -> str:
        entity = enc.line_entity(st, PLANE_FRAME, f"{self._prefix}/{self._segments:06d}", self._points,
                                 self._color, _LINE_M)
        self._segments += 1
        self._points = [self._points[-1]]
        self._start_s = t_run_s
        return entity


def _reference_points(reference: Reference) -> list[tuple[float, float]]:
    step = max(1, -(-len(reference.x1d) // REFERENCE_MAX_POINTS))
    xs, ys = reference.x1d, reference.x2d
    points = [(xs[i], ys[i]) for i in range(0, len(xs), step)]
    if (len(xs) - 1) % step:
        points.append((xs[-1], ys[-1]))
    return points


def _event_line(ev: Event) -> tuple[int, str]:
    """A supervisor event as a log line and its level."""
    triggers = f" [{', '.join(ev.triggers)}]" if ev.triggers else ""
    if ev.from_state is ev.to_state:
        return enc.WARNING, f"{ev.to_state.value}: {ev.reason}{triggers}"
    level = (enc.ERROR if ev.to_state is State.ESTOP
             else enc.WARNING if ev.to_state is State.FAILSAFE or ev.triggers else enc.INFO)
    return level, f"{ev.from_state.value} -> {ev.to_state.value}: {ev.reason}{triggers}"


class CycleMessages:
    """The recorder's encoder (see the module docstring).

    Parameters
    ----------
    offset_s
        Added to the loop's times (``status.t_s``, events) to put them on the
        recording's clock: 0 in simulated time; Unix time minus the monotonic
        clock in wall time. Frames and packets come stamped on that clock
        already (``can.log``'s and ``telemetry.tlog``'s stamps).
    own_system_id
        The robot's MAVLink system id: a packet from another is received.
    reference_every_s
        Send the reference path again this often (run time; a live view's
        viewers may connect late); ``None``: at the start and when a
        mission replaces it only.
    """

    def __init__(self, *, offset_s: float = 0.0, own_system_id: int = 1,
                 reference_every_s: float | None = None) -> None:
        self.offset_s = offset_s
        self._own_system = own_system_id
        self._reference_every_s = math.inf if reference_every_s is None else reference_every_s
        self._reference: Reference | None = None
        self._reference_sent_s = -math.inf
        self._true = Trail("true", _GREEN)
        self._estimate = Trail("estimate", _ORANGE)
        self._started = False
        self._last_st = enc.stamp(0)
        self._last_ns = 0
        self._mav: Any = None  # pymavlink's decoder, made at the first packet (a run without MAVLink needs none)

    # -- a cycle -----------------------------------------------------------------------------------------------

    def cycle(self, item: CycleItem) -> list[Message]:
        """The messages of one cycle, in the order they are written."""
        st = item.status
        t = enc.time_ns(st.t_s + self.offset_s)
        s = enc.stamp(t)
        self._last_st, self._last_ns = s, t
        truth = item.truth
        if truth is not None and not _finite(truth.x1_m, truth.x2_m, truth.theta_rad):
            truth = None
        fused = _finite(st.position_sigma_m) and _finite(st.x1_odom_m, st.x2_odom_m, st.theta_odom_rad)
        out: list[Message] = [(_TF, t, self._transforms(s, st, truth, fused))]
        if _finite(st.x1_est_m, st.x2_est_m, st.theta_est_rad):
            out.append((_EST, t, enc.pose_in_frame(s, PLANE_FRAME, st.x1_est_m, st.x2_est_m, st.theta_est_rad)))
        if truth is not None:
            out.append((_TRUE, t, enc.pose_in_frame(s, PLANE_FRAME, truth.x1_m, truth.x2_m, truth.theta_rad)))
        if fused:
            out.append((_ODOM, t, enc.pose_in_frame(s, PLANE_FRAME, st.x1_odom_m, st.x2_odom_m, st.theta_odom_rad)))
        if st.ref_k >= 0 and _finite(st.x1d_m, st.x2d_m, st.thetad_rad):
            out.append((_REF, t, enc.pose_in_frame(s, PLANE_FRAME, st.x1d_m, st.x2d_m, st.thetad_rad)))
        out.append((_WHEELS, t, self._wheels(s, st, item)))
        out.append((_ERRORS, t, self._errors(s, st, item, truth)))
        out.append((_STATUS, t, enc.record(s, [*((n, _status_value(getattr(st, n))) for n in _STATUS_FIELDS),
                                               ("t_run_s", enc.num(item.t_run_s))])))
        self._paths(out, s, t, item, truth)
        self._supervisor(out, s, t, st, item.events)
        return out

    @staticmethod
    def _transforms(s: str, st: StatusRecord, truth: TruthColumns | None, fused: bool) -> bytes:
        tfs = [enc.static_transform(s, MAP_FRAME, PLANE_FRAME)]
        if _finite(st.x1_est_m, st.x2_est_m, st.theta_est_rad):
            tfs.append(enc.transform(s, PLANE_FRAME, ROBOT_FRAME, st.x1_est_m, st.x2_est_m, st.theta_est_rad))
        if truth is not None:
            tfs.append(enc.transform(s, PLANE_FRAME, TRUE_FRAME, truth.x1_m, truth.x2_m, truth.theta_rad))
        if fused:
            tfs.append(enc.transform(s, PLANE_FRAME, ODOM_FRAME, st.x1_odom_m, st.x2_odom_m, st.theta_odom_rad))
        return enc.frame_transforms(tfs)

    @staticmethod
    def _wheels(s: str, st: StatusRecord, item: CycleItem) -> bytes:
        truth = item.truth
        true_l, true_r = ((truth.wheel_left_actual_radps, truth.wheel_right_actual_radps) if truth is not None
                          else (_NAN, _NAN))
        num = enc.num
        return enc.record(s, (("cmd_left_radps", num(st.wheel_left_cmd_radps)),
                              ("cmd_right_radps", num(st.wheel_right_cmd_radps)),
                              ("reported_left_radps", num(item.reported_radps[0])),
                              ("reported_right_radps", num(item.reported_radps[1])),
                              ("true_left_radps", num(true_l)), ("true_right_radps", num(true_r)),
                              ("demanded_peak_radps", num(st.demanded_peak_radps)),
                              ("saturated", enc.flag(st.saturated))))

    @staticmethod
    def _errors(s: str, st: StatusRecord, item: CycleItem, truth: TruthColumns | None) -> bytes:
        """The paper's errors and the distances to the path, as the trace has them (the same floats)."""
        pe_est, ct_est = item.errors_est
        heading = st.theta_est_rad - st.thetad_rad if st.ref_k >= 0 else _NAN
        pe, ct = (truth.position_error_m, truth.cross_track_error_m) if truth is not None else (pe_est, ct_est)
        num = enc.num
        return enc.record(s, (("e1_full", num(st.e1_full)), ("e2_full", num(st.e2_full)),
                              ("e1_comp", num(st.e1_comp)), ("position_error_m", num(pe)),
                              ("cross_track_error_m", num(ct)), ("position_error_est_m", num(pe_est)),
                              ("cross_track_error_est_m", num(ct_est)), ("heading_error_rad", num(heading)),
                              ("true", enc.flag(truth is not None))))

    def _paths(self, out: list[Message], s: str, t: int, item: CycleItem, truth: TruthColumns | None) -> None:
        """The reference path when new (or due again); a segment of the driven paths when one closes."""
        ref, t_run = item.reference, item.t_run_s
        if ref is not self._reference or t_run - self._reference_sent_s >= self._reference_every_s:
            self._reference, self._reference_sent_s = ref, t_run
            line = enc.line_entity(s, PLANE_FRAME, "reference", _reference_points(ref), _GREY, _LINE_M)
            out.append((_REF_PATH, t, enc.scene_update((line,))))
        st = item.status
        closed = []
        if truth is not None:
            closed.append(self._true.add(t_run, s, truth.x1_m, truth.x2_m))
        if _finite(st.x1_est_m, st.x2_est_m):
            closed.append(self._estimate.add(t_run, s, st.x1_est_m, st.x2_est_m))
        entities = [e for e in closed if e is not None]
        if entities:
            out.append((_DRIVEN, t, enc.scene_update(entities)))

    def _supervisor(self, out: list[Message], s: str, t: int, st: StatusRecord, events: Sequence[Event]) -> None:
        if not self._started:
            self._started = True
            out.append((_SUPERVISOR, t, enc.log(s, enc.INFO, "supervisor",
                                                f"{st.state.value} at the start (law {st.law})")))
        for ev in events:
            level, line = _event_line(ev)
            te = enc.time_ns(ev.time_s + self.offset_s)
            out.append((_SUPERVISOR, te, enc.log(enc.stamp(te), level, "supervisor", line)))

    def finish(self) -> list[Message]:
        """The driven paths' open segments, at the last cycle's time (the run ended)."""
        s, t = self._last_st, self._last_ns
        entities = [e for e in (self._true.flush(s), self._estimate.flush(s)) if e is not None]
        return [(_DRIVEN, t, enc.scene_update(entities))] if entities else []

    # -- frames and packets ---------------------------------------------------------------------------------------

    @staticmethod
    def can_frame(t_s: float, arbitration_id: int, extended: bool, remote: bool, error: bool, dlc: int,
                  data: bytes, rx: bool) -> Message:
        """One CAN frame (``t_s`` on the recording's clock: ``can.log``'s stamp)."""
        t = enc.time_ns(t_s)
        return _CAN, t, enc.can_frame(enc.stamp(t), arbitration_id, extended, remote, error, dlc, data, rx)

    def mavlink_packet(self, t_s: float, packet: bytes) -> Message:
        """One MAVLink packet (``t_s``: ``telemetry.tlog``'s stamp), decoded where pymavlink can."""
        t = enc.time_ns(t_s)
        fields: dict[str, Any] = {}
        msgid, name, sysid, compid, seq = -1, "UNKNOWN", 0, 0, 0
        if self._mav is None:
            from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

            self._mav = mavlink2.MAVLink(None)
            self._mav.robust_parsing = True
        try:
            msg = self._mav.decode(bytearray(packet))
        except Exception:  # noqa: BLE001 - a packet pymavlink cannot decode is recorded raw
            msg = None
        if msg is not None:
            header = msg.get_header()
            msgid, name = msg.get_msgId(), msg.get_type()
            sysid, compid, seq = header.srcSystem, header.srcComponent, header.seq
            fields = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"}
        rx = sysid != self._own_system
        return _MAVLINK, t, enc.mavlink_message(enc.stamp(t), rx=rx, msgid=msgid, name=name, sysid=sysid,
                                                compid=compid, seq=seq, fields=fields, packet=packet)
