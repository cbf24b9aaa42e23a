"""The sweep engine's batches (issue 31): how many items a task carries, and what one task returns."""

from __future__ import annotations

import math
import threading

from hil_sim.sweep.engine import BATCH_TARGET_S, MAX_BATCH, _BatchSize, _run_batch


def _half(x: int) -> float:
    if x < 0:
        raise ValueError(f"negative: {x}")
    return x / 2


def test_batch_size_is_one_until_an_item_time_is_known():
    sizes = _BatchSize()
    assert sizes.size() == 1
    sizes.took(math.nan)  # a lost task: no time known
    assert sizes.size() == 1


def test_batch_size_fills_the_target_at_the_mean_item_time():
    sizes = _BatchSize()
    for t in (0.05, 0.15):  # mean 0.1 s: BATCH_TARGET_S / 0.1 items (5 at 0.5 s)
        sizes.took(t)
    assert sizes.size() == int(BATCH_TARGET_S / 0.1)


def test_batch_size_is_one_for_long_items_and_capped_for_tiny_ones():
    long, tiny = _BatchSize(), _BatchSize()
    long.took(2 * BATCH_TARGET_S)
    tiny.took(0.0)
    assert (long.size(), tiny.size()) == (1, MAX_BATCH)


def test_a_batch_returns_each_result_in_order_and_an_item_that_raises_alone():
    out = _run_batch(_half, [4, -1, 6])
    assert [(ok, v) for ok, v, _ in out[::2]] == [(True, 2.0), (True, 3.0)]
    ok, exc, seconds = out[1]
    assert not ok and isinstance(exc, ValueError) and str(exc) == "negative: -1" and seconds >= 0.0


def _unpicklable(_: int) -> None:
    raise _Carrying(threading.Lock())


class _Carrying(Exception):  # noqa: N818 - a test's exception that holds a lock (not picklable)
    def __init__(self, lock: object) -> None:
        super().__init__("holds a lock")
        self.lock = lock


def test_an_exception_that_cannot_travel_back_is_said_as_a_runtime_error():
    ((ok, exc, _),) = _run_batch(_unpicklable, [1])
    assert not ok and isinstance(exc, RuntimeError) and str(exc) == "_Carrying: holds a lock"
