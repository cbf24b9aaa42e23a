"""FixedRateScheduler on an injected fake clock (deterministic), and LockstepScheduler.

The fake clock only moves when the scheduler sleeps (to the deadline, plus
a programmed oversleep), when a cycle "computes" (a programmed duration), or
by ``tick_ns`` per read (so a spin loop ends). Every expected time below is
derived from the grid start + k*T with start = first read + T.
"""

from __future__ import annotations

import gc

import pytest

from firmware_model.errors import ParameterError
from link.runtime.loop_config import LoopTimingConfig
from link.runtime.scheduler import FixedRateScheduler, LockstepScheduler

MS = 1_000_000
T_NS = 10 * MS
T = 0.010
CLOCK0 = 1_000 * MS  # the fake clock starts at 1 s, so the grid starts at 1.010 s
START_S = 1.010
OFF = LoopTimingConfig(timer_slack_ns=None, gc_freeze=False, numpy_single_thread=False)


class FakeClock:
    def __init__(self, *, tick_ns: int = 0, oversleep_ns: dict[int, int] | None = None) -> None:
        self.now = CLOCK0
        self.tick_ns = tick_ns
        self.oversleep_ns = oversleep_ns or {}  # sleep call number -> extra ns
        self.sleeps: list[int] = []

    def read(self) -> int:
        t = self.now
        self.now += self.tick_ns
        return t

    def sleep_until(self, deadline_ns: int) -> None:
        extra = self.oversleep_ns.get(len(self.sleeps), 0)
        self.sleeps.append(deadline_ns)
        self.now = max(self.now, deadline_ns) + extra


def run(compute_ns: dict[int, int] | None = None, cycles: int = 8, *, clock: FakeClock | None = None,
        options: LoopTimingConfig = OFF, default_compute_ns: int = MS):
    """Run ``cycles`` cycles; cycle i computes compute_ns.get(i, default) ns. Returns (calls, sched, log)."""
    clock = clock or FakeClock()
    sched = FixedRateScheduler(T, options, clock_ns=clock.read, sleep_until_ns=clock.sleep_until,
                               apply_os_options=False)
    calls: list[tuple[float, int, int]] = []

    def cycle(now_s: float, k: int) -> bool:
        calls.append((now_s, k, sched.consecutive_overruns))
        clock.now += (compute_ns or {}).get(len(calls) - 1, default_compute_ns)
        return True

    log = sched.run(cycle, cycles)
    return calls, sched, log


def test_no_overrun_cycles_start_exactly_on_the_grid():
    calls, sched, log = run()
    assert [k for _, k, _ in calls] == list(range(8))
    assert [now for now, _, _ in calls] == pytest.approx([START_S + k * T for k in range(8)])
    assert (log.overruns, log.skipped_slots, log.cycles) == (0, 0, 8)
    assert log.series("lateness_s") == [0.0] * 8
    assert log.series("compute_s") == pytest.approx([0.001] * 8)
    assert sched.start_s == pytest.approx(START_S)


def test_compute_overrun_skips_to_next_future_slot_and_hands_measured_time():
    # cycle 2 (slot 2, starts at start+2T) computes 1.5T: ends at start+3.5T, slot 3 is past,
    # so the next cycle runs at slot 4 = start+4T; its dt from cycle 2 is 2T, never a burst.
    calls, _, log = run({2: 15 * MS})
    assert [k for _, k, _ in calls] == [0, 1, 2, 4, 5, 6, 7, 8]
    assert calls[3][0] - calls[2][0] == pytest.approx(2 * T)
    assert (log.overruns, log.skipped_slots) == (1, 1)
    assert [c for _, _, c in calls] == [0, 0, 0, 1, 0, 0, 0, 0]  # consecutive_overruns seen in the cycle


def test_long_compute_overrun_skips_every_past_slot_in_one_overrun():
    # cycle 2 computes 3.2T: ends at start+5.2T; slots 3, 4, 5 are past -> next at slot 6
    calls, _, log = run({2: 32 * MS})
    assert [k for _, k, _ in calls][:4] == [0, 1, 2, 6]
    assert (log.overruns, log.skipped_slots) == (1, 3)
    assert log.series("lateness_s")[3] == 0.0


