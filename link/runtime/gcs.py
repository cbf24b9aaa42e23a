"""The seam between the MAVLink endpoint (``link.mavlink``) and the firmware loop.

Once per cycle, in the loop's "take newest inputs" phase, :meth:`GcsBridge.
before_step` services the endpoint (non-blocking) with the previous cycle's
status and turns the ground station's requests into the loop's inputs:
operator requests (arm, disarm, mode, e-stop), the newest guided setpoint, a
new mission (a reference through the uploaded waypoints) and parameter
changes (applied here, between two cycles). After the step,
:meth:`GcsBridge.after_step` answers the commands whose outcome is now known
(arming is accepted only once both drives confirmed closed loop) and builds
the next :class:`~link.mavlink.records.VehicleStatus`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from firmware_model.feedback import DriveFeedback
from firmware_model.loop import FirmwareLoop, GuidedCommand, LoopOutputs
from firmware_model.supervisor import ARMED_STATES, Mode, OperatorRequests, State
from link.mavlink import (
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    ArmDisarm,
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
from link.mavlink.transport import Transport
from link.runtime.config import RuntimeConfig

#: Shortest time between two cross-track estimates for telemetry (s).
XTE_REFRESH_S = 0.05

_MODE_OF_STATE = {State.AUTO: MODE_AUTO, State.GUIDED: MODE_GUIDED, State.HOLD: MODE_HOLD,
                  State.FAILSAFE: MODE_HOLD, State.ESTOP: MODE_HOLD}
_MODE_NUMBERS = {Mode.HOLD: MODE_HOLD, Mode.AUTO: MODE_AUTO, Mode.GUIDED: MODE_GUIDED}
_MODES = {MODE_HOLD: Mode.HOLD, MODE_AUTO: Mode.AUTO, MODE_GUIDED: Mode.GUIDED}


@dataclass(slots=True)
class _Pending:
    """A command whose answer waits for the loop (arming, mode changes)."""

    request: ArmDisarm | SetMode | MissionStart
    since_k: int


class GcsBridge:
    """Feeds ground-station requests to a :class:`FirmwareLoop` and reports back.

    Parameters
    ----------
    endpoint
        The open MAVLink endpoint.
    store
        The configuration sections the endpoint's parameter sets change
        (``SectionStore.apply`` is the endpoint's ``apply_params``).
    loop
        The firmware loop; its reference is replaced by uploaded missions.
    outputs
        Files the endpoint writes into the run directory (``telemetry.tlog``).
    """

    def __init__(self, endpoint: MavlinkEndpoint, store: SectionStore, loop: FirmwareLoop, *,
                 outputs: tuple[str, ...] = ()) -> None:
        self.outputs = outputs
        self.endpoint = endpoint
        self.store = store
        self.loop = loop
        self._generation = store.generation
        self._status = VehicleStatus(booting=False)
        self._pending: list[_Pending] = []
        self._guided: GuidedCommand | None = None
        self._guided_time: float | None = None
        self._last_law = "none"
        self._done_said = False
        self._xte: float | None = None
        self._xte_time_s = 0.0
        self._angle0: tuple[float, float] | None = None
        self.requests_seen = 0
        self.param_changes = 0

    @classmethod
    def open(cls, config: RuntimeConfig, loop: FirmwareLoop, *, url: str | None = None,
             tlog_path: Path | None = None, transport: Transport | None = None,
             wall_clock: Callable[[], float] = time.time) -> GcsBridge:
        """Open the MAVLink endpoint of ``config.mavlink`` (``url`` overrides its url) for ``loop``.

        The ground station's parameter sets change the ``controller``,
        ``robot`` and ``failsafe`` sections, applied to the loop between two
        cycles. ``transport`` replaces the url's socket (the bench's
        simulated ground station); ``tlog_path`` records every message.

        Raises
        ------
        link.errors.LinkError, OSError
            The url or the signing key cannot be used.
        """
        cfg = config.mavlink if url is None else replace(config.mavlink, url=url)
        store = SectionStore({"controller": config.controller, "robot": config.robot,
                              "failsafe": config.failsafe})
        endpoint = MavlinkEndpoint(cfg, ParameterTable.from_sections(store.sections), apply_params=store.apply,
                                   tlog_path=tlog_path, transport=transport, wall_clock=wall_clock)
        return cls(endpoint, store, loop, outputs=(tlog_path.name,) if tlog_path is not None else ())

    def report(self) -> dict[str, Any]:
        """The report's ``mavlink`` section: the endpoint's counters and the bridge's."""
        return {"url": self.endpoint.cfg.url, "signing": self.endpoint.signing_enabled,
                **self.endpoint.counters, "requests": self.requests_seen, "param_changes": self.param_changes}

    def close(self) -> None:
        """Close the endpoint (and its tlog)."""
        self.endpoint.close()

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

    def before_step(self, now_s: float) -> OperatorRequests:
        """Service the endpoint; return this cycle's operator requests."""
        arm = disarm = estop = estop_reset = False
        mode: Mode | None = None
        for req in self.endpoint.service(now_s, self._status):
            self.requests_seen += 1
            if isinstance(req, ArmDisarm):
                if req.arm:
                    arm = True
                    self._pending.append(_Pending(req, self.loop.cycles))
                else:
                    disarm = True
                    self.endpoint.complete_command(req, CommandResult.ACCEPTED)
            elif isinstance(req, SetMode):
                wanted = _MODES.get(req.mode)
                if wanted is None:
                    self.endpoint.complete_command(req, CommandResult.UNSUPPORTED, "mode not offered")
                else:
                    mode = wanted
                    self._pending.append(_Pending(req, self.loop.cycles))
            elif isinstance(req, MissionStart):
                if not self.loop.has_mission:
                    self.endpoint.complete_command(req, CommandResult.DENIED, "no mission uploaded")
                else:
                    self.loop.restart_mission()
                    mode = Mode.AUTO
                    self._pending.append(_Pending(req, self.loop.cycles))
            elif isinstance(req, MissionSetCurrent):
                self.endpoint.complete_command(req, CommandResult.UNSUPPORTED,
                                               "the mission runs as one smooth path")
            elif isinstance(req, Estop):
                estop = True
                self.endpoint.complete_command(req, CommandResult.ACCEPTED)
            elif isinstance(req, EstopReset):
                estop_reset = True
                self.endpoint.complete_command(req, CommandResult.ACCEPTED)
            elif isinstance(req, GuidedSetpoint):
                self._guided = GuidedCommand(position_m=req.position_m, speed_mps=req.speed_mps,
                                             yaw_rate_radps=req.yaw_rate_radps)
                self._guided_time = req.received_s
            elif isinstance(req, MissionUploaded):
                self.loop.set_mission(req.waypoints)
        if self.store.generation != self._generation:
            self._generation = self.store.generation
            self.loop.reconfigure(self.store.sections)
            self.param_changes += 1
        return OperatorRequests(arm=arm, disarm=disarm, mode=mode, estop=estop, estop_reset=estop_reset)

    def after_step(self, out: LoopOutputs, drives: tuple[DriveFeedback, DriveFeedback]) -> None:
        """Answer the commands now decided; build the next status."""
        self._answer_pending(out)
        self._status = self._vehicle_status(out, drives, self._status_events(out))

    def _answer_pending(self, out: LoopOutputs) -> None:
        """Complete the commands whose outcome this cycle decided; keep those still in progress."""
        state = out.status.state
        still: list[_Pending] = []
        for p in self._pending:
            req = p.request
            if isinstance(req, ArmDisarm):
                if state in ARMED_STATES:
                    self.endpoint.complete_command(req, CommandResult.ACCEPTED)
                elif state is State.ARMING:
                    still.append(p)
                else:
                    reasons = [e.reason for e in out.events if "arm" in e.reason]
                    self.endpoint.complete_command(req, CommandResult.FAILED,
                                                   reasons[-1] if reasons else f"not armed ({state.value})")
                continue
            wanted = State.AUTO if isinstance(req, MissionStart) else _MODES[req.mode].state
            if state is wanted or (state in (State.DISARMED, State.ARMING)
                                   and self.loop.supervisor.selected_mode.state is wanted):
                self.endpoint.complete_command(req, CommandResult.ACCEPTED)
            else:
                reasons = [e.reason for e in out.events if e.from_state is e.to_state]
                self.endpoint.complete_command(req, CommandResult.DENIED,
                                               reasons[-1] if reasons else f"in {state.value}")
        self._pending = still

    def _status_events(self, out: LoopOutputs) -> tuple[StatusEvent, ...]:
        """This cycle's STATUSTEXTs: transitions, the path's end (once), a change of law."""
        st = out.status
        events = [StatusEvent(e.reason, Severity.WARNING if e.to_state in (State.FAILSAFE, State.ESTOP)
                              else Severity.INFO) for e in out.events]
        done = self.loop.reference_done and st.state is State.AUTO
        if done and not self._done_said:
            events.append(StatusEvent("mission complete" if self.loop.has_mission else "path complete",
                                      Severity.INFO))
        self._done_said = done
        if st.law != self._last_law and st.law != "none":
            events.append(StatusEvent(f"law {st.law}", Severity.DEBUG))
        self._last_law = st.law
        return tuple(events)

    def _cross_track(self, tracking: bool, t_s: float) -> float | None:
        """The estimated cross-track error for telemetry, refreshed at most every XTE_REFRESH_S."""
        if not tracking:
            self._xte = None
        elif self._xte is None or t_s - self._xte_time_s >= XTE_REFRESH_S:
            # The path search costs more than the rest of the status: at most 20 Hz
            # (the NAV_CONTROLLER_OUTPUT stream is 5 Hz by default).
            self._xte, self._xte_time_s = self.loop.cross_track_estimate, t_s
        return self._xte

    def _vehicle_status(self, out: LoopOutputs, drives: tuple[DriveFeedback, DriveFeedback],
                        events: tuple[StatusEvent, ...]) -> VehicleStatus:
        """What the endpoint reports until the next cycle."""
        st = out.status
        state = st.state
        left, right = drives
        if self._angle0 is None and left.encoder_time_s is not None and right.encoder_time_s is not None:
            self._angle0 = (left.wheel_angle_rad, right.wheel_angle_rad)
        r = self.loop.robot.wheel_radius_m
        a0 = self._angle0 or (left.wheel_angle_rad, right.wheel_angle_rad)
        mode = _MODE_OF_STATE.get(state, _MODE_NUMBERS[self.loop.supervisor.selected_mode])
        tracking = st.ref_k >= 0
        return VehicleStatus(
            armed=state in ARMED_STATES, mode=mode, booting=False,
            failsafe=state is State.FAILSAFE, estop=state is State.ESTOP,
            x1_m=_finite(st.x1_est_m), x2_m=_finite(st.x2_est_m), theta_rad=_finite(st.theta_est_rad),
            speed_mps=_finite(st.u1_mps), yaw_rate_radps=_finite(st.u2_radps),
            cross_track_error_m=self._cross_track(tracking, st.t_s),
            law_error=(st.e1_comp if st.law == "complementary" else st.e1_full) if tracking else None,
            reference_heading_rad=st.thetad_rad if tracking else None,
            target_x1_m=None, target_x2_m=None,
            wheel_distance_m=((left.wheel_angle_rad - a0[0]) * r, (right.wheel_angle_rad - a0[1]) * r),
            battery_voltage_v=left.bus_voltage_v, battery_current_a=_sum_current(left, right),
            mission_index=self.loop.mission_index, mission_reached_index=self.loop.mission_reached_index,
            events=events)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def _sum_current(left: DriveFeedback, right: DriveFeedback) -> float | None:
    if left.bus_current_a is None or right.bus_current_a is None:
        return None
    return left.bus_current_a + right.bus_current_a
