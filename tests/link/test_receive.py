"""The family-neutral receive helpers: echo memory and receive times on the loop's time base."""

from __future__ import annotations

import math

import can
import pytest

from link.receive import EchoMemory, ReceiveTimes


def _frame(data: bytes = b"\x01\x02", *, arb: int = 0x0D) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def test_echo_memory_recognises_each_sent_copy_once_and_nothing_else():
    echoes = EchoMemory(True)
    echoes.sent(_frame())
    assert not echoes.take_echo(_frame(b"\x01\x03"))  # other data: another node's frame
    assert echoes.take_echo(_frame())  # the copy of what was sent
    assert not echoes.take_echo(_frame())  # one copy per frame sent: a second is another node's


def test_echo_memory_disabled_remembers_nothing():
    # a bus that does not echo (virtual): an identical frame is another node's
    echoes = EchoMemory(False)
    echoes.sent(_frame())
    assert not echoes.take_echo(_frame())


def test_receive_times_without_rx_clock_stamp_the_poll_time():
    times = ReceiveTimes(None, None, 1.0)
    wall = times.wall_s()
    assert wall is None and math.isnan(times.age_s(wall, 5.0))
    assert times.feedback_time(math.nan, 2.0, wall) == 2.0
    assert times.received_log_time(5.0, math.nan, 2.0) == 2.0  # NaN age: not plausible, now_s
    assert times.sent_log_time(2.0) == 2.0


def test_receive_times_age_frames_on_the_bus_clock_and_count_what_cannot_be_used():
    times = ReceiveTimes(lambda: 100.0, None, 1.0)
    wall = times.wall_s()
    assert times.age_s(wall, 99.75) == 0.25
    assert times.feedback_time(0.25, 10.0, wall) == 9.75  # 10.0 - 0.25
    assert times.feedback_time(-5e-4, 10.0, wall) == 10.0  # arrived just after the clock was read
    assert times.feedback_time(-0.5, 10.0, wall) == 10.0  # from the future: a clock step, suspect
    assert times.feedback_time(2.0, 10.0, wall) is None  # older than max_rx_age_s: stale
    assert times.feedback_time(math.nan, 10.0, wall) is None  # cannot be aged: suspect and stale
    assert (times.suspect, times.stale) == (2, 2)


def test_receive_times_log_on_the_bus_stamp_only_when_it_is_the_log_clock():
    def clock() -> float:
        return 100.0

    same = ReceiveTimes(clock, clock, 1.0)
    assert same.received_log_time(99.75, 0.25, 10.0) == 99.75  # the bus's own stamp
    assert same.received_log_time(90.0, 10.0, 10.0) == 100.0  # implausible age: the clock now
    other = ReceiveTimes(clock, lambda: 7.0, 1.0)
    assert other.received_log_time(99.75, 0.25, 10.0) == 7.0  # another time base: the clock now
    assert other.sent_log_time(10.0) == 7.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_receive_times_refuse_a_max_age_that_is_not_finite_and_positive(bad: float):
    with pytest.raises(ValueError, match="max_rx_age_s"):
        ReceiveTimes(None, None, bad)


def _three_calls(times: ReceiveTimes, timestamp: object, now_s: float,
                 wall_s: float | None) -> tuple[float | None, float]:
    """What the receive path asked before ``stamp``: the age, the feedback time, the log time."""
    age = times.age_s(wall_s, timestamp)
    return times.feedback_time(age, now_s, wall_s), times.received_log_time(timestamp, age, now_s)


@pytest.mark.parametrize("log_clock", [None, "rx", "other"])
def test_receive_times_stamp_gives_the_three_calls_values_and_counts(log_clock: str | None):
    # Ages around every boundary of feedback_time and received_log_time (0, -1 ms, max age 0.5 s),
    # a frame without a clock, NaN and infinite stamps, an int stamp: stamp() and the three calls
    # agree on both times and on the suspect and stale counts.
    clock = [10.0]

    def rx() -> float:
        return clock[0]

    def other() -> float:
        return 99.0

    logs = {None: None, "rx": rx, "other": other}[log_clock]
    one, three = ReceiveTimes(rx, logs, 0.5), ReceiveTimes(rx, logs, 0.5)
    stamps: list[object] = [10.0, 9.9, 9.5, 9.4999, 9.0, 10.0005, 10.001, 10.0011, 10.5, math.nan, math.inf, 10, None]
    for wall in (10.0, None):
        for ts in stamps:
            assert one.stamp(ts, 2.0, wall) == _three_calls(three, ts, 2.0, wall), (wall, ts)
    assert (one.suspect, one.stale) == (three.suspect, three.stale)
    assert one.stale > 0 and one.suspect > 0  # the grid reached both counts