def test_compute_ending_exactly_at_next_deadline_is_not_an_overrun():
    # cycle 2 computes exactly T: ends at start+3T, which is slot 3 itself -> run it, lateness 0
    calls, _, log = run({2: T_NS})
    assert [k for _, k, _ in calls][:4] == [0, 1, 2, 3]
    assert (log.overruns, log.skipped_slots) == (0, 0)


def test_late_wakeup_of_whole_periods_realigns_slot_and_records_true_lateness():
    # the 4th sleep (cycle 3's wait for start+3T) oversleeps by 2.5T: wake at start+5.5T.
    # Lateness is the honest 25 ms; the cycle takes slot 5 (newest not after the wake), 2 skipped;
    # the next deadline is slot 6 = start+6T.
    clock = FakeClock(oversleep_ns={3: 25 * MS})
    calls, _, log = run(clock=clock)
    assert [k for _, k, _ in calls][:5] == [0, 1, 2, 5, 6]
    assert calls[3][0] == pytest.approx(START_S + 5.5 * T)
    assert calls[4][0] == pytest.approx(START_S + 6 * T)
    assert log.series("lateness_s")[3] == pytest.approx(0.025)
    assert (log.overruns, log.skipped_slots) == (1, 2)
    assert log.lateness_max_s == pytest.approx(0.025)


def test_late_wakeup_under_one_period_runs_late_without_skipping():
    clock = FakeClock(oversleep_ns={3: 4 * MS})
    calls, _, log = run(clock=clock)
    assert [k for _, k, _ in calls][:5] == [0, 1, 2, 3, 4]
    assert log.series("lateness_s")[3] == pytest.approx(0.004)
    assert calls[4][0] == pytest.approx(START_S + 4 * T)  # back on the grid at once
    assert (log.overruns, log.skipped_slots) == (0, 0)


def test_after_long_stall_no_catch_up_burst():
    # cycle 1 stalls 10.5T; afterwards every cycle starts on its own distinct slot, never early:
    # within any window of 5T there are at most 5 cycle starts.
    calls, _, log = run({1: 105 * MS}, cycles=20)
    starts = [now for now, _, _ in calls]
    slots = [k for _, k, _ in calls]
    assert all(b > a for a, b in zip(slots, slots[1:], strict=False))
    assert all(now >= START_S + k * T - 1e-12 for now, k, _ in calls)
    assert all(starts[i + 5] - starts[i] >= 5 * T - 1e-9 for i in range(len(starts) - 5))
    assert (log.overruns, log.skipped_slots) == (1, 10)  # ends at start+11.5T: slots 2..11 past


def test_one_long_stall_counts_as_many_overruns_as_the_slots_it_skipped():
    # cycle 1 stalls 10.5T (slots 2..11 skipped): the next cycle sees 10 consecutive overruns, so
    # the overruns failsafe (limit 3) trips on it; it used to see 1, one giant cycle counting once
    calls, _, log = run({1: 105 * MS}, cycles=4)
    assert [c for _, _, c in calls] == [0, 0, 10, 0]
    assert (log.overruns, log.skipped_slots) == (1, 10)


def test_every_cycle_overrunning_counts_consecutive_overruns():
    # every cycle computes 1.2T: each ends past the next slot -> every second slot runs
    calls, _, log = run(cycles=5, default_compute_ns=12 * MS)
    assert [k for _, k, _ in calls] == [0, 2, 4, 6, 8]
    assert [c for _, _, c in calls] == [0, 1, 2, 3, 4]
    # the 5th cycle's overrun precedes no cycle (max_cycles reached) and is not counted
    assert (log.overruns, log.skipped_slots) == (4, 4)


def test_cycle_returning_false_stops_after_that_cycle():
    clock = FakeClock()
    sched = FixedRateScheduler(T, OFF, clock_ns=clock.read, sleep_until_ns=clock.sleep_until,
                               apply_os_options=False)
    seen: list[int] = []
    log = sched.run(lambda now, k: seen.append(k) or k < 2, None)
    assert seen == [0, 1, 2] and log.cycles == 3


def test_max_cycles_zero_runs_nothing():
    calls, _, log = run(cycles=0)
    assert calls == [] and log.cycles == 0


