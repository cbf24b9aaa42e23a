"""What crosses the supervisor's door each cycle: states, modes, requests, inputs, outputs.

The vocabulary shared by the state machine (:mod:`firmware_model.supervisor`),
its triggers (:mod:`firmware_model.supervisor_triggers`), the wheel command
(:mod:`firmware_model.supervisor_motion`) and the loop and links that read
them: the :class:`State` and the operator's :class:`Mode`, the one-shot
:class:`OperatorRequests`, the frozen :class:`SupervisorInput` the loop hands
over each cycle and the :class:`SupervisorOutput` it gets back (the
:class:`DriveAction`, the :class:`Motion`, the triggers and the
:class:`Event` records). Tabulated in ``docs/supervisor.md``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from firmware_model.feedback import DriveFeedback
from firmware_model.records import fast_init

SIDES = ("left", "right")


class State(enum.Enum):
    """Supervisor state."""

    DISARMED = "DISARMED"
    ARMING = "ARMING"
    HOLD = "HOLD"
    AUTO = "AUTO"
    GUIDED = "GUIDED"
    FAILSAFE = "FAILSAFE"
    ESTOP = "ESTOP"


ARMED_STATES = frozenset({State.HOLD, State.AUTO, State.GUIDED, State.FAILSAFE})


class Mode(enum.Enum):
    """A mode the operator may command (the armed states an operator can pick)."""

    HOLD = "HOLD"
    AUTO = "AUTO"
    GUIDED = "GUIDED"

    @property
    def state(self) -> State:
        """The supervisor state of this mode."""
        return State(self.value)


class DriveAction(enum.Enum):
    """What the loop sends to the drives this cycle.

    NONE: nothing. REQUEST_ARM: the arming sequence, once, to each drive
    (Clear_Errors, Set_Controller_Mode(VELOCITY, ...), [Set_Limits],
    Set_Axis_State(CLOSED_LOOP_CONTROL): ``link.odrive.pair.DrivePair.arm``),
    stamping ``DriveFeedback.arm_request_time_s`` with a time >= this
    cycle's ``now_s``; the cycle's :class:`Motion` is ZERO. STREAM:
    Set_Input_Vel to each drive (see :class:`Motion`). DISARM:
    Set_Axis_State(IDLE) to each drive. ESTOP: Estop to each drive.
    CLEAR_ERRORS: Clear_Errors to each drive.
    """

    NONE = "NONE"
    REQUEST_ARM = "REQUEST_ARM"
    STREAM = "STREAM"
    DISARM = "DISARM"
    ESTOP = "ESTOP"
    CLEAR_ERRORS = "CLEAR_ERRORS"


class Motion(enum.Enum):
    """Where the wheel command comes from (see :func:`~firmware_model.supervisor_motion.wheel_command`).

    NONE: no setpoint is sent. ZERO: exactly zero. DECELERATE: the previous
    command ramped towards zero within the wheel acceleration limit.
    FOLLOW: the controller's output.
    """

    NONE = "NONE"
    ZERO = "ZERO"
    DECELERATE = "DECELERATE"
    FOLLOW = "FOLLOW"


@dataclass(frozen=True, slots=True)
class OperatorRequests:
    """Operator requests that arrived this cycle (one-shot)."""

    arm: bool = False
    disarm: bool = False
    mode: Mode | None = None
    estop: bool = False
    estop_reset: bool = False


NO_REQUESTS = OperatorRequests()


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class CycleInputs:
    """What one cycle takes in, without blocking, before anything is computed.

    Declared once for the two records built from it:
    :class:`SupervisorInput` adds the command streamed since the previous
    cycle, the loop's :class:`~firmware_model.loop.LoopInputs` adds the
    GUIDED setpoint. Both keep these fields first, in this order.

    Attributes
    ----------
    now_s
        This cycle's time, on the same time base as every time below.
    drives
        Feedback of the (left, right) drives.
    consecutive_overruns
        Slots skipped by the overruns in a row up to this cycle (a cycle that
        followed a stall of k slots adds k).
    gcs_heartbeat_time_s
        Receive time of the newest ground-station heartbeat, ``None`` if none.
    guided_setpoint_time_s
        Receive time of the newest guided setpoint, ``None`` if none.
    requests
        Operator requests that arrived this cycle.
    """

    now_s: float
    drives: tuple[DriveFeedback, DriveFeedback]
    consecutive_overruns: int = 0
    gcs_heartbeat_time_s: float | None = None
    guided_setpoint_time_s: float | None = None
    requests: OperatorRequests = NO_REQUESTS


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class SupervisorInput(CycleInputs):
    """Everything the supervisor reads in one cycle: :class:`CycleInputs`, then the command streamed.

    ``SupervisorInput(now_s, drives, consecutive_overruns,
    gcs_heartbeat_time_s, guided_setpoint_time_s, requests, commanded_radps,
    guided_position_target)``.

    Attributes
    ----------
    commanded_radps
        The (left, right) wheel speed streamed to the drives since the
        previous cycle (the loop's previous command; (0, 0) after a cycle
        with none). ``None``: not known, and ``encoder_frozen_<side>``
        cannot fire.
    guided_position_target
        The newest guided setpoint is a position target: it stands until
        reached or replaced and never times out (as in ArduPilot Rover); a
        velocity or turn-rate setpoint times out after ``guided_timeout_s``.
    pose_time_s
        With ``[localisation]`` on: when the newest external pose was
        received (before the first, the first cycle's time, so the timeout
        counts from the start); ``None``: fusion off, the pose triggers
        cannot fire.
    pose_rejecting_since_s
        Since when every external pose received was refused by the fusion;
        ``None``: the newest was fused (or none came).
    """

    commanded_radps: tuple[float, float] | None = None
    guided_position_target: bool = False
    pose_time_s: float | None = None
    pose_rejecting_since_s: float | None = None


@dataclass(frozen=True, slots=True)
class Event:
    """One transition, or a refused request / notice (then ``from_state is to_state``).

    ``triggers`` are the stable names of the failsafe triggers behind it
    (``heartbeat_lost_right``), ``details`` their figures in the same order
    (``right drive heartbeat 0.3504 s old, over the 0.35 s limit``): the
    reason is built from the details, the console prints each pair.
    """

    time_s: float
    from_state: State
    to_state: State
    reason: str
    triggers: tuple[str, ...] = ()
    details: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, object]:
        """The record as it appears in the run report under ``events``."""
        return {"time_s": self.time_s, "from": self.from_state.value, "to": self.to_state.value,
                "reason": self.reason, "triggers": list(self.triggers)}


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class SupervisorOutput:
    """The supervisor's decision for one cycle."""

    state: State
    drive_action: DriveAction
    motion: Motion
    triggers: tuple[str, ...] = ()
    events: tuple[Event, ...] = ()

    @property
    def armed(self) -> bool:
        """The drives are (meant to be) in closed loop: HOLD, AUTO, GUIDED or FAILSAFE."""
        return self.state in ARMED_STATES
