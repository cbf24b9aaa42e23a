"""One worker beside the control loop, for what a cycle must never wait for.

Planning a mission, building a controller for new gains and deriving what it
needs from the reference cost time that grows with the mission (a 160,000-step
plan takes about a second): never inside a cycle of a loop with a deadline.
:class:`OffCycle` runs such a job (a call that holds what it needs, taken
between two cycles: :meth:`firmware_model.loop.FirmwareLoop.mission_job`,
:meth:`~firmware_model.loop.FirmwareLoop.reconfiguration_job`) in one worker
thread; the loop takes the result between two cycles (:class:`Ticket`) and
switches it in at O(1). One worker for every kind of job: they run one after
the other, in the order asked, and never compete with each other for the
interpreter. In simulated time (lockstep) a job runs at once, so a run stays
bit-for-bit repeatable: there is no deadline to miss there.

CPython runs one thread at a time: by default a busy worker keeps the
interpreter for 5 ms before the loop thread gets it back, which at T = 10 ms
cost 9-13 overruns and 5-6 ms median lateness while a 180,000-step plan was
built (0.5-1 s). While a job runs the switch interval is lowered to
:data:`WORKING_SWITCH_INTERVAL_S` (measured: median lateness 0.2 ms, one
overrun), and restored as soon as no job is left.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Generic, TypeVar

T = TypeVar("T")

#: The interpreter's thread switch interval while a job runs (s).
WORKING_SWITCH_INTERVAL_S = 1e-4


class Ticket(Generic[T]):
    """A job handed to :class:`OffCycle`: whether it is done, and its result (read between cycles)."""

    def __init__(self, future: Future[T] | None = None, *, value: T | None = None, error: str | None = None) -> None:
        self._future = future
        self._value = value
        self._error = error

    def done(self) -> bool:
        """The job has finished (or failed, or was cancelled before it started)."""
        return self._future is None or self._future.done()

    def cancel(self) -> None:
        """Drop a job not started yet (one that runs finishes; its result is for nobody)."""
        if self._future is not None:
            self._future.cancel()

    def result(self) -> T | str:
        """The job's result, or (it raised) one line saying what went wrong; call once :meth:`done`."""
        future = self._future
        if future is None:
            return self._value if self._error is None else self._error  # type: ignore[return-value]
        if future.cancelled():
            return "cancelled"
        try:
            return future.result()
        except Exception as exc:  # noqa: BLE001 - a bug in a job must not reach the loop
            return f"{type(exc).__name__}: {exc}"


class OffCycle:
    """Runs jobs beside the loop in one worker thread (``background``), or at once (lockstep).

    Parameters
    ----------
    background
        A worker thread (wall time); ``False``: each job runs inside :meth:`submit`.
    """

    def __init__(self, *, background: bool) -> None:
        self.background = background
        self._executor = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="off-cycle")
                          if background else None)
        self._lock = threading.Lock()
        self._running = 0
        self._saved_switch_s: float | None = None
        #: Jobs asked for so far.
        self.jobs = 0

    def submit(self, job: Callable[[], T]) -> Ticket[T]:
        """Run ``job`` beside the loop (call between two cycles); its ticket."""
        self.jobs += 1
        if self._executor is None:
            try:
                return Ticket(value=job())
            except Exception as exc:  # noqa: BLE001 - as in the worker
                return Ticket(error=f"{type(exc).__name__}: {exc}")
        with self._lock:
            if self._running == 0 and self._saved_switch_s is None:
                self._saved_switch_s = sys.getswitchinterval()
                sys.setswitchinterval(WORKING_SWITCH_INTERVAL_S)
            self._running += 1
        future = self._executor.submit(job)
        future.add_done_callback(self._finished)
        return Ticket(future)

    @property
    def busy(self) -> bool:
        """A job is waiting or running."""
        return self._running > 0

    def _finished(self, _future: Future[Any]) -> None:
        """A job ended (in the worker, or at a cancel): give the switch interval back once none is left."""
        with self._lock:
            self._running -= 1
            if self._running == 0:
                self._restore()

    def _restore(self) -> None:
        if self._saved_switch_s is not None:
            sys.setswitchinterval(self._saved_switch_s)
            self._saved_switch_s = None

    def close(self) -> None:
        """Stop the worker (a job in progress is abandoned) and give the switch interval back."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        with self._lock:
            self._restore()
