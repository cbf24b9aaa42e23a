"""A scripted operator who reacts to what the supervisor shows, as a person at a console would.

The runner's scripted operator delivers requests at fixed times; a fault
campaign needs one that reacts (and is handed to the same runner, through the
same door, :class:`link.runtime.operator.Operator`): arm once the link is up, resume after a
failsafe only once every trigger has been clear for a while, and clear
latched drive errors (a disarm while disarmed) before arming again. The
operator only ever *asks*; the supervisor decides, and the campaign checks
that no motion ever started without such a request.

Policy, evaluated once per cycle before the loop steps:

- before ``arm_at_s`` (from the first cycle): nothing;
- DISARMED: a drive reports an error -> disarm (= Clear_Errors), at most
  every ``retry_s``; otherwise arm + AUTO, at most every ``retry_s``, and
  only when ``resume`` is on or the robot has never been armed;
- FAILSAFE: every trigger clear for ``settle_s`` -> mode AUTO; only drive
  triggers (error word, not in closed loop) left for ``settle_s`` -> disarm
  (then the DISARMED rule clears errors and re-arms);
- other states: nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from firmware_model.feedback import DriveFeedback
from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.supervisor_io import NO_REQUESTS, Mode, OperatorRequests, State, SupervisorInput
from firmware_model.supervisor_triggers import failsafe_triggers

#: Triggers that only a disarm and re-arm can clear (the drive left closed loop).
DRIVE_TRIGGERS = ("drive_error_", "drive_not_closed_loop_")

ARM_AUTO = OperatorRequests(arm=True, mode=Mode.AUTO)
DISARM = OperatorRequests(disarm=True)
AUTO = OperatorRequests(mode=Mode.AUTO)


@dataclass(frozen=True, slots=True)
class OperatorPolicy:
    """When the operator acts (seconds from the run's first cycle)."""

    arm_at_s: float = 0.5
    retry_s: float = 0.5
    settle_s: float = 0.5
    resume: bool = True
    #: The first arming request is made without looking at the drives' error words (to show that
    #: the supervisor itself refuses to arm on a latched drive error).
    first_arm_blind: bool = False

    def as_dict(self) -> dict[str, object]:
        """Plain data for the report."""
        return {"arm_at_s": self.arm_at_s, "retry_s": self.retry_s, "settle_s": self.settle_s,
                "resume": self.resume, "first_arm_blind": self.first_arm_blind}


@dataclass(slots=True)
class Operator:
    """Applies an :class:`OperatorPolicy`; :attr:`actions` lists what was asked, when."""

    policy: OperatorPolicy = field(default_factory=OperatorPolicy)
    actions: list[dict[str, object]] = field(default_factory=list)
    _t0: float | None = None
    _last_request_s: float = -1e9
    _clear_since_s: float | None = None
    _drive_only_since_s: float | None = None
    _ever_armed: bool = False
    _asked_arm: bool = False

    @property
    def t0_s(self) -> float | None:
        """Time of the first cycle the operator saw (the base of the harness's relative times)."""
        return self._t0

    def decide(self, now_s: float, state: State, triggers: tuple[str, ...],
               drives: tuple[DriveFeedback, DriveFeedback]) -> OperatorRequests | None:
        """The request for this cycle, or ``None``.

        ``state`` is the supervisor's state before this cycle, ``triggers``
        the failsafe triggers active on this cycle's input.
        """
        if self._t0 is None:
            self._t0 = now_s
        p = self.policy
        if now_s - self._t0 < p.arm_at_s - 1e-9:
            return None
        if state in (State.HOLD, State.AUTO, State.GUIDED, State.FAILSAFE):
            self._ever_armed = True
        due = now_s - self._last_request_s >= p.retry_s - 1e-9
        decision: tuple[OperatorRequests, str] | None = None
        if state is State.DISARMED:
            decision = self._when_disarmed(due, drives)
        elif state is State.FAILSAFE and p.resume:
            decision = self._when_failsafe(now_s, due, triggers)
        else:
            self._clear_since_s = self._drive_only_since_s = None
        if decision is None:
            return None
        request, what = decision
        self._last_request_s = now_s
        self.actions.append({"time_s": now_s, "state": state.value, "request": what})
        return request

    def _when_disarmed(self, due: bool,
                       drives: tuple[DriveFeedback, DriveFeedback]) -> tuple[OperatorRequests, str] | None:
        """DISARMED: clear latched drive errors (a disarm), else arm + AUTO (see the module docstring)."""
        self._clear_since_s = self._drive_only_since_s = None
        p = self.policy
        if not due or (self._ever_armed and not p.resume):
            return None
        blind = p.first_arm_blind and not self._asked_arm
        if any(fb.axis_error != 0 for fb in drives) and not blind:
            return DISARM, "disarm (clear drive errors)"
        self._asked_arm = True
        return ARM_AUTO, "arm, AUTO"

    def _when_failsafe(self, now_s: float, due: bool,
                       triggers: tuple[str, ...]) -> tuple[OperatorRequests, str] | None:
        """FAILSAFE: AUTO once every trigger has been clear for ``settle_s``; a disarm once only drive
        triggers have been left for ``settle_s``."""
        settle_s = self.policy.settle_s
        drive_only = bool(triggers) and all(t.startswith(DRIVE_TRIGGERS) for t in triggers)
        if triggers:
            self._clear_since_s = None
        elif self._clear_since_s is None:
            self._clear_since_s = now_s
        if not drive_only:
            self._drive_only_since_s = None
        elif self._drive_only_since_s is None:
            self._drive_only_since_s = now_s
        if self._clear_since_s is not None and now_s - self._clear_since_s >= settle_s - 1e-9 and due:
            return AUTO, "mode AUTO (triggers clear)"
        if self._drive_only_since_s is not None and now_s - self._drive_only_since_s >= settle_s - 1e-9 and due:
            return DISARM, "disarm (drive left closed loop)"
        return None

    # -- the runtime's operator door (link.runtime.operator.Operator) -----------------

    @property
    def pending(self) -> bool:
        """Always more to come: the operator watches the whole run."""
        return True

    def requests(self, t_run_s: float, loop: FirmwareLoop, inputs: LoopInputs) -> OperatorRequests:
        """This cycle's request, from the supervisor's state and the failsafe triggers of ``inputs``.

        The triggers are those the supervisor would see on this input
        (its frozen-encoder history is the last cycle's view).
        """
        pose_time_s, rejecting_since_s = loop.estimate.pose_watch()
        probe = SupervisorInput(inputs.now_s, inputs.drives, inputs.consecutive_overruns,
                                inputs.gcs_heartbeat_time_s, inputs.guided_setpoint_time_s, NO_REQUESTS,
                                pose_time_s=pose_time_s, pose_rejecting_since_s=rejecting_since_s)
        sup = loop.supervisor
        triggers = tuple(name for name, _ in failsafe_triggers(sup.config, probe, require_closed_loop=True,
                                                                encoder_frozen_s=sup.encoder_frozen_s))
        request = self.decide(inputs.now_s, sup.state, triggers, inputs.drives)
        return NO_REQUESTS if request is None else request
