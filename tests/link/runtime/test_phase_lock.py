"""PhaseLock: where it puts the grid against synthetic encoder streams (integer ns, no clock).

A stream of period P = M = 10 ms is fed frame by frame, as the loop body
would note them, with the grid origin at 0; each cycle's time is the grid's
deadline ``k M + shift``. Expected phases are derived from the arrival
phases and the margin in each test.
"""

from __future__ import annotations

import random

import pytest

from link.runtime.phase_lock import (
    BINS,
    MIN_OBSERVATIONS,
    UPDATE_EVERY,
    PhaseLock,
    make_phase_lock,
    stream_modulus_ns,
    wrap_ns,
)

MS = 1_000_000
M = 10 * MS
NS = 1e-9


@pytest.mark.parametrize(("period_ms", "stream_ms", "modulus_ms"), [
    (10, 10, 10), (50, 10, 10), (1, 10, 1), (1, 1, 1), (20, 10, 10), (5, 10, 5), (25, 10, None), (15, 10, None)])
def test_stream_modulus_is_the_shorter_period_when_one_divides_the_other(period_ms, stream_ms, modulus_ms):
    got = stream_modulus_ns(period_ms * MS, stream_ms * MS)
    assert got == (None if modulus_ms is None else modulus_ms * MS)


def test_stream_modulus_tolerates_a_microsecond_and_no_more():
    assert stream_modulus_ns(50 * MS + 1000, 10 * MS) == 10 * MS
    assert stream_modulus_ns(50 * MS + 1001, 10 * MS) is None


def test_wrap_ns_maps_onto_minus_half_to_half():
    assert [wrap_ns(x, M) for x in (0, 4 * MS, 5 * MS, 6 * MS, -6 * MS, 13 * MS)] == [
        0, 4 * MS, -5 * MS, -4 * MS, 4 * MS, 3 * MS]


def _run(lock: PhaseLock, arrival_ns, cycles: int) -> list[int]:
    """Cycle k at k M + shift takes the frames that arrived in the period before it; the shifts."""
    shifts = []
    for k in range(1, cycles + 1):
        now = k * M + lock.shift_ns
        frames = [(w, (k - 1) * M + arrival_ns(k, w)) for w in (0, 1)]
        lock.observe(now * NS, [(w, t * NS) for w, t in frames if t < now])
        shifts.append(lock.step())
    return shifts


def _lock(margin_ns: int = 100_000, slew_ns: int = MS, miss_cost_ns: int = 50 * MS) -> PhaseLock:
    return PhaseLock(M, 0, margin_ns=margin_ns, slew_max_ns=slew_ns, miss_cost_ns=miss_cost_ns,
                     stream_period_s=0.01)


def test_lock_moves_the_grid_to_just_after_a_steady_stream_by_bounded_steps():
    # Both wheels' frames arrive 3.2 ms after each grid slot. Expected: shift -> 3.2 ms + 0.1 ms margin
    # = 3.3 ms, reached in steps of at most slew (1 ms), then held.
    lock = _lock()
    shifts = _run(lock, lambda k, w: 3_200_000, 60)
    assert shifts[-1] == 3_300_000 and lock.locked
    steps = [b - a for a, b in zip([0, *shifts], shifts, strict=False)]
    assert max(abs(s) for s in steps) <= MS  # never more than the slew bound in one cycle
    assert shifts[-30:] == [3_300_000] * 30
    s = lock.summary(0.01)
    assert s["locked"] and s["target_phase_s"] == pytest.approx(0.0033) and s["shift_s"] == pytest.approx(0.0033)


def test_lock_goes_the_shorter_way_round():
    # Arrivals at 9.5 ms: the target 9.6 ms is 0.4 ms *before* the grid's phase 0 along the circle,
    # so the grid moves back 0.4 ms (shift -0.4 ms), not forward 9.6 ms.
    lock = _lock()
    shifts = _run(lock, lambda k, w: 9_500_000, 40)
    assert shifts[-1] == -400_000


def test_lock_waits_for_a_regular_late_mode_but_not_for_rare_outliers():
    # 90 % of frames 1.0-1.1 ms after the slot, every 10th (the heartbeat tick) 0.3 ms later,
    # and 1 in 200 a 4 ms outlier. Waiting 0.3 ms for the 10 % costs 0.3 ms and saves 10 % x
    # (M + C) = 6 ms: taken. Waiting 3 ms more for the 0.5 % saves 0.3 ms: not taken.
    rng = random.Random(1)

    def arrival(k: int, w: int) -> int:
        if k % 200 == 7:
            return 5_000_000
        return 1_000_000 + rng.randrange(100_000) + (300_000 if k % 10 == 0 else 0)

    lock = _lock()
    _run(lock, arrival, 1500)
    target = lock.target_ns
    assert target is not None and 1_400_000 <= target <= 1_400_000 + 100_000 + M // BINS  # after the late mode
    assert lock.locked


