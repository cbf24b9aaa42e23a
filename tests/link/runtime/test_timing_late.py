"""Late cycles, the sensor-age figures and the new parts of the timing section, and how the summary says them."""

from __future__ import annotations

import math
from typing import Any, cast

import pytest

from firmware_model.feedback import DriveFeedback
from link.runtime.report import RunReport, summary_table
from link.runtime.timing import LATE_TIMES_KEPT, TimingLog, measured_delay, note_encoder_arrivals, timing_section

T = 0.05


def _log(lateness_s: list[float], *, late_fraction: float = 0.1) -> TimingLog:
    """Cycle k wakes at 10 + k T + lateness_k."""
    log = TimingLog(len(lateness_s), T, "wall", late_fraction=late_fraction)
    for k, late in enumerate(lateness_s):
        log.begin_cycle(k, 10.0 + k * T + late, late)
        log.end_cycle(1e-4)
    return log


def test_cycles_later_than_the_fraction_of_t_are_counted_with_when_and_the_worst():
    # T = 50 ms, 10 %: a cycle more than 5 ms late is late. Cycles 3, 4, 5 are 23, 24, 6 ms late;
    # cycle 7 is exactly 5 ms late (not more: not late). Times are from the first cycle's wake-up:
    # k T + lateness: 0.173, 0.224, 0.256 s; the worst is cycle 4's 24 ms at 0.224 s.
    late = [0.0, 1e-4, 0.0, 0.023, 0.024, 0.006, 0.0, 0.005, 0.0]
    s = _log(late).summary()
    assert s["late_threshold_s"] == pytest.approx(0.005)
    assert s["late_cycles"] == 3
    assert s["late_at_s"] == pytest.approx([0.173, 0.224, 0.256])
    assert (s["late_first_s"], s["late_last_s"]) == (pytest.approx(0.173), pytest.approx(0.256))
    assert (s["late_worst_s"], s["late_worst_at_s"]) == (pytest.approx(0.024), pytest.approx(0.224))


def test_late_fraction_is_configurable_and_no_late_cycle_reads_as_none():
    s = _log([0.0, 0.002, 0.0], late_fraction=0.02).summary()  # threshold 1 ms
    assert s["late_cycles"] == 1
    s = _log([0.0, 0.002, 0.0]).summary()
    assert (s["late_cycles"], s["late_first_s"], s["late_worst_s"], s["late_at_s"]) == (0, None, None, [])


def test_only_the_first_late_times_are_kept_but_all_are_counted():
    s = _log([0.01] * (LATE_TIMES_KEPT + 5)).summary()
    assert s["late_cycles"] == LATE_TIMES_KEPT + 5 and len(s["late_at_s"]) == LATE_TIMES_KEPT
    assert s["late_last_s"] == pytest.approx((LATE_TIMES_KEPT + 4) * T)


def test_bad_late_fraction_raises():
    with pytest.raises(ValueError):
        TimingLog(4, T, "wall", late_fraction=0.0)


def test_sensor_age_p50_and_max_cover_the_noted_ages():
    log = TimingLog(4, T, "wall")
    for k, age in enumerate([0.004, 0.001, math.nan, 0.002]):
        log.begin_cycle(k, k * T, 0.0)
        log.note_sensor_age(age)
    s = log.summary()
    # ages 1, 2, 4 ms (NaN: none): p50 rank ceil(1.5) = 2nd = 2 ms; max 4 ms
    assert (s["sensor_age_p50_s"], s["sensor_age_max_s"]) == (0.002, 0.004)


def test_arrivals_from_a_port_that_keeps_them_else_the_newest_feedback():
    class Port:
        def encoder_arrivals(self) -> list[tuple[int, float]]:
            return [(0, 1.0), (0, 1.01), (1, 1.005)]

    log = TimingLog(2, T, "wall")
    log.begin_cycle(0, 1.02, 0.0)
    fb = (DriveFeedback(encoder_time_s=1.01), DriveFeedback(encoder_time_s=None))
    note_encoder_arrivals(log, Port(), fb)
    assert list(log.encoder_arrivals) == [(0, 1.0), (0, 1.01), (1, 1.005)]
    note_encoder_arrivals(log, object(), fb)  # no arrivals kept: the newest of each wheel that has one
    assert list(log.encoder_arrivals) == [(0, 1.01)]
    log.begin_cycle(1, 1.07, 0.0)
    assert list(log.encoder_arrivals) == []  # each cycle starts empty


