"""The supervisor: arming, modes and failsafes of the fixed-step loop.

A pure state machine (no clock, no bus): each cycle the loop hands it one
frozen :class:`~firmware_model.supervisor_io.SupervisorInput` (the time, both
drives' feedback, the overrun count, the ground-station and guided-setpoint
times, the operator's requests, the wheel command streamed since the previous
cycle) and gets one frozen :class:`~firmware_model.supervisor_io.SupervisorOutput`:
the state, what the drives must be told this cycle (``DriveAction``), where
the wheel command comes from (``Motion``), the active failsafe triggers and
the transitions (``Event``) to log and report under ``events``.

The rooms beside it: the vocabulary of those records in
:mod:`firmware_model.supervisor_io`, the failsafe triggers and pre-arm checks
in :mod:`firmware_model.supervisor_triggers`, the wheel command of each
``Motion`` in :mod:`firmware_model.supervisor_motion`. States, triggers and
the decisions taken (what happens when a failsafe clears, what a restart
looks like) are tabulated in ``docs/supervisor.md``; the parameters are
:class:`~firmware_model.failsafe_config.FailsafeConfig`.

Notes
-----
Operator requests are one-shot: the loop passes a request in the cycle it
arrived only. Within one cycle the precedence is estop > disarm > estop
reset > mode > arm, so "arm and AUTO" in one record arms into AUTO. Bad input
(NaN times, NaN wheel estimates, NaN voltages) never raises: it reads as
stale or invalid and triggers the failsafe.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, DriveFeedback
from firmware_model.supervisor_io import (
    SIDES,
    DriveAction,
    Event,
    Mode,
    Motion,
    State,
    SupervisorInput,
    SupervisorOutput,
)
from firmware_model.supervisor_triggers import (
    POSE_TRIGGERS,
    FrozenEncoderWatch,
    Trigger,
    active_checks,
    beyond,
    failsafe_triggers,
    pose_warnings,
    prearm_failures,
    stale,
)


class Supervisor:
    """The arming / mode / failsafe state machine (see the module docstring).

    A new instance starts DISARMED and commands nothing but IDLE: this is
    what a restart of the firmware looks like. If a drive still reports
    CLOSED_LOOP_CONTROL (the previous process died before the drive's
    watchdog fired, or the watchdog is off), it is sent Set_Axis_State(IDLE).

    Parameters
    ----------
    config
        Failsafe triggers and action; defaults when omitted.
    """

    def __init__(self, config: FailsafeConfig | None = None) -> None:
        self._cfg = config if config is not None else FailsafeConfig()
        self._checks = active_checks(self._cfg)  # the triggers it has on: found once per configuration
        self._state = State.DISARMED
        self._selected = Mode.HOLD
        self._arming_started_s = 0.0
        self._last_drive_request_s: float | None = None
        self._closed_loop_seen = False
        self._failsafe_names: tuple[str, ...] = ()
        self._events: list[Event] = []
        self._now_s = 0.0
        self._frozen_watch = FrozenEncoderWatch()
        # GUIDED: when it was entered (setpoints older than that are not followed), whether a
        # setpoint was followed last cycle, and how many setpoints timed out.
        self._guided_since_s = math.inf
        self._guided_following = False
        self.guided_timeouts = 0
        # The external pose's triggers active as warnings (``pose_action = "continue"``), as last announced.
        self._pose_warned: tuple[str, ...] = ()

    @property
    def state(self) -> State:
        """The current state."""
        return self._state

    @property
    def config(self) -> FailsafeConfig:
        """The failsafe configuration in use."""
        return self._cfg

    def reconfigure(self, config: FailsafeConfig) -> None:
        """Use ``config`` from the next :meth:`step` on (a parameter change between cycles)."""
        self._cfg = config
        self._checks = active_checks(config)

    @property
    def encoder_frozen_s(self) -> tuple[float, float]:
        """(left, right) time each wheel angle has stood still under a command, as of the last step."""
        return self._frozen_watch.frozen_s

    @property
    def selected_mode(self) -> Mode:
        """The mode entered when the current or next arming succeeds."""
        return self._selected

    # -- bookkeeping ---------------------------------------------------------

    def _go(self, to: State, reason: str, found: Sequence[Trigger] = ()) -> None:
        self._events.append(Event(self._now_s, self._state, to, reason, *_names_details(found)))
        self._state = to
        if to is State.DISARMED:
            self._closed_loop_seen = False

    def _note(self, reason: str, found: Sequence[Trigger] = ()) -> None:
        self._events.append(Event(self._now_s, self._state, self._state, reason, *_names_details(found)))

    def _drive_request(self, action: DriveAction) -> DriveAction:
        self._last_drive_request_s = self._now_s
        return action

    # -- the cycle -----------------------------------------------------------

    def step(self, inp: SupervisorInput) -> SupervisorOutput:
        """Advance one cycle; never raises on bad feedback values."""
        self._events = []
        self._now_s = inp.now_s
        self._frozen_watch.update(inp.now_s, inp.drives, inp.commanded_radps,
                                  self._cfg.encoder_frozen_min_cmd_radps)
        req = inp.requests
        triggers: tuple[str, ...] = ()
        if req.estop:
            if self._state is not State.ESTOP:
                self._go(State.ESTOP, "operator estop")
                self._selected = Mode.HOLD
            action, motion = self._drive_request(DriveAction.ESTOP), Motion.NONE
        elif self._state is State.ESTOP:
            action, motion = self._step_estop(inp)
        elif req.disarm:
            if self._state is State.DISARMED:
                self._note("disarm while disarmed: clearing drive errors")
                action = DriveAction.CLEAR_ERRORS
            else:
                self._go(State.DISARMED, "operator disarm")
                action = self._drive_request(DriveAction.DISARM)
            motion = Motion.NONE
        else:
            if req.estop_reset:
                self._note("estop reset ignored: not in ESTOP")
            if self._state is State.DISARMED:
                action, motion = self._step_disarmed(inp)
            elif self._state is State.ARMING:
                action, motion, triggers = self._step_arming(inp)
            else:
                action, motion, triggers = self._step_armed(inp)
        self._warn_pose(inp)
        return SupervisorOutput(self._state, action, motion, triggers, tuple(self._events) if self._events else ())

    def _warn_pose(self, inp: SupervisorInput) -> None:
        """``pose_action = "continue"``: a change of the external pose's active triggers is announced.

        Nothing else changes: the loop goes on tracking its estimate, which
        without external poses is the wheel odometry with the geometry learnt.
        """
        if inp.pose_time_s is None and not self._pose_warned:
            return  # fusion off and nothing announced: no pose check can fire (each needs a pose time)
        found = pose_warnings(self._cfg, inp)
        names = tuple(n for n, _ in found)
        if names == self._pose_warned:
            return
        self._pose_warned = names
        if found:
            self._note("warning: " + "; ".join(d for _, d in found) + ": continuing on wheel odometry", found)
        else:
            self._note("external pose: triggers cleared")

    def _select(self, mode: Mode) -> None:
        if mode is not self._selected:
            self._selected = mode
            self._note(f"mode {mode.value} selected; entered when armed")

    def _retry_due(self, inp: SupervisorInput) -> bool:
        """A drive still shows CLOSED_LOOP_CONTROL and the retry interval has passed."""
        if not any(fb.axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL for fb in inp.drives):
            self._closed_loop_seen = False
            return False
        last = self._last_drive_request_s
        return last is None or not (self._now_s - last < self._cfg.command_retry_s)

    def _step_estop(self, inp: SupervisorInput) -> tuple[DriveAction, Motion]:
        req = inp.requests
        if req.estop_reset:
            self._go(State.DISARMED, "operator estop reset; clearing drive errors")
            return DriveAction.CLEAR_ERRORS, Motion.NONE
        if req.arm:
            self._note("arm refused: ESTOP latched (reset it first)")
        if req.mode is not None:
            self._note(f"mode {req.mode.value} refused: ESTOP latched (reset it first)")
        if req.disarm:
            self._note("disarm ignored: ESTOP latched (reset it first)")
        if self._retry_due(inp):
            return self._drive_request(DriveAction.ESTOP), Motion.NONE
        return DriveAction.NONE, Motion.NONE

    def _step_disarmed(self, inp: SupervisorInput) -> tuple[DriveAction, Motion]:
        req = inp.requests
        if req.mode is not None:
            self._select(req.mode)
        if req.arm:
            failures = prearm_failures(self._cfg, inp)
            if failures:  # the triggers among the reasons are named too, as a failsafe's are
                named = [t for t in failsafe_triggers(self._cfg, inp, require_closed_loop=False) if t[1] in failures]
                self._note("arming refused: " + "; ".join(failures), named)
            else:
                self._arming_started_s = inp.now_s
                self._go(State.ARMING, "operator arm; pre-arm checks passed")
                return DriveAction.REQUEST_ARM, Motion.ZERO
        if self._retry_due(inp):
            if not self._closed_loop_seen:
                self._note("a drive reports CLOSED_LOOP_CONTROL while disarmed: requesting IDLE")
                self._closed_loop_seen = True
            return self._drive_request(DriveAction.DISARM), Motion.NONE
        return DriveAction.NONE, Motion.NONE

    def _confirmed(self, fb: DriveFeedback) -> bool:
        """A heartbeat received after this arming's request shows closed loop, no error."""
        start = self._arming_started_s
        return (fb.closed_loop_confirmed and fb.in_closed_loop
                and fb.arm_request_time_s is not None and fb.arm_request_time_s >= start
                and fb.heartbeat_time_s is not None and fb.heartbeat_time_s >= start)

    def _step_arming(self, inp: SupervisorInput) -> tuple[DriveAction, Motion, tuple[str, ...]]:
        req = inp.requests
        if req.mode is not None:
            self._select(req.mode)
        found = failsafe_triggers(self._cfg, inp, require_closed_loop=False, checks=self._checks)
        names = tuple(n for n, _ in found)
        if found:
            self._go(State.DISARMED, "arming failed: " + "; ".join(d for _, d in found), found)
            return self._drive_request(DriveAction.DISARM), Motion.NONE, names
        if all(self._confirmed(fb) for fb in inp.drives):
            self._enter_mode(self._selected, inp, "armed: both drives confirmed CLOSED_LOOP_CONTROL")
            self._selected = Mode.HOLD
            return DriveAction.STREAM, self._motion(inp), ()
        if not (inp.now_s - self._arming_started_s <= self._cfg.arming_timeout_s):
            missing = [s for s, fb in zip(SIDES, inp.drives, strict=False) if not self._confirmed(fb)]
            self._go(State.DISARMED, f"arming timed out after {self._cfg.arming_timeout_s} s: "
                                     f"no closed-loop heartbeat after the request from {', '.join(missing)}")
            return self._drive_request(DriveAction.DISARM), Motion.NONE, ()
        return DriveAction.STREAM, Motion.ZERO, ()

    def _guided_active(self, inp: SupervisorInput) -> bool:
        """A guided setpoint to follow: received since GUIDED was entered, and not timed out.

        A position target does not time out; a velocity setpoint does after
        ``guided_timeout_s`` (``None``: never). A NaN time is no setpoint.
        """
        t = inp.guided_setpoint_time_s
        if t is None or not t >= self._guided_since_s:
            return False
        timeout = self._cfg.guided_timeout_s
        return inp.guided_position_target or timeout is None or not stale(inp.now_s, t, timeout)

    def _enter_mode(self, mode: Mode, inp: SupervisorInput, reason: str) -> None:
        """Enter an operator mode. GUIDED needs no setpoint: it holds until one arrives."""
        if mode.state is not self._state:
            if mode is Mode.GUIDED:
                self._guided_since_s = inp.now_s
                self._guided_following = False
            self._go(mode.state, reason)

    def _motion(self, inp: SupervisorInput) -> Motion:
        """FOLLOW in AUTO, and in GUIDED while a setpoint is to be followed; else DECELERATE (a stop).

        In GUIDED, a velocity setpoint that stops being renewed ends in a stop
        within the wheel limits, announced once (the robot stays in GUIDED
        and moves again with the next setpoint, as ArduPilot Rover does).
        """
        if self._state is State.AUTO:
            return Motion.FOLLOW
        if self._state is not State.GUIDED:
            self._guided_following = False
            return Motion.DECELERATE
        active = self._guided_active(inp)
        if self._guided_following and not active:
            t = inp.guided_setpoint_time_s
            age = inp.now_s - t if t is not None else math.nan
            self.guided_timeouts += 1
            limit = self._cfg.guided_timeout_s
            over = (f"{beyond(age, limit)} s old, over the {limit:g} s limit" if limit is not None
                    else f"{age:.3f} s old")
            self._note(f"guided setpoint timed out ({over}): stopping")
        self._guided_following = active
        return Motion.FOLLOW if active else Motion.DECELERATE

    def _step_armed(self, inp: SupervisorInput) -> tuple[DriveAction, Motion, tuple[str, ...]]:
        req = inp.requests
        found = failsafe_triggers(self._cfg, inp, require_closed_loop=True,
                                  encoder_frozen_s=self._frozen_watch.frozen_s, checks=self._checks)
        names = tuple([n for n, _ in found]) if found else ()
        if self._state is State.FAILSAFE:
            if names != self._failsafe_names:
                self._failsafe_names = names
                self._note(("failsafe triggers now: " + "; ".join(d for _, d in found)) if found
                           else "failsafe triggers cleared; waiting for an operator mode command", found)
            if req.mode is not None:
                if found:
                    self._note(f"mode {req.mode.value} refused: failsafe triggers active", found)
                else:
                    self._enter_mode(req.mode, inp, "operator mode after failsafe cleared")
        elif found:
            reason = "failsafe: " + "; ".join(d for _, d in found)
            # The external pose's triggers hold the robot (pose_action "hold"), whatever failsafe_action says.
            action = self._cfg.failsafe_action if not POSE_TRIGGERS.issuperset(names) else "hold"
            if action == "estop":
                self._go(State.ESTOP, reason + " (action estop)", found)
                return self._drive_request(DriveAction.ESTOP), Motion.NONE, names
            if action == "disarm":
                self._go(State.DISARMED, reason + " (action disarm)", found)
                return self._drive_request(DriveAction.DISARM), Motion.NONE, names
            self._failsafe_names = names
            self._go(State.FAILSAFE, reason + " (action hold)", found)
        elif req.mode is not None:
            self._enter_mode(req.mode, inp, "operator mode")
        return DriveAction.STREAM, self._motion(inp), names


def _names_details(found: Sequence[Trigger]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The (stable names, details) of the triggers ``found``, each in their order."""
    return tuple(n for n, _ in found), tuple(d for _, d in found)
