"""One case's outputs and what its row is derived from: :class:`CaseContext`.

Each figure of a row (the failsafe after the fault, the stop and its bounds,
the resume, the comparison with the baseline) is computed once, on first
use; the checks (:mod:`hil_sim.campaign.checks`) and the row
(:func:`hil_sim.campaign.analysis.analyse`) read them. The definitions are
:mod:`hil_sim.campaign.analysis`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, TypedDict

from hil_sim.campaign.cases import Case, resolve_timeout
from hil_sim.campaign.outputs import (
    Truth,
    failsafe_events,
    fault_count,
    first_auto_entry,
    motion_requests,
    peak_second_difference,
    self_resumes,
    stop_decel_radps2,
    stop_time,
    tracked_s_after,
)
from hil_sim.run_config import RunConfig

_TRACKING_KEYS = ("rms_position_error_m", "max_position_error_m", "rms_cross_track_error_m",
                  "max_cross_track_error_m")


def tracking_of(report: dict[str, Any] | None) -> dict[str, float | None]:
    tr = (report or {}).get("tracking") or {}
    return {k: tr.get(k) for k in _TRACKING_KEYS}


def _rows_equal(a: Sequence[dict[str, str]], b: Sequence[dict[str, str]]) -> bool:
    return len(a) == len(b) and all(x == y for x, y in zip(a, b, strict=False))


def _within(latency_s: float | None, bound_s: float) -> bool:
    return latency_s is not None and latency_s <= bound_s + 1e-9


class FailsafeFigures(TypedDict):
    """The row's ``failsafe``: the first failsafe at or after the fault (times in run time, s)."""

    time_s: float
    triggers: list[str]
    reason: str
    detection_s: float | None
    detect_timeout_s: float | None
    detect_bound_s: float | None


class StopFigures(TypedDict):
    """The row's ``stop``: when the wheels reached zero after ``t_ref_s``, against both bounds."""

    t_ref_s: float
    t_zero_s: float | None
    latency_s: float | None
    w_max_radps: float
    timeout_s: float
    decel_radps2: float
    bound_issue_s: float
    bound_physical_s: float
    within_issue_bound: bool
    within_physical_bound: bool
    held_until_s: float | None


class ResumeFigures(TypedDict):
    """The row's ``resume``: the operator's request, the entry into AUTO, tracking after it."""

    commanded_s: float | None
    auto_s: float | None
    after_fault_end_s: float | None
    tracked_s_after: float


