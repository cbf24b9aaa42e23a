"""The seam between the MAVLink endpoint (``link.mavlink``) and the firmware loop.

Once per cycle, in the loop's "take newest inputs" phase, :meth:`GcsBridge.
before_step` services the endpoint (non-blocking) and turns the ground
station's requests into the loop's inputs: operator requests (arm, disarm,
mode, e-stop), the newest guided setpoint, a new mission (a reference
through the uploaded waypoints, :mod:`link.runtime.gcs_mission`), the
current mission item, and parameter changes (applied here, between two
cycles, and logged). Each request type has its handler (:data:`_ON_REQUEST`).
After the step, :meth:`GcsBridge.after_step` answers the commands whose
outcome is now known (arming is accepted only once both drives confirmed
closed loop), hands the cycle's events to the endpoint, and keeps the
cycle's outputs: the :class:`~link.mavlink.records.VehicleStatus` is built
from them only when the endpoint has something to send
(:meth:`GcsBridge.vehicle_status`, :mod:`link.runtime.gcs_status`), so a
cycle with no telemetry due costs the loop almost nothing.

The bench times the bridge through its ``on_cost`` hook (``difftrack bench
mavlink``); deployed, the hook is ``None`` and nothing is timed.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.feedback import DriveFeedback
from firmware_model.guided import GuidedCommand
from firmware_model.loop import FirmwareLoop, LoopOutputs
from firmware_model.supervisor_io import (
    ARMED_STATES,
    NO_REQUESTS,
    Mode,
    OperatorRequests,
    State,
)
from link.mavlink import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    ArmDisarm,
    CommandRequest,
    CommandResult,
    Estop,
    EstopReset,
    GuidedSetpoint,
    MavlinkEndpoint,
    MissionSetCurrent,
    MissionStart,
    MissionUploaded,
    ParameterTable,
    SectionStore,
    SetMode,
    Severity,
    StatusEvent,
    VehicleStatus,
)
from link.mavlink.tlog import PacketTap
from link.mavlink.transport import Transport
from link.runtime.gcs_mission import GcsMission
from link.runtime.gcs_notices import NoticeHook, answer_words, request_words
from link.runtime.gcs_params import ParameterSwitch
from link.runtime.gcs_status import CycleAnnouncer, StatusBuilder
from link.runtime.offcycle import OffCycle
from link.runtime.runtime_config import RuntimeConfig

#: Parameter changes kept in :attr:`GcsBridge.parameter_log` (the oldest go first; counted).
PARAMETER_LOG_MAX = 1000

_MODES = {MODE_HOLD: Mode.HOLD, MODE_AUTO: Mode.AUTO, MODE_GUIDED: Mode.GUIDED}
#: A command whose answer waits for the loop (arming, mode changes).
_Awaited = ArmDisarm | SetMode | MissionStart
#: The bench's timing hook: the seconds one cycle's ``before_step`` and ``after_step`` took together.
CostHook = Callable[[float], None]
_S_PER_NS = 1e-9


@dataclass(slots=True)
class _Wanted:
    """This cycle's operator requests, as the ground station's requests add up."""

    arm: bool = False
    disarm: bool = False
    estop: bool = False
    estop_reset: bool = False
    mode: Mode | None = None

    def requests(self) -> OperatorRequests:
        """The loop's input (the shared :data:`NO_REQUESTS` when nothing is asked)."""
        if not (self.arm or self.disarm or self.estop or self.estop_reset or self.mode is not None):
            return NO_REQUESTS
        return OperatorRequests(arm=self.arm, disarm=self.disarm, mode=self.mode, estop=self.estop,
                                estop_reset=self.estop_reset)


@dataclass(frozen=True, slots=True)
class ParameterChange:
    """One parameter change a ground station made, as it was applied.

    Attributes
    ----------
    time_s
        When it took effect: loop time since the bridge's first cycle (the
        run's first cycle), as the report's ``events`` count time.
    name
        The MAVLink parameter name (``CTL_EPS``).
    key
        The configuration key it changed (``controller.switch_epsilon``).
    old, new
        The configuration value before and after (``None``: disabled).
    """

    time_s: float
    name: str
    key: str
    old: Any
    new: Any

    def as_dict(self) -> dict[str, Any]:
        """The record as the report lists it under ``mavlink.parameter_log``."""
        return {"time_s": self.time_s, "name": self.name, "key": self.key, "old": self.old, "new": self.new}


