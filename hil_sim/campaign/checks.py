"""The checks of a fault campaign's row: :data:`CHECKS`, ``(name, check)`` pairs in the order reported.

A check reads a :class:`~hil_sim.campaign.context.CaseContext` and says
``True`` / ``False``, or ``None`` when it does not apply to the case;
:func:`run_checks` keeps the verdicts of those that apply.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from hil_sim.campaign.cases import LANE_HALF_WIDTH_M, SMOOTH_FACTOR
from hil_sim.campaign.context import CaseContext

Check = Callable[[CaseContext], bool | None]


def _no_crash(c: CaseContext) -> bool | None:
    """Every row: nothing escaped the run, and it left a report."""
    return not c.crashed and c.report is not None


def _logs_intact(c: CaseContext) -> bool | None:
    """Every row: there are log checks and each passed."""
    logs = c.log_checks
    return bool(logs) and all(v.get("ok") for v in logs.values())


def _no_unrequested_motion(c: CaseContext) -> bool | None:
    """Every row: nothing moved the robot that the operator did not ask for."""
    return not c.unrequested_resumes


def _fault_counted(c: CaseContext) -> bool | None:
    """Cases with ``Case.counted``: the report counted the fault at least the minimum times."""
    if c.counted_faults is None or c.counted_minimum is None:
        return None
    return c.counted_faults >= c.counted_minimum


def _no_failsafe(c: CaseContext) -> bool | None:
    """``tolerate``: no failsafe and no trip of the drives' watchdog in the whole run."""
    if c.response != "tolerate":
        return None
    return c.failsafe_count == 0 and c.watchdog_trips == 0


def _completes(c: CaseContext) -> bool | None:
    """``tolerate``: the path was completed."""
    return c.completed if c.response == "tolerate" else None


def _only_allowed_triggers(c: CaseContext) -> bool | None:
    """``may_stop`` with failsafes after the fault: each fired only allowed triggers."""
    allowed = c.expected_triggers
    if c.response != "may_stop" or not allowed or not c.failsafes_after_fault:
        return None
    return all(all(t.startswith(allowed) for t in e["triggers"]) for e in c.failsafes_after_fault)


def _expected_trigger(c: CaseContext) -> bool | None:
    """Other responses with named triggers and a failsafe: the first one fired one of them."""
    allowed, first = c.expected_triggers, c.first_failsafe
    if c.response == "may_stop" or not allowed or first is None:
        return None
    return any(t.startswith(allowed) for t in first["triggers"])


def _failsafe_fired(c: CaseContext) -> bool | None:
    """Simulated ``stop`` cases with a fault instant: a failsafe fired after it."""
    return c.first_failsafe is not None if c.judges_detection else None


def _detected_in_time(c: CaseContext) -> bool | None:
    """The same, when it fired and a timeout is named: within that timeout + 2T."""
    first, t_fault, detect = c.first_failsafe, c.t_fault_s, c.detect_timeout_s
    if not c.judges_detection or first is None or t_fault is None or detect is None:
        return None
    return bool(first["time_s"] - t_fault <= detect + 2 * c.period_s + 1e-9)


def _stopped_in_time(c: CaseContext) -> bool | None:
    """Cases judged on a stop: zero wheel speed within the physical bound."""
    return None if c.stop is None else c.stop["within_physical_bound"]


def _resumed_on_command(c: CaseContext) -> bool | None:
    """Cases judged on a stop: AUTO again afterwards, and at least 1 s of tracking from it."""
    if c.resume is None:
        return None
    return c.resume["auto_s"] is not None and c.resume["tracked_s_after"] >= 1.0


def _prefix_identical(c: CaseContext) -> bool | None:
    """Cases with a baseline and a fault instant: the trace equals the baseline's before it."""
    return c.prefix_identical


def _trace_identical(c: CaseContext) -> bool | None:
    """Cases marked ``identical``: the whole trace equals the baseline's."""
    return c.identical


