"""The onboard MAVLink endpoint, serviced from the firmware loop.

:class:`MavlinkEndpoint` makes the robot look like a MAVLink vehicle, an
ArduPilot-compatible rover, to MAVProxy, MAVSDK and QGroundControl (the
identity, the message set, frames and conventions: ``docs/mavlink.md``).
The loop calls :meth:`MavlinkEndpoint.service` once per cycle, between
cycles, with its time and its :class:`~link.mavlink.records.VehicleStatus`
(or a function that builds one, called only when the endpoint needs it);
the call never blocks (all sockets are non-blocking, the input taken per
call is bounded in messages and in bytes, telemetry is sent when due) and
never raises: bad input is counted in :attr:`MavlinkEndpoint.counters` and
dropped.

It returns the ground station's requests. Commands the loop decides on
(arm, mode, mission start, ...) carry a token; the loop answers each with
:meth:`MavlinkEndpoint.complete_command` when it knows the outcome (arming:
when the drives confirm). Until then the ground station gets COMMAND_ACK
IN_PROGRESS from the next service() call, and FAILED after
``command_timeout_s``. Parameter sets are validated and applied by the
loop's ``apply_params`` callback inside service(), so a change lands between
two cycles and PARAM_VALUE always reports the value in effect.

The endpoint is a dispatch of small handlers. A round (:meth:`service`) runs
fixed steps: take input (:class:`~link.mavlink.inbox.Inbox`, which hands each
message to the function the table :data:`~link.mavlink.dispatch.HANDLERS`
lists for its type), then the protocols' timers (mission upload, pending
commands, the paced parameter list), the telemetry streams, STATUSTEXT, and
one flush (:class:`~link.mavlink.outbox.Outbox`). The handlers live in one
room per concern (``link_handlers``, ``command_handlers``,
``mission_handlers``, ``param_handlers``, ``guided_handlers``,
``stream_handlers``) and share a :class:`~link.mavlink.vehicle.Vehicle`.
**Adding a message handler is one small function plus one entry in**
:data:`~link.mavlink.dispatch.HANDLERS` (how: :mod:`link.mavlink.dispatch`).

The endpoint runs inside every control cycle, so a cycle with nothing due
costs a few comparisons and no system call: input is polled at
``input_rate_hz`` (and in every round that has other work), streams fall
due together on aligned grids (:mod:`link.mavlink.streams`), the status is
built only when something is sent, the streamed messages are packed by
:class:`~link.mavlink.framing.Framer`, and what one round sends leaves in
one datagram.

Control: with signing off, only the ground station whose arm command armed
the robot may command it (arm, disarm, modes, missions, parameters, guided
setpoints) until the robot is disarmed or that station is not heard for
``gcs_timeout_s``; anyone may e-stop it. With signing on, every key holder
may. See ``docs/mavlink.md`` for the message set, frames and conventions.
"""

from __future__ import annotations

import collections
import functools
import math
import time
from collections.abc import Callable, Iterable, Sequence
from importlib import metadata
from pathlib import Path

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink import command_handlers, stream_handlers
from link.mavlink import streams as st
from link.mavlink.dispatch import ANSWERS, HANDLERS
from link.mavlink.gps_raw import GpsSource
from link.mavlink.inbox import COMPONENT_ID, Inbox
from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.mission import LocalOrigin
from link.mavlink.outbox import Outbox
from link.mavlink.param_protocol import ParamProtocol
from link.mavlink.param_table import ApplyFn, ParameterTable
from link.mavlink.records import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    CommandRequest,
    CommandResult,
    ExternalPose,
    GcsRequest,
    StatusEvent,
)
from link.mavlink.signing import install_signing, load_signing_key, signing_timestamp
from link.mavlink.statustext import StatusTexts
from link.mavlink.tlog import PacketTap, TlogWriter
from link.mavlink.transport import Transport, open_transport
from link.mavlink.vehicle import StatusSource, Vehicle