def test_measured_delay_only_from_a_port_that_measures_it():
    delay = {"cycles_measured": 3, "resolution_s": 0.001, "total_p50_s": 0.001}

    class Probe:
        def sample_to_actuation(self) -> dict[str, Any]:
            return delay

    assert measured_delay(Probe()) is delay
    assert measured_delay(object()) is None


def _report(timing: dict[str, Any]) -> RunReport:
    return cast(RunReport, {
        "scenario": "figure8", "controller": "paper", "controller_improvements": [], "period_s": T,
        "steps": 10, "plant": "realistic", "clock": "wall", "bus": "udp", "seed": 1, "completed": True,
        "status": {"outcome": "completed", "reason": "the reference's end was reached", "exit_code": 0,
                   "progress": 1.0, "tracked_steps": 10, "reference_steps": 10},
        "reference": {"label": "figure8", "steps": 10, "mission": False},
        "tracking": None,
        "estimated_tracking": {"rms_position_error_m": 0.0, "max_position_error_m": 0.0,
                               "final_position_error_m": 0.0, "rms_cross_track_error_m": 0.0,
                               "max_cross_track_error_m": 0.0, "final_cross_track_error_m": 0.0,
                               "rms_heading_error_rad": 0.0, "settling_time_s": 0.0},
        "commutation": {"switches": 0, "steps_full": 0, "steps_complementary": 0, "fallbacks": 0},
        "limits": {"saturated_steps": 0, "peak_wheel_speed_radps": 0.0, "peak_demanded_wheel_speed_radps": 0.0,
                   "max_wheel_speed_radps": 12.0},
        "auto_start_s": 0.0, "events": [], "trace_rows": 10, "trace_write_errors": 0, "timing": timing,
        "config": {}, "outputs": []})


def _row(text: str, name: str) -> str:
    """The value of the summary table's row ``name`` (rows are ``name  value`` with padding)."""
    (line,) = [ln for ln in text.splitlines() if ln.strip().startswith(name)]
    return line.strip()[len(name):].strip()


def test_summary_says_how_many_late_cycles_when_and_the_worst():
    log = _log([0.0, 0.0, 0.023, 0.0, 0.0231, 0.0])
    log.sample_sync = None
    load = {"bitrate_bps": 1_000_000, "span_s": 1.0, "frames_tx": 10, "frames_rx": 10, "bits_tx": 750_000,
            "bits_rx": 10_000, "tx_fraction": 0.75, "rx_fraction": 0.01, "total_fraction": 0.76,
            "warn_fraction": 0.7, "warning": "the run loaded a 1 Mbit/s bus to 76 % (above 70 %)"}
    section = timing_section(log, command_intervals_s=None, watchdog_trips=None,
                             sample_to_actuation={"cycles_measured": 4, "resolution_s": 0.001,  # type: ignore[typeddict-item]
                                                  "total_p50_s": 0.001, "total_p99_s": 0.002,
                                                  "total_max_s": 0.002},
                             bus_load=load)  # type: ignore[arg-type]
    text = summary_table(_report(dict(section)))
    # cycles 2 and 4: 0.123 and 0.2231 s after the first; the worst 23.1 ms late at 0.22 s
    assert (_row(text, "late cycles (> 5.000 ms, 10 % of T)")
            == "2 of 6, from 0.12 to 0.22 s; worst 23.100 ms late at 0.22 s")
    assert (_row(text, "sample-to-actuation p50 / p99 / max")
            == "1.000 / 2.000 / 2.000 ms (4 cycles, 1.000 ms resolution)")
    load_row = _row(text, "CAN bus load tx / rx / total")
    assert load_row.startswith("75.0 / 1.0 / 76.0 % of 1 Mbit/s") and "WARNING: the run loaded" in load_row


def test_summary_says_zero_late_cycles_plainly():
    text = summary_table(_report(dict(timing_section(_log([0.0, 0.001]), command_intervals_s=None,
                                                     watchdog_trips=None))))
    assert _row(text, "late cycles (> 5.000 ms, 10 % of T)") == "0"
