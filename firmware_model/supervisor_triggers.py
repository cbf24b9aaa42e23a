"""The supervisor's failsafe triggers and pre-arm checks, evaluated against one cycle's input.

Each trigger has a stable name (``heartbeat_lost_left``, ``overruns``, ...;
they appear in ``SupervisorOutput.triggers`` and ``Event.triggers``) and a
human-readable detail; the limits are
:class:`~firmware_model.failsafe_config.FailsafeConfig`, where ``None`` /
``False`` switches a trigger off. The checks are tables of ``(name, check)``
pairs, evaluated in their order: :data:`DRIVE_CHECKS` per drive,
:data:`BUS_CHECKS` (a second master, a duplicate node id) and
:data:`ROBOT_CHECKS` (overruns, battery, GCS link) and :data:`POSE_CHECKS`
(the external pose, with ``[localisation]`` on: failsafes with ``pose_action =
"hold"``, warnings with ``"continue"``, :func:`pose_warnings`);
:func:`failsafe_triggers` runs them all, :func:`prearm_failures` adds what
arming needs besides.
The checks a setting switches off (:data:`SWITCHES`) are left out once per
configuration (:func:`active_checks`, what the supervisor runs every cycle),
not tested and skipped every cycle.
:class:`FrozenEncoderWatch` keeps the history behind ``encoder_frozen_<side>``.
Pure: time is an argument. The table of triggers is in ``docs/supervisor.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from firmware_model.failsafe_config import ENCODER_FROZEN_EPSILON_RAD, FailsafeConfig
from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, DriveFeedback
from firmware_model.supervisor_io import SIDES, SupervisorInput

_isfinite = math.isfinite

Trigger = tuple[str, str]
"""A failsafe trigger: (stable name such as ``heartbeat_lost_left``, human-readable detail)."""


def stale(now_s: float, time_s: float | None, timeout_s: float) -> bool:
    """Older than ``timeout_s``, never seen, or not comparable (NaN) reads as stale."""
    return time_s is None or not (now_s - time_s <= timeout_s)


def beyond(value: float, limit: float, *, below: bool = False, equal_counts: bool = False,
           decimals: int = 3) -> str:
    """``value`` with the fewest decimals (``decimals`` at least) that show it beyond ``limit``.

    ``0.3504`` against a limit of ``0.35`` reads ``0.3504``, not ``0.350``
    (which reads as if the limit held). ``below``: beyond means under the
    limit; ``equal_counts``: reaching the limit is enough (a ``>=`` check),
    so the limit's own digits do. NaN reads ``nan``.
    """
    sign = -1.0 if below else 1.0
    text = f"{value:.{decimals}f}"
    for places in range(decimals, 10):
        text = f"{value:.{places}f}"
        over = sign * (float(text) - limit)
        if not math.isfinite(value) or over > 0.0 or (equal_counts and over >= 0.0):
            return text
    return repr(value)


def _age_over(now_s: float, time_s: float | None, limit_s: float) -> str:
    """``0.3504 s old, over the 0.35 s limit``, or ``never received``."""
    if time_s is None:
        return "never received"
    return f"{beyond(now_s - time_s, limit_s)} s old, over the {limit_s:g} s limit"


class FrozenEncoderWatch:
    """How long each wheel angle has stood still while the wheel was commanded to turn.

    The history behind ``encoder_frozen_<side>``: per drive, the cycle time
    at which the wheel angle last changed (by at least
    :data:`~firmware_model.failsafe_config.ENCODER_FROZEN_EPSILON_RAD`
    from the angle at the previous change, so a slow creep still adds up),
    and the time since which the streamed command has stayed above the
    threshold in magnitude. A command first seen above it in a cycle counts
    from the previous cycle, when it was sent. Pure: time is an argument.
    """

    def __init__(self) -> None:
        self._angle_rad = [math.nan, math.nan]
        self._changed_s: list[float | None] = [None, None]
        self._cmd_since_s: list[float | None] = [None, None]
        self._prev_now_s: float | None = None
        self._frozen_s = (0.0, 0.0)

    @property
    def frozen_s(self) -> tuple[float, float]:
        """(left, right) durations as of the last :meth:`update` (0 when not frozen)."""
        return self._frozen_s

    def update(self, now_s: float, drives: tuple[DriveFeedback, DriveFeedback],
               commanded_radps: tuple[float, float] | None, min_cmd_radps: float) -> tuple[float, float]:
        """Take one cycle's angles and command; return the (left, right) frozen durations.

        A duration is the time over which the angle has not changed although
        every command streamed meanwhile exceeded ``min_cmd_radps`` in
        magnitude; 0 when the command is below the threshold, unknown or not
        finite. A non-finite angle counts as a change (no evidence of a
        freeze; ``encoder_invalid_<side>`` covers it); a non-finite time
        gives zeros and leaves the history as it was.
        """
        if not math.isfinite(now_s):
            self._frozen_s = (0.0, 0.0)
            return self._frozen_s
        out = [0.0, 0.0]
        for i, fb in enumerate(drives):
            angle = fb.wheel_angle_rad
            changed_s = self._changed_s[i]
            if changed_s is None or not abs(angle - self._angle_rad[i]) < ENCODER_FROZEN_EPSILON_RAD:
                self._angle_rad[i] = angle
                self._changed_s[i] = changed_s = now_s
            cmd = math.nan if commanded_radps is None else commanded_radps[i]
            if abs(cmd) > min_cmd_radps:  # False for NaN
                if self._cmd_since_s[i] is None:
                    self._cmd_since_s[i] = now_s if self._prev_now_s is None else self._prev_now_s
                since = self._cmd_since_s[i]
                assert since is not None
                out[i] = max(0.0, now_s - max(changed_s, since))
            else:
                self._cmd_since_s[i] = None
        self._prev_now_s = now_s
        self._frozen_s = (out[0], out[1])
        return self._frozen_s


class DriveView(NamedTuple):
    """One drive as a per-drive check sees it in one cycle (read by name only).

    A ``NamedTuple``, not a frozen dataclass: two are built every cycle, and
    a frozen dataclass's ``__init__`` costs several times as much.
    """

    config: FailsafeConfig
    now_s: float
    side: str
    feedback: DriveFeedback
    #: How long this wheel angle has stood still under a command (:attr:`FrozenEncoderWatch.frozen_s`).
    frozen_s: float = 0.0
    #: Drives must be in CLOSED_LOOP_CONTROL (true while armed, false while arming).
    require_closed_loop: bool = False


DriveCheck = Callable[[DriveView], str | None]
"""A per-drive check: the detail of its trigger, or ``None`` when clear or disabled."""

RobotCheck = Callable[[FailsafeConfig, SupervisorInput], str | None]
"""A check of the whole robot's input: the detail of its trigger, or ``None``."""