@dataclass(frozen=True, eq=False)
class CaseContext:
    """One case's outputs, and what its row is derived from (each computed once, on first use).

    Attributes
    ----------
    case
        The case, ``None`` for a baseline row.
    config
        The configuration the run had.
    result
        What :func:`~hil_sim.campaign.simrun.run_sim` returned (``campaign.json``).
    report
        The harness's ``report.json`` (``None`` when the run left none).
    trace
        ``trace.csv`` rows by column name.
    truth
        The emulator's ``truth.csv`` rows.
    baseline
        The baseline's ``report`` and ``trace`` (``None`` for a baseline row).

    Notes
    -----
    Not ``slots``: :func:`functools.cached_property` keeps its values in the
    instance ``__dict__``.
    """

    case: Case | None
    config: RunConfig
    result: dict[str, Any]
    report: dict[str, Any] | None
    trace: Sequence[dict[str, str]]
    truth: Truth
    baseline: dict[str, Any] | None

    @property
    def period_s(self) -> float:
        """The controller's period T."""
        return self.config.controller.period_s

    @property
    def response(self) -> str:
        """What the case expects (``tolerate`` for a baseline)."""
        return self.case.response if self.case is not None else "tolerate"

    @property
    def expected_triggers(self) -> tuple[str, ...]:
        """Trigger prefixes the case expects or allows (none for a baseline)."""
        return self.case.triggers if self.case is not None else ()

    @property
    def is_process(self) -> bool:
        """The case runs in wall time with processes."""
        return self.case is not None and self.case.process

    @property
    def t_fault_s(self) -> float | None:
        """The configured start of the fault window (``None``: at a rate, or a baseline)."""
        return self.case.start_s if self.case is not None else None

    @property
    def crashed(self) -> bool:
        """An exception escaped the run."""
        return bool(self.result.get("crashed"))

    @property
    def completed(self) -> bool:
        """The report says the path was completed."""
        return bool((self.report or {}).get("completed"))

    @property
    def log_checks(self) -> dict[str, Any]:
        """The run's log checks (``can.log``, ``emulator.log``, ``trace.csv``)."""
        checks: dict[str, Any] = self.result.get("log_checks", {})
        return checks

    @cached_property
    def events(self) -> list[dict[str, Any]]:
        """The supervisor's transitions."""
        events: list[dict[str, Any]] = (self.report or {}).get("events", [])
        return events

    @cached_property
    def unrequested_resumes(self) -> list[dict[str, Any]]:
        """Transitions into motion no operator request started (:func:`self_resumes`)."""
        return self_resumes(self.events)

    @cached_property
    def failsafe_count(self) -> int:
        """Failsafes during the whole run."""
        return len(failsafe_events(self.events))

    @cached_property
    def failsafes_after_fault(self) -> list[dict[str, Any]]:
        """Failsafes at or after the fault instant (all of them for a fault at a rate)."""
        return failsafe_events(self.events, self.t_fault_s if self.t_fault_s is not None else -math.inf)

    @property
    def first_failsafe(self) -> dict[str, Any] | None:
        """The first of :attr:`failsafes_after_fault`."""
        return self.failsafes_after_fault[0] if self.failsafes_after_fault else None

    @property
    def t_ref_s(self) -> float | None:
        """``t_f``: the fault instant, or for a fault at a rate the first failsafe."""
        if self.t_fault_s is None and self.first_failsafe is not None:
            t_first: float = self.first_failsafe["time_s"]
            return t_first
        return self.t_fault_s

    @cached_property
    def detect_timeout_s(self) -> float | None:
        """The timeout of the detecting mechanism (``Case.detect``)."""
        return resolve_timeout(self.case.detect, self.config, self.case) if self.case is not None else None

    @cached_property
    def stop_timeout_s(self) -> float | None:
        """The timeout of the mechanism that stops the wheels (``Case.stop_by``, else the detecting one)."""
        if self.case is not None and self.case.stop_by:
            return resolve_timeout(self.case.stop_by, self.config, self.case)
        return self.detect_timeout_s

    @property
    def judges_detection(self) -> bool:
        """A simulated-time ``stop`` case with a fault instant: the failsafe must fire, in time."""
        return self.response == "stop" and self.t_fault_s is not None and not self.is_process

    @property
    def judges_stop(self) -> bool:
        """The wheels must stop: a ``stop`` case, or a ``may_stop`` case whose failsafe fired."""
        return self.t_ref_s is not None and (
            self.response == "stop" or (self.response == "may_stop" and self.first_failsafe is not None))

    @cached_property
    def emulator(self) -> dict[str, Any]:
        """The report's emulator summary (empty when none)."""
        emu: dict[str, Any] = (self.report or {}).get("emulator", {}) or {}
        return emu

    @cached_property
    def watchdog_trips(self) -> int:
        """Trips of the drives' watchdog, both drives."""
        trips = self.emulator.get("watchdog_trips", [0, 0])
        return int(sum(trips)) if isinstance(trips, list) else int(trips or 0)

    @cached_property
    def counts(self) -> dict[str, Any]:
        """The fault and frame counters of the run (bus, faulty bus, emulator, GCS, overruns)."""
        report = self.report or {}
        counts = {"can": report.get("can"), "faulty_bus": report.get("faulty_bus"),
                  "emulator_faults": self.emulator.get("faults_injected"),
                  "emulator_frames_rejected": self.emulator.get("frames_rejected"),
                  "trace_write_errors": report.get("trace_write_errors")}
        if "emulated_pose" in report:
            counts["emulated_pose"] = report["emulated_pose"]
        counts.update({key: self.result[key] for key in ("gcs", "injected_overruns") if key in self.result})
        return counts

    @cached_property
    def counted_faults(self) -> int | None:
        """How often the injected fault was counted (``None``: the case names no counter)."""
        if self.case is None or self.case.counted is None:
            return None
        return fault_count(self.case.counted[0], self.counts)

    @property
    def counted_minimum(self) -> int | None:
        """How often the fault must have been counted."""
        return None if self.case is None or self.case.counted is None else self.case.counted[1]

    @cached_property
    def motions_after_stop(self) -> list[float]:
        """Operator requests that could start motion after ``t_f`` (the first ends the stop window)."""
        return [] if self.t_ref_s is None else motion_requests(self.result.get("operator", []), self.t_ref_s)

    @cached_property
    def stop(self) -> StopFigures | None:
        """The stop after ``t_f`` (``None`` when the case is not judged on one)."""
        t_ref = self.t_ref_s
        if t_ref is None or not self.judges_stop:
            return None
        motions = self.motions_after_stop
        t_until = motions[0] if motions else math.inf
        t_zero, w_max = stop_time(self.truth, t_ref, t_until)
        latency = None if t_zero is None else t_zero - t_ref
        timeout, decel, issue_bound, physical = _stop_bounds(self, w_max)
        return {"t_ref_s": t_ref, "t_zero_s": t_zero, "latency_s": latency, "w_max_radps": w_max,
                "timeout_s": timeout, "decel_radps2": decel,
                "bound_issue_s": issue_bound, "bound_physical_s": physical,
                "within_issue_bound": _within(latency, issue_bound),
                "within_physical_bound": _within(latency, physical),
                "held_until_s": None if not motions else t_until}

    @cached_property
    def resume(self) -> ResumeFigures | None:
        """The first entry into AUTO after the stop, and how long tracking ran from it."""
        stop = self.stop
        if stop is None:
            return None
        t_stopped = stop["t_zero_s"] if stop["t_zero_s"] is not None else stop["t_ref_s"]
        t_auto = first_auto_entry(self.events, after_s=t_stopped)
        end = self.case.fault_end_s if self.case is not None else None
        motions = self.motions_after_stop
        return {"commanded_s": motions[0] if motions else None, "auto_s": t_auto,
                "after_fault_end_s": None if t_auto is None or end is None else t_auto - end,
                "tracked_s_after": tracked_s_after(self.trace, t_auto, self.period_s)}

    @cached_property
    def tracking(self) -> dict[str, float | None]:
        """The report's tracking errors."""
        return tracking_of(self.report)

    @cached_property
    def prefix_identical(self) -> bool | None:
        """The trace before the fault equals the baseline's (``None``: no baseline or no fault instant)."""
        if self.baseline is None or self.t_fault_s is None:
            return None
        t_fault = self.t_fault_s
        before = [r for r in self.trace if float(r["t_s"]) < t_fault]
        base_before = [r for r in self.baseline.get("trace", []) if float(r["t_s"]) < t_fault]
        return _rows_equal(before, base_before)

    @cached_property
    def warned(self) -> list[str] | None:
        """The triggers announced as warnings (events that changed no state); ``None`` unless the case names some."""
        if self.case is None or not self.case.warns:
            return None
        return sorted({t for e in self.events if e["from"] == e["to"] for t in e.get("triggers", [])})

    @cached_property
    def command_roughness(self) -> tuple[float, float] | None:
        """Largest wheel-command second difference after the fault: ``(case, baseline)``; ``None`` unless judged."""
        if self.baseline is None or self.case is None or not self.case.smooth or self.t_fault_s is None:
            return None
        return (peak_second_difference(self.trace, self.t_fault_s),
                peak_second_difference(self.baseline.get("trace", []), self.t_fault_s))

    @cached_property
    def identical(self) -> bool | None:
        """The whole trace equals the baseline's (``None`` unless the case says it must)."""
        if self.baseline is None or self.case is None or not self.case.identical:
            return None
        return _rows_equal(self.trace, self.baseline.get("trace", []))


def _stop_bounds(c: CaseContext, w_max_radps: float) -> tuple[float, float, float, float]:
    """``(timeout_s, decel_radps2, bound_issue_s, bound_physical_s)`` of a stop from ``w_max_radps``."""
    timeout = 0.0 if c.t_fault_s is None else (c.stop_timeout_s or 0.0)
    decel = stop_decel_radps2(c.config)
    issue_bound = timeout + 2 * c.period_s
    physical = issue_bound + (w_max_radps / decel if math.isfinite(w_max_radps) else 0.0)
    physical += c.case.transport_delay_s if c.case is not None else 0.0
    return timeout, decel, issue_bound, physical