def test_sleeps_target_absolute_deadlines_never_relative_periods():
    clock = FakeClock()
    run(clock=clock, cycles=4)
    assert clock.sleeps == [CLOCK0 + T_NS * (k + 1) for k in range(4)]


def test_spin_sleeps_to_deadline_minus_spin_then_busy_waits_to_deadline():
    # spin 2 ms: each sleep targets deadline - 2 ms; the clock then advances 1 us per read until
    # the deadline: the spin's last read returns the deadline itself, the wake-up read 1 us later,
    # so the lateness is exactly one read (1 us) instead of a sleep's wake-up latency.
    clock = FakeClock(tick_ns=1_000)
    opts = LoopTimingConfig(spin_s=0.002, timer_slack_ns=None, gc_freeze=False, numpy_single_thread=False)
    calls, sched, log = run(clock=clock, cycles=4, options=opts)
    start = round(sched.start_s * 1e9)
    assert clock.sleeps == [start + k * T_NS - 2 * MS for k in range(4)]
    assert log.series("lateness_s") == pytest.approx([1e-6] * 4)
    assert sched.options_report["spin_s"]["requested"] == 0.002


def test_relative_sleeper_fallback_uses_the_injected_clock():
    # no sleeper given with a custom clock: time.sleep of the remaining time, which here is <= 0
    clock = FakeClock(tick_ns=MS)  # 1 ms per read: time passes on its own, sleep is a no-op
    sched = FixedRateScheduler(T, OFF, clock_ns=clock.read, apply_os_options=False)
    log = sched.run(lambda now, k: True, 3)
    assert log.cycles == 3 and all(late >= 0.0 for late in log.series("lateness_s"))


def test_cycle_exception_propagates_and_options_are_restored():
    assert gc.isenabled()
    clock = FakeClock()
    opts = LoopTimingConfig(timer_slack_ns=None, gc_freeze=True, numpy_single_thread=False)
    sched = FixedRateScheduler(T, opts, clock_ns=clock.read, sleep_until_ns=clock.sleep_until)
    seen_gc: list[bool] = []

    def cycle(now: float, k: int) -> bool:
        seen_gc.append(gc.isenabled())
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        sched.run(cycle, 5)
    assert seen_gc == [False] and gc.isenabled()
    assert sched.options_report["gc_freeze"]["applied"] is True


@pytest.mark.parametrize(("period", "spin", "key"), [
    (0.0, None, "period_s"),
    (-1.0, None, "period_s"),
    (2.0, None, "period_s"),
    (0.001, 0.001, "loop.spin_s"),
    (0.001, 0.002, "loop.spin_s"),
])
def test_scheduler_bad_period_or_spin_raises_parameter_error(period, spin, key):
    opts = LoopTimingConfig(spin_s=spin)
    with pytest.raises(ParameterError) as info:
        FixedRateScheduler(period, opts)
    assert info.value.violations[0][0] == key


def test_scheduler_bad_max_cycles_raises():
    with pytest.raises(ValueError):
        FixedRateScheduler(T, OFF).run(lambda now, k: True, -1)


def test_timing_log_capacity_follows_max_cycles_and_config():
    _, _, log = run(cycles=5)
    assert log.capacity == 5
    opts = LoopTimingConfig(timer_slack_ns=None, gc_freeze=False, numpy_single_thread=False, timing_log_cycles=3)
    _, _, log = run(cycles=5, options=opts)
    assert (log.capacity, log.cycles, log.recorded) == (3, 5, 3)


# -- lock-step -------------------------------------------------------------------------------------


def test_lockstep_runs_at_start_plus_k_period_without_sleeping():
    sched = LockstepScheduler(0.05, start_s=2.0)
    seen: list[tuple[float, int]] = []
    log = sched.run(lambda now, k: seen.append((now, k)) is None, 4)
    # 2.0 + k * 0.05, computed as a product (no accumulated rounding)
    assert seen == [(2.0 + k * 0.05, k) for k in range(4)]
    s = log.summary()
    assert (s["clock"], s["cycles"], s["overruns"], s["lateness_max_s"]) == ("sim", 4, 0, 0.0)
    assert s["compute_p50_s"] is None  # not measured: a simulated run's report stays deterministic
    assert sched.consecutive_overruns == 0 and sched.options_report == {}