# The checks below test "not stale" inline (stale()'s comparison, NaN included: a NaN age is stale),
# and the bus checks "seen within the window" (a NaN age reads as recent): they run for both drives
# every cycle.

def _heartbeat_lost(d: DriveView) -> str | None:
    hb, t = d.config.heartbeat_timeout_s, d.feedback.heartbeat_time_s
    if hb is None or (t is not None and d.now_s - t <= hb):
        return None
    return f"{d.side} drive heartbeat {_age_over(d.now_s, t, hb)}"


def _encoder_is_stale(d: DriveView) -> bool:
    enc, t = d.config.encoder_timeout_s, d.feedback.encoder_time_s
    return enc is not None and (t is None or not d.now_s - t <= enc)


def _encoder_stale(d: DriveView) -> str | None:
    if not _encoder_is_stale(d):
        return None
    assert d.config.encoder_timeout_s is not None  # _encoder_is_stale: on
    return f"{d.side} encoder estimates {_age_over(d.now_s, d.feedback.encoder_time_s, d.config.encoder_timeout_s)}"


def _encoder_frozen(d: DriveView) -> str | None:
    """Not while stale: estimates that stopped coming are stale, not frozen."""
    limit = d.config.encoder_frozen_timeout_s
    # 1e-9 s: a duration of whole periods equal to the limit trips whatever the rounding.
    if limit is None or not d.frozen_s >= limit - 1e-9 or _encoder_is_stale(d):
        return None
    return (f"{d.side} wheel angle unchanged for {beyond(d.frozen_s, limit - 1e-9, equal_counts=True)} s while "
            f"commanded above {d.config.encoder_frozen_min_cmd_radps:g} rad/s, at or over the {limit:g} s limit")


