"""TimingLog, nearest-rank percentiles, the timing section and its emulator-side figures."""

from __future__ import annotations

import math

import pytest

from link.runtime.timing import (
    EMULATOR_KEYS,
    SUMMARY_KEYS,
    TimingLog,
    command_interval_stats,
    percentile,
    timing_section,
)


@pytest.mark.parametrize(("p", "expected"), [
    # 1..100: the ceil(p/100 * 100)-th smallest is p itself; p99.9 -> ceil(99.9) = 100th
    (0.0, 1.0), (50.0, 50.0), (99.0, 99.0), (99.9, 100.0), (100.0, 100.0),
])
def test_percentile_nearest_rank_on_1_to_100(p, expected):
    assert percentile([float(v) for v in range(100, 0, -1)], p) == expected


def test_percentile_small_sample_p99_is_the_max_and_p50_the_lower_median():
    # n = 10: p50 -> ceil(5) = 5th smallest = 5; p99 -> ceil(9.9) = 10th = 10
    data = [float(v) for v in range(1, 11)]
    assert (percentile(data, 50.0), percentile(data, 99.0)) == (5.0, 10.0)


def test_percentile_rank_rounds_up_never_down():
    # n = 5: p50 -> ceil(2.5) = 3rd smallest (the median); p41 of n = 10 -> ceil(4.1) = 5th
    assert percentile([5.0, 1.0, 4.0, 2.0, 3.0], 50.0) == 3.0
    assert percentile([float(v) for v in range(1, 11)], 41.0) == 5.0


def test_percentile_drops_nan_and_empty_is_none():
    assert percentile([math.nan, 2.0, math.nan], 50.0) == 2.0
    assert percentile([math.nan], 50.0) is None
    assert percentile([], 99.0) is None


@pytest.mark.parametrize("p", [-1.0, 100.5])
def test_percentile_out_of_range_raises(p):
    with pytest.raises(ValueError):
        percentile([1.0], p)


def _filled(n: int, capacity: int | None = None) -> TimingLog:
    """Cycle k: lateness k us, compute 2k us, sensor age 10k us, command at 1 + k ms."""
    log = TimingLog(capacity or n, 0.01, "wall")
    for k in range(n):
        log.begin_cycle(k, 1.0 + k * 0.01, k * 1e-6)
        log.note_sensor_age(k * 1e-5)
        log.note_command_sent(1.0 + k * 0.01 + 1e-3)
        log.end_cycle(2 * k * 1e-6)
    return log


def test_summary_has_exactly_the_report_keys_in_order():
    assert tuple(_filled(3).summary()) == SUMMARY_KEYS


def test_summary_values_from_recorded_cycles():
    log = _filled(100)
    log.add_overrun(3)
    log.add_overrun(1)
    s = log.summary()
    # lateness 0..99 us: p50 = 50th smallest = 49 us, p99 = 99th = 98 us, p99.9 = max = 99 us
    assert s["lateness_p50_s"] == pytest.approx(49e-6)
    assert s["lateness_p99_s"] == pytest.approx(98e-6)
    assert s["lateness_p999_s"] == s["lateness_max_s"] == pytest.approx(99e-6)
    assert s["compute_p50_s"] == pytest.approx(98e-6) and s["compute_p99_s"] == pytest.approx(196e-6)
    assert s["sensor_age_p99_s"] == pytest.approx(98e-5)
    assert (s["clock"], s["period_s"], s["cycles"], s["overruns"], s["skipped_slots"]) == ("wall", 0.01, 100, 2, 4)


def test_cycle_without_sensor_or_command_notes_reads_as_missing():
    log = TimingLog(4, 0.01, "wall")
    log.begin_cycle(0, 0.0, 0.0)
    log.end_cycle(1e-4)
    assert log.summary()["sensor_age_p99_s"] is None
    assert math.isnan(log.series("command_time_s")[0])


