"""What every message handler shares: the vehicle side of the link, one round at a time.

A handler (:data:`Handler`, listed in :mod:`link.mavlink.dispatch`) is a
function ``(v, msg, now_s)``: ``v`` is the :class:`Vehicle`, which holds
the protocols' state (parameters, mission, pending commands, streams), the
ways out (:attr:`Vehicle.out`, :attr:`Vehicle.texts`), the counters, the
rule of who may command (:meth:`Vehicle.may_command`) and this round's
status (:meth:`Vehicle.status`, built once per round when first needed).
Requests for the loop are appended to :attr:`Vehicle.requests`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from link.mavlink import streams as st
from link.mavlink import telemetry as tm
from link.mavlink.commands import PendingCommands
from link.mavlink.control import ControlGate, Station
from link.mavlink.gps_raw import GpsRaw, GpsSource
from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.mission import LocalOrigin, MissionProtocol
from link.mavlink.mission_handlers import MissionProgress, track_mission
from link.mavlink.outbox import Outbox
from link.mavlink.param_protocol import ParamProtocol
from link.mavlink.pose_handlers import PoseInbox
from link.mavlink.records import GcsRequest, Severity, VehicleStatus
from link.mavlink.statustext import StatusTexts

HEARTBEAT_EARLY_S = 0.1  # a mode or arming change is announced at once, at most this often
#: The status is looked at at least this often even when nothing is streamed (and
#: at once after :meth:`~link.mavlink.endpoint.MavlinkEndpoint.status_changed`): a
#: mode change is announced, a mission's progress reported, control released.
STATUS_POLL_S = 0.25

StatusSource = VehicleStatus | Callable[[], VehicleStatus]
#: A message handler: ``(vehicle, received message, now_s)``; what it raises is counted, never passed on.
Handler = Callable[["Vehicle", Any, float], None]
#: A command's answer: MAV_RESULT and the messages to send after the COMMAND_ACK.
Reply = tuple[int, list[tm.Frame]]
#: A command the endpoint answers itself: ``(vehicle, (p1..p7)) -> Reply``.
Answer = Callable[["Vehicle", tuple[float, ...]], Reply]


def _no_gps() -> GpsRaw | None:
    return None


class Vehicle:
    """The parts of the endpoint the handlers use, and the round's status.

    Parameters
    ----------
    cfg
        The endpoint's configuration.
    out
        Where packets go.
    params
        The parameter protocol.
    modes
        ArduRover mode numbers the loop implements.
    version
        ``(major, minor, patch)`` for AUTOPILOT_VERSION.
    gcs_timeout_s
        A ground station in control is lost after this long unheard.
    handlers, answers
        The dispatch tables (:mod:`link.mavlink.dispatch`).
    counters
        The endpoint's counters, shared with the inbox and the outbox.
    texts
        The STATUSTEXT queue (shared with the parameter protocol).
    poses
        Keep the external poses received (ODOMETRY, VISION_POSITION_ESTIMATE)
        for a pose source to drain (:attr:`pose_inbox`); false: they are
        counted (``pose_unused``) and dropped.
    """

    def __init__(self, cfg: MavlinkConfig, out: Outbox, params: ParamProtocol, *, modes: Sequence[int],
                 version: tuple[int, int, int], gcs_timeout_s: float, handlers: Mapping[str, Handler],
                 answers: Mapping[int, Answer], counters: dict[str, int], texts: StatusTexts,
                 poses: bool = False) -> None:
        self.cfg: MavlinkConfig = cfg
        self.mav: Any = out.mav
        self.out: Outbox = out
        self.send: Callable[[Any], None] = out.send
        self.send_frame: Callable[[tm.Frame], None] = out.send_frame
        self.counters: dict[str, int] = counters
        self.texts: StatusTexts = texts
        self.modes: tuple[int, ...] = tuple(modes)
        self.handlers: Mapping[str, Handler] = handlers
        self.answers: Mapping[int, Answer] = answers
        self.origin: LocalOrigin = LocalOrigin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
        self.telemetry: tm.Telemetry = tm.Telemetry(self.origin, self.modes, version)
        self.streams: st.StreamTable = st.StreamTable(cfg)
        self.params: ParamProtocol = params
        self.mission: MissionProtocol = MissionProtocol(
            self.mav, self.send, texts.say, self.origin, max_items=cfg.mission_max_items,
            max_range_m=cfg.mission_max_range_m, item_timeout_s=cfg.mission_item_timeout_s,
            retries=cfg.mission_retries)
        self.progress: MissionProgress = MissionProgress()
        self.pending: PendingCommands = PendingCommands(cfg.command_timeout_s)
        self.tokens: Iterator[int] = itertools.count(1)
        self.control: ControlGate = ControlGate(gcs_timeout_s, say_refused=self._say_refused, say_lost=self._say_lost)
        #: This round's requests for the loop (a new list each round with work).
        self.requests: list[GcsRequest] = []
        #: The external poses received, until the runtime's pose source takes them (``None``: not wanted).
        self.pose_inbox: PoseInbox | None = PoseInbox(cfg, counters) if poses else None
        #: The guided setpoint in effect, echoed as POSITION_TARGET_LOCAL_NED.
        self.guided_echo: Any = None
        #: ``(armed, mode, MAV_STATE)`` of the last HEARTBEAT sent.
        self.shown: tuple[bool, int, int] | None = None
        #: When a ground station's HEARTBEAT was last received (loop time).
        self.gcs_last_seen_s: float | None = None
        #: The newest GPS report for GPS_RAW_INT (the runtime's; none by default: nothing sent).
        self.gps: GpsSource = _no_gps
        # the round: set by the endpoint at every service() call
        self.now_s: float = 0.0
        self.boot_s: float | None = None
        self.calls: int = 0
        self.source: StatusSource = VehicleStatus()
        self.cached: VehicleStatus | None = None
        self.next_poll_s: float = -1.0

    @property
    def signing_enabled(self) -> bool:
        """Signing is on (a key was loaded): every key holder may command."""
        return self.mav.signing.secret_key is not None

    @property
    def waypoint_count(self) -> int:
        """Waypoints of the stored mission."""
        return len(self.mission.waypoints)

    def status(self) -> VehicleStatus:
        """This round's status, built (once) when first needed."""
        status = self.cached
        if status is None:
            source = self.source
            status = self.cached = source() if callable(source) else source
            self.next_poll_s = self.now_s + STATUS_POLL_S
            self._look_at(status)
        return status

    def _look_at(self, status: VehicleStatus) -> None:
        """What every status seen brings: events, a changed mode, mission progress, control released."""
        for event in status.events:
            self.texts.say(event.text, event.severity)
        shown = (status.armed, status.mode, tm.system_state(status))
        if self.shown is not None and shown != self.shown:
            self.streams.send_heartbeat_now(self.now_s, HEARTBEAT_EARLY_S)
        track_mission(self, status)
        holder = self.control.holder
        if holder is not None and not status.armed:
            self.control.disarmed(self.pending.arming_by(holder))

    def boot_ms(self) -> int:
        """``time_boot_ms`` now."""
        return self.telemetry.boot_ms(self.boot_s if self.boot_s is not None else self.now_s, self.now_s)

    def may_command(self, src: Station, now_s: float) -> bool:
        """Whether ``src`` may change the robot now (:class:`~link.mavlink.control.ControlGate`)."""
        return self.signing_enabled or self.control.may_command(src, now_s)

    def handle(self, kind: str, msg: Any, now_s: float) -> None:
        """Run the handler of message type ``kind``; count what has none, or fails."""
        handler = self.handlers.get(kind)
        if handler is None:
            self.counters["rx_ignored"] += 1
            return
        try:
            handler(self, msg, now_s)
        except Exception:
            self.counters["handler_errors"] += 1

    def _say_refused(self, src: Station, holder: Station, now_s: float) -> None:
        self.counters["commands_not_in_control"] += 1
        self.texts.say_once(f"control:{src}", f"GCS {src[0]}/{src[1]} refused: {holder[0]}/{holder[1]} "
                                              "in control", now_s)

    def _say_lost(self, holder: Station) -> None:
        self.texts.say(f"GCS {holder[0]}/{holder[1]} lost: control released", Severity.WARNING)