def _encoder_invalid(d: DriveView) -> str | None:
    """Always on: no setting makes a NaN estimate usable."""
    fb = d.feedback
    if _isfinite(fb.wheel_angle_rad) and _isfinite(fb.wheel_speed_radps):
        return None
    return f"{d.side} encoder estimates are not finite"


def _drive_error(d: DriveView) -> str | None:
    if not d.config.drive_fault_check or d.feedback.axis_error == 0:
        return None
    return f"{d.side} drive reports error 0x{d.feedback.axis_error:X}"


def _drive_not_closed_loop(d: DriveView) -> str | None:
    state = d.feedback.axis_state
    if not (d.config.drive_fault_check and d.require_closed_loop) or state == AXIS_STATE_CLOSED_LOOP_CONTROL:
        return None
    return f"{d.side} drive in axis state {state}, not CLOSED_LOOP_CONTROL"


#: Per-drive triggers, ``<name>_<side>``, in the order reported for each drive.
DRIVE_CHECKS: tuple[tuple[str, DriveCheck], ...] = (
    ("heartbeat_lost", _heartbeat_lost),
    ("encoder_stale", _encoder_stale),
    ("encoder_frozen", _encoder_frozen),
    ("encoder_invalid", _encoder_invalid),
    ("drive_error", _drive_error),
    ("drive_not_closed_loop", _drive_not_closed_loop),
)


def _ago(now_s: float, time_s: float | None) -> str:
    return "never" if time_s is None else f"{now_s - time_s:.3f} s ago"


def _second_master(d: DriveView) -> str | None:
    window, t = d.config.second_master_window_s, d.feedback.foreign_command_time_s
    if window is None or t is None or d.now_s - t > window:  # not seen within the window
        return None
    return (f"{d.side} drive received a command this controller did not send "
            f"{_ago(d.now_s, t)} (window {window} s): another master on the bus")


def _duplicate_node(d: DriveView) -> str | None:
    window, t = d.config.duplicate_node_window_s, d.feedback.duplicate_node_time_s
    if window is None or t is None or d.now_s - t > window:  # not seen within the window
        return None
    return (f"{d.side} drive's node id answered at more than 1.5x its heartbeat rate "
            f"{_ago(d.now_s, t)} (window {window} s): two drives on one node id")


#: Bus-integrity triggers, ``<name>_<side>``: each check for both drives before the next check.
BUS_CHECKS: tuple[tuple[str, DriveCheck], ...] = (
    ("second_master", _second_master),
    ("duplicate_node", _duplicate_node),
)


def _overruns(config: FailsafeConfig, inp: SupervisorInput) -> str | None:
    limit = config.max_consecutive_overruns
    if limit is None or not inp.consecutive_overruns > limit:
        return None
    return f"{inp.consecutive_overruns} consecutive overruns, over the limit of {limit}"


def _battery_low(config: FailsafeConfig, inp: SupervisorInput) -> str | None:
    low = config.battery_low_v
    if low is None:
        return None
    volts = [fb.bus_voltage_v for fb in inp.drives if fb.bus_voltage_v is not None]
    if not volts:
        return "no bus voltage reading"
    if all(v >= low for v in volts):  # NaN compares false: reads as low
        return None
    return f"bus voltage {beyond(min(volts), low, below=True, decimals=2)} V, under the {low:g} V limit"


def _gcs_lost(config: FailsafeConfig, inp: SupervisorInput) -> str | None:
    t = inp.gcs_heartbeat_time_s
    if not config.gcs_required or not stale(inp.now_s, t, config.gcs_timeout_s):
        return None
    return f"GCS heartbeat {_age_over(inp.now_s, t, config.gcs_timeout_s)}"