def test_ring_keeps_newest_rows_in_order_but_max_and_counts_cover_the_run():
    log = TimingLog(3, 0.01, "wall")
    for k, late in enumerate([0.5, 0.1, 0.2, 0.3, 0.4]):  # the largest lateness is overwritten later
        log.begin_cycle(k, float(k), late)
        log.end_cycle(0.0)
    assert log.series("slot") == [2.0, 3.0, 4.0]
    assert log.series("lateness_s") == [0.2, 0.3, 0.4]
    s = log.summary()
    assert (s["cycles"], s["lateness_max_s"], s["lateness_p99_s"]) == (5, 0.5, 0.4)


def test_storage_is_preallocated_and_does_not_grow():
    log = TimingLog(16, 0.01, "wall")
    sizes = [len(buf) for buf in (log._slot, log._wake, log._late, log._compute, log._age, log._cmd)]
    for k in range(100):
        log.begin_cycle(k, 0.0, 0.0)
        log.end_cycle(0.0)
    assert sizes == [16] * 6
    assert [len(buf) for buf in (log._slot, log._wake, log._late, log._compute, log._age, log._cmd)] == sizes


def test_notes_before_any_cycle_are_ignored():
    log = TimingLog(2, 0.01, "wall")
    log.note_sensor_age(1.0)
    log.note_command_sent(1.0)
    log.end_cycle(1.0)
    assert log.cycles == 0 and log.summary()["compute_p50_s"] is None


def test_series_unknown_name_raises_key_error():
    with pytest.raises(KeyError):
        _filled(1).series("latency")


@pytest.mark.parametrize(("capacity", "period"), [(0, 0.01), (4, 0.0), (4, math.nan)])
def test_timing_log_bad_arguments_raise(capacity, period):
    with pytest.raises(ValueError):
        TimingLog(capacity, period, "wall")


def test_command_interval_stats_median_and_p99_abs_error():
    # sorted intervals 9, 10, 11, 12 ms: p50 = 2nd = 10 ms; |x - 10 ms| = 1, 0, 1, 2 ms: p99 = 4th = 2 ms
    stats = command_interval_stats([0.010, 0.011, 0.009, 0.012], 0.010)
    assert stats["command_interval_p50_s"] == pytest.approx(0.010)
    assert stats["command_interval_p99_abs_error_s"] == pytest.approx(0.002)


def test_command_interval_stats_empty_gives_none():
    assert command_interval_stats([], 0.01) == {"command_interval_p50_s": None,
                                               "command_interval_p99_abs_error_s": None}


def test_timing_section_merges_emulator_figures_and_watchdog_trips():
    section = timing_section(_filled(10), command_intervals_s=[0.01, 0.01], watchdog_trips=2)
    assert tuple(section) == SUMMARY_KEYS + EMULATOR_KEYS
    assert section["watchdog_trips"] == 2 and section["command_interval_p99_abs_error_s"] == pytest.approx(0.0)


def test_timing_section_without_emulator_has_null_emulator_keys():
    section = timing_section(_filled(2), command_intervals_s=None, watchdog_trips=None)
    assert [section[k] for k in EMULATOR_KEYS] == [None, None, None]


def test_is_arrival_source_answers_as_isinstance_for_a_class_an_instance_attribute_and_neither():
    # The class check first, isinstance otherwise: the same answer for a port whose class has the
    # method, one that carries it as an instance attribute, and one without it.
    from link.runtime.timing import ArrivalSource, is_arrival_source

    class WithMethod:
        def encoder_arrivals(self) -> list[tuple[int, float]]:
            return []

    class Without:
        pass

    carried = Without()
    carried.encoder_arrivals = list  # type: ignore[attr-defined]
    for port in (WithMethod(), Without(), carried, object()):
        assert is_arrival_source(port) == isinstance(port, ArrivalSource)
    assert is_arrival_source(WithMethod()) and is_arrival_source(carried) and not is_arrival_source(Without())