def _wheels_as_baseline(c: CaseContext) -> bool | None:
    """Cases with files on a full disk: the emulated wheels (``truth.csv``) did exactly as in the baseline."""
    if c.case is None or not c.case.full_disk or c.baseline is None:
        return None
    base = c.baseline.get("truth") or []
    return bool(c.truth) and list(c.truth) == list(base)


def _first_station_kept_control(c: CaseContext) -> bool | None:
    """Cases with a second ground station: the one that armed is still in control at the end."""
    if c.case is None or c.case.second_gcs is None:
        return None
    second = (c.result.get("gcs") or {}).get("second_station") or {}
    holder = second.get("in_control_at_end")
    return holder is not None and tuple(holder) == (255, 190)


def _wheel_limit_held(c: CaseContext) -> bool | None:
    """Cases with a second ground station: commanded and emulated wheel speeds within the limit, which stands."""
    if c.case is None or c.case.second_gcs is None:
        return None
    limit = c.config.robot.max_wheel_speed_radps
    report = c.report or {}
    peak = (report.get("limits") or {}).get("peak_wheel_speed_radps")
    ended = ((report.get("config") or {}).get("robot") or {}).get("max_wheel_speed_radps")
    wheels = max((max(abs(r[4]), abs(r[5])) for r in c.truth), default=math.inf)  # the emulated wheels
    return (limit is not None and peak is not None and peak <= limit + 1e-9 and wheels <= limit
            and ended == limit)


def _within_lane(c: CaseContext) -> bool | None:
    """Other simulated ``tolerate`` cases: the cross-track error stayed inside the lane."""
    if c.baseline is None or c.case is None or c.case.identical or c.response != "tolerate" or c.is_process:
        return None
    xte = c.tracking.get("max_cross_track_error_m")
    return xte is not None and xte <= LANE_HALF_WIDTH_M


def _warned(c: CaseContext) -> bool | None:
    """Cases with ``Case.warns``: each was announced as a warning (an event that changed no state)."""
    if c.warned is None or c.case is None:
        return None
    return all(w in c.warned for w in c.case.warns)


def _smooth(c: CaseContext) -> bool | None:
    """``smooth`` cases: the wheel commands after the fault as smooth as the baseline's."""
    rough = c.command_roughness
    return None if rough is None else rough[0] <= SMOOTH_FACTOR * rough[1] + 1e-9


#: The checks of a row, in the order they are reported. ``{minimum}`` in a name is the case's
#: ``Case.counted`` minimum. A check returns ``None`` when it does not apply to the case.
CHECKS: tuple[tuple[str, Check], ...] = (
    ("no crash", _no_crash),
    ("logs intact", _logs_intact),
    ("no motion without an operator request", _no_unrequested_motion),
    ("fault counted (>= {minimum})", _fault_counted),
    ("no failsafe", _no_failsafe),
    ("completes", _completes),
    ("only allowed triggers", _only_allowed_triggers),
    ("expected trigger", _expected_trigger),
    ("failsafe fired", _failsafe_fired),
    ("detected within timeout + 2T", _detected_in_time),
    ("zero wheel speed within bound", _stopped_in_time),
    ("resumed on command", _resumed_on_command),
    ("identical to the baseline before the fault", _prefix_identical),
    ("trace identical to the baseline", _trace_identical),
    ("wheels identical to the baseline", _wheels_as_baseline),
    ("the station that armed keeps control", _first_station_kept_control),
    ("wheel limit holds (peak <= limit, limit unchanged)", _wheel_limit_held),
    (f"within the {LANE_HALF_WIDTH_M:g} m lane", _within_lane),
    ("warned, continuing on the wheels", _warned),
    (f"wheel commands as smooth as the baseline's (x{SMOOTH_FACTOR:g})", _smooth),
)


def run_checks(context: CaseContext, *, checks: Sequence[tuple[str, Check]] = CHECKS) -> dict[str, bool]:
    """The verdicts of the checks that apply to the case, by name, in table order."""
    verdicts: dict[str, bool] = {}
    for name, check in checks:
        verdict = check(context)
        if verdict is not None:
            verdicts[name.format(minimum=context.counted_minimum)] = verdict
    return verdicts