class GcsBridge:
    """Feeds ground-station requests to a :class:`FirmwareLoop` and reports back.

    Parameters
    ----------
    endpoint
        The open MAVLink endpoint.
    store
        The configuration sections the endpoint's parameter sets change
        (``SectionStore.apply`` is the endpoint's ``apply_params``); its
        :attr:`~link.mavlink.SectionStore.sections` are the configuration as
        it is now.
    loop
        The firmware loop; its reference is replaced by uploaded missions.
    outputs
        Files the endpoint writes into the run directory (``telemetry.tlog``).
    background_planning
        Missions are planned in a thread (wall clock) or at once (lockstep,
        where planning at once keeps a run repeatable).
    on_cost
        The bench's hook: called after every :meth:`after_step` with the
        seconds (``time.perf_counter_ns``) that cycle's :meth:`before_step`
        and :meth:`after_step` took together. ``None`` (deployed): nothing
        is timed.
    on_notice
        Told each request taken and each command answered, in words
        (:mod:`link.runtime.gcs_notices`), with the run time: the robot's
        console (the runner sets it when it is ``None``).
    """

    def __init__(self, endpoint: MavlinkEndpoint, store: SectionStore, loop: FirmwareLoop, *,
                 outputs: tuple[str, ...] = (), background_planning: bool = True,
                 on_cost: CostHook | None = None, on_notice: NoticeHook | None = None) -> None:
        self.outputs = outputs
        self.on_notice = on_notice
        self._now_s = 0.0
        self._guided_said = False
        self.endpoint = endpoint
        self.store = store
        self.loop = loop
        #: The worker beside the loop for missions and parameter changes (in lockstep: none, at once).
        self.offcycle = OffCycle(background=background_planning)
        #: Missions are planned off the cycle and installed between cycles.
        self.mission = GcsMission(loop, self._announce_mission, background_planning=background_planning,
                                  offcycle=self.offcycle)
        #: Parameter changes: the loop's new parts built off the cycle, switched in between cycles.
        self.parameters = ParameterSwitch(loop, self.offcycle)
        self._changes: list[tuple[int, list[tuple[str, Any, Any]]]] = []
        self._status_builder = StatusBuilder(loop)
        self._announcer = CycleAnnouncer(loop)
        self._on_cost = on_cost
        self._before_ns = 0
        self._generation = store.generation
        self._names = {spec.key: spec.name for spec in endpoint.params.specs}
        self._pending: list[_Awaited] = []
        self._guided: GuidedCommand | None = None
        self._guided_time: float | None = None
        self._first_s: float | None = None
        self._out: LoopOutputs | None = None
        self._shown: tuple[State, Mode] | None = None
        self._drives: tuple[DriveFeedback, DriveFeedback] = (DriveFeedback(), DriveFeedback())
        self._status: VehicleStatus | None = None
        self._log: collections.deque[ParameterChange] = collections.deque(maxlen=PARAMETER_LOG_MAX)
        self.parameter_log_dropped = 0
        self.requests_seen = 0
        self.param_changes = 0
        self.param_build_failures = 0
        self._follow_failsafe(store.sections)

    @classmethod
    def open(cls, config: RuntimeConfig, loop: FirmwareLoop, *, url: str | None = None,
             tlog_path: Path | None = None, transport: Transport | None = None,
             wall_clock: Callable[[], float] = time.time, background_planning: bool = True,
             on_cost: CostHook | None = None, packet_tap: PacketTap | None = None) -> GcsBridge:
        """Open the MAVLink endpoint of ``config.mavlink`` (``url`` overrides its url) for ``loop``.

        The ground station's parameter sets change the ``controller``,
        ``robot`` and ``failsafe`` sections, applied to the loop between two
        cycles. With ``[localisation]`` on, the endpoint keeps the external
        poses it receives for the pose source (:mod:`link.runtime.mavlink_pose`).
        ``transport`` replaces the url's socket (the bench's
        simulated ground station); ``tlog_path`` records every message;
        ``on_cost`` is the bench's timing hook (see the class); ``packet_tap``
        sees every packet the tlog records (the run's recording).

        Raises
        ------
        link.errors.LinkError, OSError
            The url or the signing key cannot be used.
        """
        cfg = config.mavlink if url is None else replace(config.mavlink, url=url)
        store = SectionStore({"controller": config.controller, "robot": config.robot,
                              "failsafe": config.failsafe})
        endpoint = MavlinkEndpoint(cfg, ParameterTable.from_sections(store.sections), apply_params=store.apply,
                                   tlog_path=tlog_path, transport=transport, wall_clock=wall_clock,
                                   gcs_timeout_s=config.failsafe.gcs_timeout_s, tlog_tap=packet_tap,
                                   poses=config.localisation.enabled)
        return cls(endpoint, store, loop, outputs=(tlog_path.name,) if tlog_path is not None else (),
                   background_planning=background_planning, on_cost=on_cost)

    def report(self) -> dict[str, Any]:
        """The report's ``mavlink`` section: the endpoint's counters, the bridge's, the parameter log."""
        return {"url": self.endpoint.cfg.url, "signing": self.endpoint.signing_enabled,
                **self.endpoint.counters, "requests": self.requests_seen, "param_changes": self.param_changes,
                "param_builds": self.parameters.builds, "param_build_failures": self.param_build_failures,
                "parameter_log": [change.as_dict() for change in self._log],
                "parameter_log_dropped": self.parameter_log_dropped}

    def close(self) -> None:
        """Close the endpoint (and its tlog) and the worker beside the loop."""
        self.mission.close()
        self.offcycle.close()
        self.endpoint.close()

    @property
    def parameter_log(self) -> tuple[ParameterChange, ...]:
        """The parameter changes applied so far, oldest first (the newest :data:`PARAMETER_LOG_MAX`)."""
        return tuple(self._log)

    @property
    def guided(self) -> GuidedCommand | None:
        """The newest guided setpoint (None before the first)."""
        return self._guided

    @property
    def guided_time_s(self) -> float | None:
        """When the newest guided setpoint arrived."""
        return self._guided_time

    @property
    def gcs_heartbeat_time_s(self) -> float | None:
        """When the ground station was last heard."""
        return self.endpoint.gcs_last_seen_s

    # -- each cycle ----------------------------------------------------------------------

    def before_step(self, now_s: float) -> OperatorRequests:
        """Service the endpoint; return this cycle's operator requests."""
        if self._on_cost is None:
            return self._take_requests(now_s)
        t0 = time.perf_counter_ns()
        requests = self._take_requests(now_s)
        self._before_ns = time.perf_counter_ns() - t0
        return requests

    def after_step(self, out: LoopOutputs, drives: tuple[DriveFeedback, DriveFeedback]) -> None:
        """Answer the commands now decided; keep the cycle's outputs for the next status."""
        if self._on_cost is None:
            self._report_back(out, drives)
            return
        t0 = time.perf_counter_ns()
        self._report_back(out, drives)
        self._on_cost((self._before_ns + time.perf_counter_ns() - t0) * _S_PER_NS)

    def vehicle_status(self) -> VehicleStatus:
        """What the endpoint reports, from the last cycle's outputs (built once per cycle, on demand)."""
        status = self._status
        if status is None:
            status = self._status = self._status_builder.build(self._out, self._drives, self.mission.indices(),
                                                               self.gcs_heartbeat_time_s)
        return status

    def _take_requests(self, now_s: float) -> OperatorRequests:
        if self._first_s is None:
            self._first_s = now_s
        self._now_s = now_s
        self.mission.poll()
        if self.parameters.pending:
            self._switch_in_parameters(now_s)
        requests = self.endpoint.service(now_s, self.vehicle_status)
        if self.store.generation != self._generation:
            self._request_parameters(now_s)
        hold = self.mission.take_hold()
        if not requests and not hold:
            return NO_REQUESTS
        wanted = _Wanted(mode=Mode.HOLD if hold else None)
        for req in requests:
            self.requests_seen += 1
            self._notice_request(req)
            handler = _ON_REQUEST.get(type(req))
            if handler is not None:
                handler(self, req, wanted)
        return wanted.requests()

    def _report_back(self, out: LoopOutputs, drives: tuple[DriveFeedback, DriveFeedback]) -> None:
        if self._pending:
            self._answer_pending(out)
        shown = (out.status.state, self.loop.supervisor.selected_mode)
        if shown != self._shown:
            self._shown = shown
            self.endpoint.status_changed()  # announced in the next cycle, not at the next poll
        self._out, self._drives, self._status = out, drives, None
        if self._announcer.due(out):  # most cycles: nothing to say
            self.endpoint.announce(self._announcer.events(out))

    # -- the ground station's requests, one handler per type (_ON_REQUEST) ----------------

    def _on_arm_disarm(self, req: ArmDisarm, wanted: _Wanted) -> None:
        if req.arm:
            wanted.arm = True
            self._pending.append(req)
        else:
            wanted.disarm = True
            self._complete(req, CommandResult.ACCEPTED)

    def _on_set_mode(self, req: SetMode, wanted: _Wanted) -> None:
        mode = _MODES.get(req.mode)
        if mode is None:
            self._complete(req, CommandResult.UNSUPPORTED, "mode not offered")
            return
        wanted.mode = mode
        self._pending.append(req)

    def _on_mission_start(self, req: MissionStart, wanted: _Wanted) -> None:
        first = req.first_index if req.first_index is not None else self.mission.offset
        reason = self.mission.run_from(first, req.last_index)
        if reason is not None:
            self._complete(req, CommandResult.DENIED, reason)
            return
        wanted.mode = Mode.AUTO
        self._pending.append(req)

    def _on_mission_set_current(self, req: MissionSetCurrent, wanted: _Wanted) -> None:
        reason = self.mission.run_from(req.index, None)
        self._complete(req, CommandResult.DENIED if reason else CommandResult.ACCEPTED, reason)

    def _on_estop(self, req: Estop | EstopReset, wanted: _Wanted) -> None:
        if isinstance(req, Estop):
            wanted.estop = True
        else:
            wanted.estop_reset = True
        self._complete(req, CommandResult.ACCEPTED)

    def _on_guided(self, req: GuidedSetpoint, wanted: _Wanted) -> None:
        self._guided = GuidedCommand(position_m=req.position_m, speed_mps=req.speed_mps,
                                     yaw_rate_radps=req.yaw_rate_radps, heading_rad=req.heading_rad)
        self._guided_time = req.received_s

    def _on_mission_uploaded(self, req: MissionUploaded, wanted: _Wanted) -> None:
        self.mission.uploaded(req.waypoints)

    # -- answers, parameters -------------------------------------------------------------

    def _answer_pending(self, out: LoopOutputs) -> None:
        """Complete the commands whose outcome this cycle decided; keep those still in progress."""
        state = out.status.state
        still: list[_Awaited] = []
        for req in self._pending:
            if isinstance(req, ArmDisarm):
                if state is State.ARMING:
                    still.append(req)
                else:
                    self._answer_arming(req, out)
                continue
            target = State.AUTO if isinstance(req, MissionStart) else _MODES[req.mode].state
            if state is target or (state in (State.DISARMED, State.ARMING)
                                   and self.loop.supervisor.selected_mode.state is target):
                self._complete(req, CommandResult.ACCEPTED)
            else:
                reasons = [e.reason for e in out.events if e.from_state is e.to_state]
                self._complete(req, CommandResult.DENIED,
                                               reasons[-1] if reasons else f"in {state.value}")
        self._pending = still

    def _answer_arming(self, req: ArmDisarm, out: LoopOutputs) -> None:
        """Arming decided: accepted once armed, else failed with the loop's reason."""
        state = out.status.state
        if state in ARMED_STATES:
            self._complete(req, CommandResult.ACCEPTED)
            return
        reasons = [e.reason for e in out.events if "arm" in e.reason]
        self._complete(req, CommandResult.FAILED,
                                       reasons[-1] if reasons else f"not armed ({state.value})")

    def _request_parameters(self, now_s: float) -> None:
        """The endpoint's parameter sets changed the sections: have the loop's parts built for them."""
        self._generation = generation = self.store.generation
        self._changes.append((generation, self.store.take_changes()))
        del self._changes[:-PARAMETER_LOG_MAX]  # (a build that never succeeds keeps no more than a log)
        self.parameters.request(self.store.sections, generation, now_s)
        if not self.offcycle.background:
            self._switch_in_parameters(now_s)  # lockstep: built at once, in effect from the next step

    def _switch_in_parameters(self, now_s: float) -> None:
        """Switch in the parts built for new sections (O(1)), and log each change that took effect."""
        done = self.parameters.poll(now_s)
        if done is None:
            return
        generation, built = done
        taken = [change for gen, changes in self._changes if gen <= generation for change in changes]
        self._changes = [(gen, changes) for gen, changes in self._changes if gen > generation]
        if isinstance(built, str):
            self.param_build_failures += 1
            self.endpoint.announce((StatusEvent(f"Parameters not applied: {built}"[:200], Severity.WARNING),))
            return
        if built.failsafe is not None:
            self._follow_failsafe({"failsafe": built.failsafe})
        self.param_changes += 1
        t_s = now_s - (self._first_s if self._first_s is not None else now_s)
        for key, old, new in taken:
            if len(self._log) == self._log.maxlen:
                self.parameter_log_dropped += 1
            self._log.append(ParameterChange(t_s, self._names.get(key, key), key, old, new))
        # One console line per parameter, however many writes this switch-in took (a flood of 500 sets a
        # second made about 160 lines in one cycle, each written and flushed within it).
        for key, (old, new, writes) in _net_changes(taken).items():
            more = f" (the last of {writes} writes)" if writes > 1 else ""
            self._notice(f"parameter {self._names.get(key, key)} ({key}): {old!r} -> {new!r}{more}")

    # -- the console's words ------------------------------------------------------------

    def _notice(self, text: str, warning: bool = False) -> None:
        if self.on_notice is not None:
            self.on_notice(self._now_s - (self._first_s if self._first_s is not None else self._now_s), text,
                           warning)

    def _notice_request(self, req: object) -> None:
        if isinstance(req, GuidedSetpoint):
            if self._guided_said:
                return
            self._guided_said = True
        self._notice(request_words(req))

    def _announce_mission(self, events: Iterable[StatusEvent]) -> None:
        """The mission's STATUSTEXTs, to the ground station and the console."""
        events = tuple(events)
        self.endpoint.announce(events)
        for ev in events:
            self._notice(ev.text, ev.severity <= Severity.WARNING)

    def _complete(self, req: CommandRequest, result: CommandResult, reason: str | None = None) -> None:
        """Answer a command, and say so."""
        self.endpoint.complete_command(req, result, reason)
        self._notice(*answer_words(req, result, reason))

    def _follow_failsafe(self, sections: dict[str, Any]) -> None:
        failsafe = sections.get("failsafe")
        if isinstance(failsafe, FailsafeConfig):
            self.endpoint.gcs_timeout_s = failsafe.gcs_timeout_s  # "lost" means one thing


#: The handler of each request type the endpoint returns: ``(bridge, request, wanted)``.
_ON_REQUEST: dict[type, Callable[[GcsBridge, Any, _Wanted], None]] = {
    ArmDisarm: GcsBridge._on_arm_disarm,
    SetMode: GcsBridge._on_set_mode,
    MissionStart: GcsBridge._on_mission_start,
    MissionSetCurrent: GcsBridge._on_mission_set_current,
    Estop: GcsBridge._on_estop,
    EstopReset: GcsBridge._on_estop,
    GuidedSetpoint: GcsBridge._on_guided,
    MissionUploaded: GcsBridge._on_mission_uploaded,
}


def _net_changes(changes: list[tuple[str, Any, Any]]) -> dict[str, tuple[Any, Any, int]]:
    """Each key's first old value, last new value and number of writes, in the order keys first changed."""
    net: dict[str, tuple[Any, Any, int]] = {}
    for key, old, new in changes:
        first = net.get(key)
        net[key] = (old, new, 1) if first is None else (first[0], new, first[2] + 1)
    return net