#: Triggers of the whole robot, in the order reported (after the drives' and the bus's).
ROBOT_CHECKS: tuple[tuple[str, RobotCheck], ...] = (
    ("overruns", _overruns),
    ("battery_low", _battery_low),
    ("gcs_lost", _gcs_lost),
)


def _pose_stale(config: FailsafeConfig, inp: SupervisorInput) -> str | None:
    limit, t = config.pose_timeout_s, inp.pose_time_s
    if limit is None or t is None or not stale(inp.now_s, t, limit):
        return None
    return f"no external pose for {inp.now_s - t:.3f} s (limit {limit} s)"


def _pose_rejected(config: FailsafeConfig, inp: SupervisorInput) -> str | None:
    limit, since = config.pose_rejected_timeout_s, inp.pose_rejecting_since_s
    if limit is None or since is None or inp.pose_time_s is None or not stale(inp.now_s, since, limit):
        return None
    return f"every external pose refused by the fusion for {inp.now_s - since:.3f} s (limit {limit} s)"


#: The external pose's triggers (``[localisation]`` on; silent without it), in the order reported:
#: failsafe triggers with ``pose_action = "hold"``, warnings (:func:`pose_warnings`) with ``"continue"``.
POSE_CHECKS: tuple[tuple[str, RobotCheck], ...] = (
    ("pose_source_stale", _pose_stale),
    ("pose_rejected", _pose_rejected),
)
POSE_TRIGGERS = frozenset(name for name, _ in POSE_CHECKS)


def pose_triggers(config: FailsafeConfig, inp: SupervisorInput) -> list[Trigger]:
    """The external pose's active triggers, whatever their action."""
    return [(name, detail) for name, check in POSE_CHECKS if (detail := check(config, inp)) is not None]


def pose_warnings(config: FailsafeConfig, inp: SupervisorInput) -> list[Trigger]:
    """The pose triggers active now when their action is ``continue`` (else none: they are failsafes)."""
    return pose_triggers(config, inp) if config.pose_action == "continue" else []


#: The checks a setting switches off: name -> whether it is on in a configuration. Read once per
#: configuration (:func:`active_checks`); a check not named here is always evaluated.
SWITCHES: dict[str, Callable[[FailsafeConfig], bool]] = {
    "heartbeat_lost": lambda c: c.heartbeat_timeout_s is not None,
    "encoder_stale": lambda c: c.encoder_timeout_s is not None,
    "encoder_frozen": lambda c: c.encoder_frozen_timeout_s is not None,
    "drive_error": lambda c: c.drive_fault_check,
    "drive_not_closed_loop": lambda c: c.drive_fault_check,
    "second_master": lambda c: c.second_master_window_s is not None,
    "duplicate_node": lambda c: c.duplicate_node_window_s is not None,
    "overruns": lambda c: c.max_consecutive_overruns is not None,
    "battery_low": lambda c: c.battery_low_v is not None,
    "gcs_lost": lambda c: c.gcs_required,
}


class ActiveChecks(NamedTuple):
    """The rows of :data:`DRIVE_CHECKS`, :data:`BUS_CHECKS` and :data:`ROBOT_CHECKS` a configuration has on."""

    drive: tuple[tuple[str, DriveCheck], ...]
    bus: tuple[tuple[str, DriveCheck], ...]
    robot: tuple[tuple[str, RobotCheck], ...]


def active_checks(config: FailsafeConfig) -> ActiveChecks:
    """The checks ``config`` has on (:data:`SWITCHES`), in their tables' order: work done once per configuration."""
    def on(name: str) -> bool:
        switch = SWITCHES.get(name)
        return switch is None or bool(switch(config))

    return ActiveChecks(tuple(r for r in DRIVE_CHECKS if on(r[0])), tuple(r for r in BUS_CHECKS if on(r[0])),
                        tuple(r for r in ROBOT_CHECKS if on(r[0])))


def _views(config: FailsafeConfig, inp: SupervisorInput, require_closed_loop: bool,
           encoder_frozen_s: tuple[float, float]) -> list[DriveView]:
    now = inp.now_s
    return [DriveView(config, now, side, fb, frozen, require_closed_loop)
            for side, fb, frozen in zip(SIDES, inp.drives, encoder_frozen_s, strict=False)]


