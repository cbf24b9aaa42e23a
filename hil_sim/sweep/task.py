"""One run of a sweep, as a worker does it: configuration, harness, the collected fields, a deadline.

:func:`run_task` is what the engine sends to a worker. It builds the run's
configuration from its overrides (``load_config(None, overrides)``), runs
:func:`hil_sim.harness.run` on the run's own virtual bus channel into a
temporary directory (or a kept one), reads the fields from the report and
returns plain data. Nothing escapes it: a run that raises is returned with
its error, and one still running at its deadline is stopped and returned
as a timeout.

The deadline is a timer that raises :class:`RunTimeout` in the run's
thread (``PyThreadState_SetAsyncExc``): it takes effect at the next Python
instruction, which a lockstep run executes constantly; a run blocked in a
C call would only see it when that call returns. ``RunTimeout`` is a
``BaseException``, so the runner's ``except Exception`` clauses (which keep
a robot's loop alive) do not swallow it.

A deadline that fired is never taken back with ``SetAsyncExc(thread, NULL)``:
on CPython 3.11 that leaves the interpreter's "asynchronous exception
pending" flag set for good (only a thread that takes a pending exception
clears it), and then the whole process services the eval breaker at every
check and, under ``sys.setprofile``, the first function called never starts
(3.11 dispatches its RESUME again after each service): a hang. What is still
pending is replaced by a marker that the run's thread takes at once.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypedDict

from hil_sim.sweep.fields import read_field
from hil_sim.sweep.plan import RunTask

__all__ = ["RunOutcome", "RunTimeout", "deadline", "run_task"]


class RunTimeout(BaseException):
    """A run went past its deadline (raised in its thread by :func:`deadline`)."""


class RunOutcome(TypedDict):
    """What a worker sends back for one run."""

    id: str
    values: list[Any]
    error: str | None
    wall_s: float


class _Taken(BaseException):
    """Replaces a fired :class:`RunTimeout` not raised yet, to be taken at once (see :meth:`_Deadline.finish`)."""


def _nothing() -> None:
    """A call: the interpreter looks for a pending asynchronous exception at every one."""


class _Deadline:
    """State shared by the run's thread and its timer (under one lock)."""

    def __init__(self, thread_id: int) -> None:
        self.thread_id = thread_id
        self.lock = threading.Lock()
        self.finished = False
        self.fired = False

    def fire(self) -> None:
        with self.lock:
            if self.finished:
                return
            self.fired = True
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread_id), ctypes.py_object(RunTimeout))

    def finish(self) -> None:
        """In the run's thread, once the block is over: the timer fires no more, and nothing stays pending.

        A :class:`RunTimeout` that fired and is raised before the marker is
        set (at any call from here on) ends the block as a timeout, as one
        raised in the block does.
        """
        with self.lock:
            self.finished = True
            fired = self.fired
        if not fired:
            return
        # Fired, maybe raised already. Whatever is pending is replaced by the marker, which this thread takes
        # at the next check (right after this call): the interpreter's pending flag is cleared by the taking.
        try:
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread_id), ctypes.py_object(_Taken))
            _nothing()
        except _Taken:
            pass


@contextmanager
def deadline(timeout_s: float | None) -> Iterator[None]:
    """Raise :class:`RunTimeout` in this thread if the block is still running after ``timeout_s``.

    ``None``: no deadline.
    """
    if timeout_s is None:
        yield
        return
    state = _Deadline(threading.get_ident())
    timer = threading.Timer(timeout_s, state.fire)
    timer.daemon = True
    timer.name = "difftrack-run-deadline"
    timer.start()
    try:
        yield
    finally:
        try:
            state.finish()
        finally:
            timer.cancel()
            timer.join()


def describe(exc: BaseException) -> str:
    """One line for a run's ``error`` column: the type and the message, no newlines."""
    text = f"{type(exc).__name__}: {exc}".replace("\r", " ").replace("\n", " ")
    return text[:500]


def run_task(task: RunTask, out_dir: str | None = None, plot: bool = False) -> RunOutcome:
    """Run one sweep run in simulated (or wall) time and collect its fields.

    Parameters
    ----------
    task
        The run.
    out_dir
        Keep the run directory here (trace, ``can.log``, ``run-config.toml``,
        ``report.json``); ``None``: a temporary one, removed afterwards.
    plot
        Also draw ``plot.png`` (kept runs).

    Returns
    -------
    RunOutcome
        The fields in ``task.fields`` order (``None`` where the report has
        none), or the error; the wall time either way.
    """
    from hil_sim.harness import RunOptions
    from hil_sim.harness import run as harness_run
    from hil_sim.run_config import load_config

    t0 = time.perf_counter()
    values: list[Any] = [None] * len(task.fields)
    error: str | None = None
    where = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix=f"difftrack-sweep-{task.id}-"))
    try:
        with deadline(task.timeout_s):
            config = load_config(None, task.overrides)
            report = harness_run(config, RunOptions(plant=task.plant, clock=task.clock, bus=task.bus,
                                                    out_dir=where, progress=False, plot=plot)).report
        values = [read_field(report, f) for f in task.fields]
    except RunTimeout:
        error = f"timeout: still running after {task.timeout_s:g} s"
    except Exception as exc:  # noqa: BLE001 - a failed run is a row of the results, not the end of the sweep
        error = describe(exc)
    finally:
        if out_dir is None:
            shutil.rmtree(where, ignore_errors=True)
    return {"id": task.id, "values": values, "error": error, "wall_s": time.perf_counter() - t0}