def test_lock_reads_a_cluster_that_straddles_the_wrap_as_one():
    # Arrivals from 9.9 ms to 10.1 ms (= 0.1 ms of the next modulus): the lock starts after the
    # late end, 0.1 ms + margin, not in the middle of the circle.
    rng = random.Random(2)
    lock = _lock()
    _run(lock, lambda k, w: 9_900_000 + rng.randrange(200_000), 600)
    assert lock.target_ns is not None and 150_000 <= lock.target_ns <= 250_000


def test_lock_leaves_the_grid_alone_for_arrivals_spread_over_the_whole_period():
    rng = random.Random(3)
    lock = _lock()
    shifts = _run(lock, lambda k, w: rng.randrange(M), 400)
    assert lock.target_ns is None and not lock.locked and "spread over the whole" in lock.reason
    assert shifts[-1] == shifts[-UPDATE_EVERY]  # nothing moves once it knows


def test_frames_stamped_at_the_poll_measure_nothing():
    # Without honest receive times every frame's time is the cycle's own: no observation, no move.
    lock = _lock()
    for k in range(1, 100):
        now = (k * M + lock.shift_ns) * NS
        lock.observe(now, [(0, now), (1, now)])
        lock.step()
    assert lock.observations == 0 and lock.shift_ns == 0 and lock.target_ns is None


def test_with_no_margin_and_exact_arrivals_the_lock_lands_exactly_on_the_arrival():
    # Simulated time: frames exactly 4 ms after each slot; margin 0: the shift is exactly 4 ms.
    lock = _lock(margin_ns=0, slew_ns=5 * MS)
    shifts = _run(lock, lambda k, w: 4 * MS, MIN_OBSERVATIONS)
    assert shifts[-1] == 4 * MS


def test_make_phase_lock_says_why_when_off_or_not_applicable():
    lock, why = make_phase_lock(0.01, mode="none", stream_period_s=0.01, origin_ns=0, margin_s=0.0,
                                miss_cost_s=0.05, slew_fraction=0.1)
    assert lock is None and why is not None and why["mode"] == "none" and not why["applied"]
    lock, why = make_phase_lock(0.025, mode="encoder_stream", stream_period_s=0.01, origin_ns=0, margin_s=0.0,
                                miss_cost_s=0.05, slew_fraction=0.1)
    assert lock is None and why is not None and "neither a multiple nor a divisor" in why["detail"]
    lock, why = make_phase_lock(0.05, mode="encoder_stream", stream_period_s=0.01, origin_ns=0, margin_s=1e-4,
                                miss_cost_s=0.05, slew_fraction=0.1)
    # T = 50 ms, P = 10 ms: the modulus is P; the slew bound 10 % of T = 5 ms
    assert why is None and lock is not None and (lock.modulus_ns, lock.slew_max_ns) == (10 * MS, 5 * MS)


def test_an_estimate_without_slack_waits_for_the_next_cycle_that_has_some():
    # 8 arrivals (4 cycles x 2 wheels) make the first estimate due; without slack it is put off.
    lock = _lock()
    for k in range(1, 5):
        lock.observe((k * M + 5 * MS) * NS, [(0, (k * M + 2 * MS) * NS), (1, (k * M + 2 * MS) * NS)],
                     may_estimate=False)
    assert lock.target_ns is None
    lock.observe((5 * M + 5 * MS) * NS, [], may_estimate=True)
    assert lock.target_ns == 2 * MS + 100_000  # the latest arrival (2 ms) plus the margin


def test_a_move_earlier_waits_when_the_next_deadline_has_no_room_for_it():
    # Target 0.4 ms before the grid's phase (arrivals at 9.5 ms, margin 0.1 ms): with only 0.15 ms
    # of room before the next deadline the grid comes 0.15 ms earlier, then the rest next cycle.
    lock = _lock()
    for k in range(1, 5):
        lock.observe((k * M + 5 * MS) * NS, [(0, (k * M - 500_000) * NS), (1, (k * M - 500_000) * NS)])
    assert lock.step(earlier_max_ns=150_000) == -150_000
    assert lock.step(earlier_max_ns=0) == -150_000 and not lock.locked
    assert lock.step() == -400_000 and lock.locked