#: A step of a round: ``(work(now_s), whether there is any (None: always ask work))``.
_Step = tuple[Callable[[float], None], Callable[[], bool] | None]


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
    gcs_timeout_s
        A ground station in control is lost after this long without its
        heartbeat (the loop keeps it equal to ``failsafe.gcs_timeout_s``).
    tlog_tap
        Sees every packet the tlog records (:data:`~link.mavlink.tlog.PacketTap`:
        the run's recording); ``None``: nothing.
    poses
        Keep the external poses received (ODOMETRY, VISION_POSITION_ESTIMATE)
        for :meth:`take_poses` (a pose source drains them); false: counted and
        dropped.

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
                 transport: Transport | None = None,
                 gcs_timeout_s: float = 3.0, tlog_tap: PacketTap | None = None,
                 poses: bool = False) -> None:
        self.cfg = cfg
        self.params = params
        key = load_signing_key(cfg.signing_key_path) if cfg.signing_key_path is not None else None
        self._transport = transport if transport is not None else open_transport(cfg.url)
        self.mav = mavlink2.MAVLink(None, srcSystem=cfg.system_id, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if key is not None:
            install_signing(self.mav, key, initial_timestamp=signing_timestamp(wall_clock()))
        self._counters: dict[str, int] = collections.defaultdict(int)
        tlog = TlogWriter(tlog_path, tap=tlog_tap) if tlog_path is not None else None
        self._out = Outbox(self.mav, self._transport, counters=self._counters, tlog=tlog, wall_clock=wall_clock)
        self._texts = StatusTexts(cfg.statustext_rate_hz, cfg.statustext_burst)
        self._params = ParamProtocol(self.mav, self._out.send, self._texts, params, apply_params,
                                     rate_hz=cfg.param_rate_hz, counters=self._counters)
        self._v = v = Vehicle(cfg, self._out, self._params, modes=modes, version=_version(),
                              gcs_timeout_s=gcs_timeout_s, handlers=HANDLERS, answers=ANSWERS,
                              counters=self._counters, texts=self._texts, poses=poses)
        self._inbox = Inbox(cfg, self.mav, self._transport, v.handle, counters=self._counters, tlog=tlog,
                            wall_clock=wall_clock)
        self._next_work_s = -math.inf  # the next call that has anything to do (see service)
        self._next_other_s = -math.inf  # ... anything besides polling the input
        texts, mission, pending = self._texts, v.mission, v.pending
        #: Each round's steps, in order, with the test that says whether there is work (None: always).
        self._steps: tuple[_Step, ...] = (
            (self._inbox.receive, None),
            (mission.poll, lambda: mission.uploading),
            (functools.partial(command_handlers.poll_pending, v), lambda: len(pending) > 0),
            (self._params.send_due, None),
            (functools.partial(stream_handlers.send_due, v), None),
            (functools.partial(texts.drain, send=self._out.send_text), lambda: texts.pending),
            (self._out.flush, None))

    # --- what the loop and the reports read ---------------------------------

    @property
    def modes(self) -> tuple[int, ...]:
        """The ArduRover modes the loop implements."""
        return self._v.modes

    @property
    def origin(self) -> LocalOrigin:
        """The local frame's geodetic origin (HOME_POSITION)."""
        return self._v.origin

    @property
    def signing_enabled(self) -> bool:
        """Signing is on (a key was loaded)."""
        return self._v.signing_enabled

    @property
    def waypoints(self) -> tuple[tuple[float, float], ...]:
        """The stored mission's waypoints (items 1..n), ``(x1_m, x2_m)``."""
        return self._v.mission.waypoints

    @property
    def transport(self) -> Transport:
        """The byte transport (its port helps tests)."""
        return self._transport

    @property
    def pending_commands(self) -> int:
        """Requests handed to the loop and not answered yet."""
        return len(self._v.pending)

    @property
    def gcs_timeout_s(self) -> float:
        """A ground station in control not heard for longer is lost (``failsafe.gcs_timeout_s``)."""
        return self._v.control.timeout_s

    @gcs_timeout_s.setter
    def gcs_timeout_s(self, value: float) -> None:
        self._v.control.timeout_s = value

    @property
    def in_control(self) -> tuple[int, int] | None:
        """``(system id, component id)`` of the ground station in control, ``None`` for none."""
        return self._v.control.holder

    def set_gps(self, source: GpsSource) -> None:
        """Report the robot's GPS as GPS_RAW_INT: ``source()`` returns its newest report (``None``: none)."""
        self._v.gps = source

    @property
    def gcs_last_seen_s(self) -> float | None:
        """When a ground station's HEARTBEAT was last received (loop time), ``None`` before the first."""
        return self._v.gcs_last_seen_s

    @property
    def counters(self) -> dict[str, int]:
        """Counts for the report: traffic, refusals, bad input, signing."""
        out = dict(self._counters)
        if self._out.tx_frames:
            out["tx_packets"] = out.get("tx_packets", 0) + self._out.tx_frames
        out.update(self._v.mission.counters)
        texts = self._texts
        out["rx_backlog"] = self._inbox.backlog
        out.update(tx_dropped=self._transport.dropped, statustext_sent=texts.sent,
                   statustext_dropped=texts.dropped, statustext_repeats=texts.repeats)
        sig = self.mav.signing
        out.update(signed_good=sig.goodsig_count, signed_bad=sig.badsig_count,
                   unsigned_accepted=sig.unsigned_count, signing_rejected=sig.reject_count)
        return out

    # --- each cycle -----------------------------------------------------------

    def service(self, now_s: float, status: StatusSource) -> list[GcsRequest]:
        """Do one bounded round of link work; return the new requests.

        Parameters
        ----------
        now_s
            Loop time (simulated or monotonic), seconds, non-decreasing.
        status
            This cycle's vehicle status, or a function returning it (called
            at most once, and only when something needs it: telemetry due,
            a message that reads the pose or the mode, every
            :data:`~link.mavlink.vehicle.STATUS_POLL_S` at least).
        """
        v = self._v
        v.now_s = now_s
        v.source = status
        v.cached = None
        v.calls += 1
        if callable(status) and self._idle(now_s):
            return []
        requests: list[GcsRequest] = []
        v.requests = requests
        if v.boot_s is None:
            v.boot_s = now_s
        if not callable(status):  # a status given: it is read (and its events taken) every call
            v.status()
        for step, wanted in self._steps:
            if wanted is None or wanted():  # cheap tests first
                try:
                    step(now_s)
                except Exception:  # never let the link break the loop: count and carry on
                    self._counters["internal_errors"] += 1
        self._plan_next_round(now_s)
        return requests

    def _idle(self, now_s: float) -> bool:
        """Nothing to do this call: nothing due, or only the input poll and nothing came (no round)."""
        if now_s < self._next_work_s:
            return True  # nothing due: most cycles end here, without a system call
        transport = self._transport
        if now_s < self._next_other_s and not transport.reset_parser and not self.mav.buf \
                and not transport.readable():
            inbox = self._inbox
            inbox.advance_grid(now_s)  # only the input poll was due, and nothing came
            self._next_work_s = min(inbox.next_rx_s, self._next_other_s)
            return True
        return False

    def _plan_next_round(self, now_s: float) -> None:
        """When the next round has work: input due, telemetry due, the status to look at; or now."""
        v = self._v
        if len(v.pending) or v.mission.uploading or self._params.sending or self._inbox.busy:
            self._next_work_s = self._next_other_s = -math.inf
        else:  # (STATUSTEXT waiting for its token bucket: when a token is back, not every call)
            self._next_other_s = min(v.streams.next_due_s - st.DUE_EPSILON_S, v.next_poll_s,
                                     self._texts.next_send_s(now_s))
            self._next_work_s = min(self._inbox.next_rx_s, self._next_other_s)

    def take_poses(self) -> list[ExternalPose]:
        """The external poses received since the last call (oldest first); none when not kept."""
        inbox = self._v.pose_inbox
        return inbox.take() if inbox is not None else []

    def status_changed(self) -> None:
        """The armed state, mode or system state changed: look at the status in the next call."""
        self._v.next_poll_s = self._next_work_s = self._next_other_s = -math.inf

    def announce(self, events: Iterable[StatusEvent]) -> None:
        """Queue ``events`` as STATUSTEXT (rate-limited, repeats merged), sent from the next call on."""
        for event in events:
            self._texts.say(event.text, event.severity)
        send_s = self._texts.next_send_s(self._v.now_s)
        self._next_work_s, self._next_other_s = min(self._next_work_s, send_s), min(self._next_other_s, send_s)

    def complete_command(self, request: CommandRequest, result: CommandResult,
                         reason: str | None = None) -> bool:
        """Answer a command request returned by service().

        Sends COMMAND_ACK with ``result`` to whoever asked (and a STATUSTEXT
        with ``reason`` when it was not accepted). Returns ``False`` when the
        request is unknown or was already answered or timed out.
        """
        known = command_handlers.complete(self._v, request, result, reason)
        if known and result != CommandResult.ACCEPTED:
            self.announce(())
        return known

    def close(self) -> None:
        """Close the transport and the tlog."""
        self._out.close()

    def __enter__(self) -> MavlinkEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