def test_lockstep_now_s_inside_cycle_matches_cycle_time():
    sched = LockstepScheduler(0.1)
    inside: list[float] = []
    sched.run(lambda now, k: inside.append(sched.now_s() - now) is None, 3)
    assert inside == [0.0, 0.0, 0.0]


def test_lockstep_stops_when_cycle_returns_false():
    log = LockstepScheduler(0.1).run(lambda now, k: k < 9, None)
    assert log.cycles == 10


def test_lockstep_measure_compute_records_nonnegative_times():
    log = LockstepScheduler(0.1, measure_compute=True).run(lambda now, k: True, 5)
    compute = log.series("compute_s")
    assert len(compute) == 5 and all(c >= 0.0 for c in compute)


def test_lockstep_stall_skips_slots_and_counts_overruns_as_the_wall_clock_does():
    # the cycles of slots 1 and 3 over-run by 1 slot each, the one of slot 5 by 3:
    # slots run 0, 1, 3 (slot 2 skipped), 5 (slot 4 skipped), 9 (6..8 skipped), 10
    stalls = {1: 1, 3: 1, 5: 3}
    seen: list[tuple[float, int, int]] = []
    sched = LockstepScheduler(0.1, stall=lambda now, k: stalls.get(k, 0))
    log = sched.run(lambda now, k: seen.append((now, k, sched.consecutive_overruns)) is None, 6)
    assert [k for _, k, _ in seen] == [0, 1, 3, 5, 9, 10]
    assert [now for now, _, _ in seen] == [k * 0.1 for k in (0, 1, 3, 5, 9, 10)]
    # in a row: 1 after slot 1, 1 + 1 after slot 3, 2 + 3 after slot 5, none after slot 9
    assert [c for _, _, c in seen] == [0, 0, 1, 2, 5, 0]
    assert (log.cycles, log.overruns, log.skipped_slots) == (6, 3, 5)


def test_lockstep_stall_is_not_asked_after_the_last_cycle():
    # the stall is asked only when another cycle follows: after cycles 0 and 1 of 3, not after
    # cycle 2 (max_cycles) nor after a cycle that returned False
    asked: list[int] = []

    def stall(now_s: float, k: int) -> int:
        asked.append(k)
        return 1

    LockstepScheduler(0.1, stall=stall).run(lambda now, k: True, 3)
    assert asked == [0, 2]  # slot 1 skipped after slot 0: the cycles ran at slots 0, 2, 4
    asked.clear()
    LockstepScheduler(0.1, stall=stall).run(lambda now, k: k < 2, None)
    assert asked == [0]  # slot 2 returned False: no third question


def test_idle_runs_between_two_cycles_outside_their_compute():
    # wall clock: the idle's 3 ms (on the fake clock) are in no cycle's compute, and nothing runs after the last
    clock = FakeClock()
    sched = FixedRateScheduler(T, OFF, clock_ns=clock.read, sleep_until_ns=clock.sleep_until, apply_os_options=False)
    seen: list[str] = []

    def cycle(now_s: float, k: int) -> bool:
        seen.append(f"cycle {k}")
        clock.now += MS
        return True

    def idle() -> None:
        seen.append("idle")
        clock.now += 3 * MS

    log = sched.run(cycle, 3, idle)
    assert seen == ["cycle 0", "idle", "cycle 1", "idle", "cycle 2"]
    assert log.series("compute_s") == pytest.approx([0.001] * 3) and log.overruns == 0
    # lockstep: the same order; a cycle that returns False ends the run before any idle
    seen.clear()
    LockstepScheduler(0.1).run(lambda now, k: seen.append(f"cycle {k}") is None, 3, lambda: seen.append("idle"))
    assert seen == ["cycle 0", "idle", "cycle 1", "idle", "cycle 2"]
    seen.clear()
    LockstepScheduler(0.1).run(lambda now, k: seen.append(f"cycle {k}") is None and k < 1, None,
                               lambda: seen.append("idle"))
    assert seen == ["cycle 0", "idle", "cycle 1"]