def failsafe_triggers(config: FailsafeConfig, inp: SupervisorInput, *,
                      require_closed_loop: bool,
                      encoder_frozen_s: tuple[float, float] = (0.0, 0.0),
                      checks: ActiveChecks | None = None) -> list[Trigger]:
    """Evaluate every failsafe trigger against one cycle's input.

    Parameters
    ----------
    config
        Trigger limits; a disabled trigger (``None`` / ``False``) is skipped.
    inp
        This cycle's input.
    require_closed_loop
        Also flag drives not in CLOSED_LOOP_CONTROL (true while armed, false
        while arming).
    encoder_frozen_s
        How long each (left, right) wheel angle has stood still under a
        command above ``encoder_frozen_min_cmd_radps``
        (:attr:`FrozenEncoderWatch.frozen_s`); zeros (the default) never
        trigger ``encoder_frozen_<side>``.
    checks
        :func:`active_checks` of ``config``, computed once by a caller that
        runs every cycle; ``None``: computed here.

    Returns
    -------
    list of Trigger
        Active triggers in a fixed order: :data:`DRIVE_CHECKS` per drive,
        left first; then :data:`BUS_CHECKS` (:func:`bus_integrity_triggers`);
        then :data:`ROBOT_CHECKS` (overruns, battery, GCS); then, when
        ``pose_action`` is ``hold``, :data:`POSE_CHECKS` (external pose
        stale, refused). Empty when all is well.

    Notes
    -----
    Non-finite wheel estimates (``encoder_invalid_<side>``) always trigger:
    that check has no parameter because no setting makes NaN usable.
    ``encoder_frozen_<side>`` is not reported while ``encoder_stale_<side>``
    is: estimates that stopped coming are stale, not frozen.
    """
    # One view per drive for this cycle, shared by the drive and the bus checks (the bus checks read
    # neither the frozen time nor the closed-loop requirement).
    active = checks if checks is not None else active_checks(config)
    views = _views(config, inp, require_closed_loop, encoder_frozen_s)
    out: list[Trigger] = [(f"{name}_{d.side}", detail)
                          for d in views for name, check in active.drive if (detail := check(d)) is not None]
    out.extend(_bus_triggers(views, active.bus))
    out.extend((name, detail) for name, check in active.robot if (detail := check(config, inp)) is not None)
    if config.pose_action == "hold":
        out.extend(pose_triggers(config, inp))
    return out


def bus_integrity_triggers(config: FailsafeConfig, inp: SupervisorInput) -> list[Trigger]:
    """``second_master_<side>`` then ``duplicate_node_<side>``, left first, when enabled.

    Another controller's motion commands to our drives, and two drives on one
    node id, each make the wheels obey more than one source: recent evidence
    of either (within its window) is a trigger.
    """
    return _bus_triggers(_views(config, inp, False, (0.0, 0.0)), BUS_CHECKS)


def _bus_triggers(views: list[DriveView], rows: tuple[tuple[str, DriveCheck], ...]) -> list[Trigger]:
    return [(f"{name}_{d.side}", detail)
            for name, check in rows for d in views if (detail := check(d)) is not None]


def prearm_failures(config: FailsafeConfig, inp: SupervisorInput) -> list[str]:
    """Reasons arming must be refused now; empty when arming may start.

    Both drives must have sent a heartbeat (fresh, when the heartbeat
    trigger is on) with no error word, and every enabled trigger must be
    clear (encoder freshness, overruns, bus voltage, GCS link).
    """
    reasons: list[str] = []
    reported: set[str] = set()
    for side, fb in zip(SIDES, inp.drives, strict=False):
        reported.add(f"drive_error_{side}")
        if fb.heartbeat_time_s is None:
            reasons.append(f"no heartbeat from {side} drive")
            reported.add(f"heartbeat_lost_{side}")
        if fb.axis_error != 0:
            reasons.append(f"{side} drive reports error 0x{fb.axis_error:X} (disarm clears drive errors)")
    reasons.extend(detail for name, detail in failsafe_triggers(config, inp, require_closed_loop=False)
                   if name not in reported)
    return reasons
