"""The one wall-clock check of FixedRateScheduler (tolerant bounds; the machine is shared).

200 cycles at T = 5 ms with the default options (timer slack, gc frozen,
numpy single-threaded; nothing privileged). Bounds are loose on purpose:
the reference machine's p50 lateness is about 0.06-0.3 ms at this period and
hypervisor spikes reach 25 ms, so only gross failures (drift, catch-up
bursts, counting errors) can fail it.
"""

from __future__ import annotations

import time

import pytest

from link.runtime.scheduler import FixedRateScheduler

T = 0.005
N = 200


@pytest.mark.wall
def test_wall_200_cycles_at_5ms_keep_grid_without_catch_up_burst():
    sched = FixedRateScheduler(T)
    t_begin = time.monotonic()
    log = sched.run(lambda now_s, k: True, N)
    elapsed = time.monotonic() - t_begin
    starts, slots = log.series("wake_s"), [int(s) for s in log.series("slot")]
    start_s = sched.start_s
    assert start_s is not None and log.cycles == N == len(starts)
    # each cycle has its own slot and never starts before it (so no burst is possible) ...
    assert all(b > a for a, b in zip(slots, slots[1:], strict=False))
    assert all(w >= start_s + k * T - 1e-6 for w, k in zip(starts, slots, strict=True))
    # ... and any two cycles two apart are at least one period apart: a catch-up burst would run
    # cycles back to back (gaps of a few us). Derivation: wake_i < slot_i time + T (a wake a whole
    # period late takes a newer slot), wake_{i+2} >= slot_i time + 2T.
    assert all(starts[i + 2] - starts[i] >= T - 1e-6 for i in range(N - 2))
    # the loop kept the grid: the last slot is N-1 plus the slots it skipped, counted honestly
    assert slots[-1] == N - 1 + log.skipped_slots
    assert log.overruns <= 20  # under 10 % even on a loaded two-core VM (typically 0)
    # no drift (naive sleep(T) drifts): the last wake is where its slot is on the grid. Measured
    # from the grid's origin, not from before run(): the run's OS options come first (a full
    # gc.collect() and mlockall() of the whole test process, 0.3 s late in a long session).
    assert starts[-1] - start_s == pytest.approx(slots[-1] * T, abs=0.25)
    assert elapsed >= (slots[-1] + 1) * T - 1e-3
    s = log.summary()
    assert s["lateness_p50_s"] is not None and 0.0 <= s["lateness_p50_s"] < 0.002
    assert sched.options_report["gc_freeze"]["applied"] is True
