"""A run's outputs read for the fault campaign: what its events, operator requests, truth and counters say.

The failsafes after a fault (:func:`failsafe_events`), motion no operator
asked for (:func:`self_resumes`), the operator's requests to move
(:func:`motion_requests`), when the wheels stopped (:func:`stop_time`) and
how fast they could (:func:`stop_decel_radps2`), the entry into AUTO and the
tracking after it, how often a fault was counted (:func:`fault_count`), and
``truth.csv`` (:func:`read_truth`). Shared by the simulated cases
(:mod:`hil_sim.campaign.context`) and the process cases.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from hil_sim.campaign.cases import ZERO_RADPS
from hil_sim.run_config import RunConfig

_MOVING_STATES = ("HOLD", "AUTO", "GUIDED")
_STOPPED_STATES = ("FAILSAFE", "DISARMED", "ESTOP")
_MOTION_ENTRIES = ("ARMING", "AUTO", "GUIDED")

Truth = Sequence[tuple[float, ...]]  # (t_s, x1, x2, theta, wheel_left, wheel_right)


def failsafe_events(events: Sequence[dict[str, Any]], after_s: float = -math.inf) -> list[dict[str, Any]]:
    """Supervisor failsafes (from a moving state, reason ``failsafe...``) at or after ``after_s``."""
    return [e for e in events if e["from"] in _MOVING_STATES and e["to"] in _STOPPED_STATES
            and str(e["reason"]).startswith("failsafe") and e["time_s"] >= after_s - 1e-9]


def self_resumes(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Transitions into motion (ARMING, AUTO, GUIDED) that no operator request started."""
    return [e for e in events if e["to"] in _MOTION_ENTRIES and e["from"] != e["to"]
            and not str(e["reason"]).startswith(("operator", "armed:"))]


def motion_requests(actions: Sequence[dict[str, Any]], after_s: float) -> list[float]:
    """Times of operator requests that can start motion (arm, AUTO) after ``after_s``."""
    return [float(a["time_s"]) for a in actions if a["time_s"] > after_s + 1e-9
            and str(a["request"]).startswith(("arm", "mode AUTO"))]


def stop_time(truth: Truth, t_ref: float, t_until: float) -> tuple[float | None, float]:
    """``(t_zero, w_max)``: when the wheels reached zero for good before ``t_until``, and the peak on the way.

    ``t_zero`` is ``None`` when they were still turning at the last sample before ``t_until``.
    """
    window = [row for row in truth if t_ref - 1e-9 <= row[0] < t_until]
    if not window:
        return None, math.nan
    last_moving = None
    for i, row in enumerate(window):
        if abs(row[4]) >= ZERO_RADPS or abs(row[5]) >= ZERO_RADPS:
            last_moving = i
    if last_moving is None:
        return window[0][0], max(abs(window[0][4]), abs(window[0][5]))
    if last_moving == len(window) - 1:
        return None, max(max(abs(r[4]), abs(r[5])) for r in window)
    w_max = max(max(abs(r[4]), abs(r[5])) for r in window[:last_moving + 1])
    return window[last_moving + 1][0], w_max


def stop_decel_radps2(config: RunConfig) -> float:
    """The slower of the controller's stop ramp and the drive's coast-down, rad/s^2 at the wheel."""
    ramp = config.robot.max_wheel_accel_radps2
    coast = config.emulator.idle_decel_turns_per_s2
    rates = [r for r in (ramp, None if coast is None else coast * 2.0 * math.pi / config.drives.gear_ratio)
             if r is not None]
    return min(rates) if rates else math.inf


def first_auto_entry(events: Sequence[dict[str, Any]], *, after_s: float = -math.inf) -> float | None:
    """Time of the first transition into AUTO (from another state) after ``after_s``; ``None`` if none."""
    autos = [e for e in events if e["to"] == "AUTO" and e["from"] != "AUTO" and e["time_s"] > after_s]
    t_auto: float | None = autos[0]["time_s"] if autos else None
    return t_auto


def tracked_s_after(trace: Sequence[dict[str, str]], t_s: float | None, period_s: float) -> float:
    """Seconds of path tracking (trace rows with a reference step) from ``t_s`` on; 0 when ``t_s`` is ``None``."""
    if t_s is None:
        return 0.0
    return period_s * sum(1 for r in trace if float(r["t_s"]) >= t_s and int(r["ref_k"]) >= 0)


def fault_count(name: str, counts: dict[str, Any]) -> int:
    """How many times the report counted the injected fault ``name`` (see ``Case.counted``)."""
    if name == "gcs_suppressed":
        return int((counts.get("gcs") or {}).get("heartbeats_suppressed", 0))
    if name == "injected_overruns":
        return int(counts.get("injected_overruns") or 0)
    if name == "write_errors":  # both files on a full disk: the fewer of their counts
        can = counts.get("can") or {}
        return min(int(can.get("log_write_errors", 0)), int(counts.get("trace_write_errors") or 0))
    if name == "commands_not_in_control":
        return int(((counts.get("gcs") or {}).get("second_station") or {}).get(name, 0))
    if name.startswith("pose_"):  # the emulated pose source's own counts
        return int((counts.get("emulated_pose") or {}).get(name.removeprefix("pose_"), 0))
    emu = counts.get("emulator_faults") or {}
    if name in emu:
        return int(emu[name])
    bus = counts.get("faulty_bus") or {}
    return int(bus.get(f"tx_{name}", 0)) + int(bus.get(f"rx_{name}", 0))


def read_truth(path: str) -> list[tuple[float, ...]]:
    """``truth.csv`` rows as float tuples (empty when the file is missing)."""
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()[1:]
    except OSError:
        return []
    out: list[tuple[float, ...]] = []
    for line in lines:
        parts = line.split(",")
        if len(parts) == 6:
            out.append(tuple(float(p) for p in parts))
    return out


def peak_second_difference(trace: Sequence[dict[str, str]], after_s: float) -> float:
    """The largest ``|c[k+1] - 2 c[k] + c[k-1]|`` of either wheel command (rad/s) in the rows from ``after_s``.

    Rows without a command (NaN) break the sequence; 0 when there is none.
    """
    peak = 0.0
    for side in ("wheel_left_cmd_radps", "wheel_right_cmd_radps"):
        values = [float(r[side]) for r in trace if float(r["t_s"]) >= after_s - 1e-9]
        for a, b, c in zip(values, values[1:], values[2:], strict=False):
            d = abs(a - 2.0 * b + c)
            if math.isfinite(d):
                peak = max(peak, d)
    return peak
