"""The fan-out engine: tasks on dask.distributed (or in this process), results as they finish.

Every bench that runs many independent runs (``difftrack sweep``, ``bench
tracking``, the simulated cases of ``bench faults``, the tuning grid) hands
them to an :class:`Engine`:

- by default an embedded ``LocalCluster``: one single-threaded worker
  process per core, everything on 127.0.0.1 (scheduler, workers, nannies and
  their HTTP endpoints on ephemeral ports; the dashboard is served only when
  its dependency, bokeh, is installed, and then on 127.0.0.1 too);
- ``scheduler="tcp://HOST:PORT"`` (or the environment variable
  :data:`ENV_SCHEDULER`): a cluster started elsewhere with ``dask scheduler``
  / ``dask worker``, or by a deployment project (dask-jobqueue,
  dask-kubernetes). Its workers need difftrack installed, the same version;
- ``workers=0``: in this process, one task at a time, on one helper thread
  (so the run's own SIGINT handling stays out of the way and Ctrl-C stops the
  whole sweep).

:meth:`Engine.map_unordered` keeps a bounded number of futures in flight
(twice the cluster's threads, re-read as workers come and go) and yields each
result as it arrives, so the client holds O(workers) tasks, never the whole
sweep. A worker that dies costs only its tasks: the scheduler reschedules
them on the others (after ``distributed.scheduler.allowed-failures`` deaths
of the same task it gives up, and the task's failure is reported).

On a cluster, items go in batches (issue 31): one task runs a few items one
after the other on its worker and returns each one's result (or the
exception it raised), so the cost of a task (submission, scheduling,
collection) is paid once per batch. The first tasks carry one item each; a
batch then holds as many items as fill about :data:`BATCH_TARGET_S` of the
worker's time at the mean item time measured so far (at most
:data:`MAX_BATCH`). An item that raises is reported alone; a task lost
outright (a worker lost too often) reports each of its items as failed.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import functools
import importlib.util
import logging
import math
import os
import pickle
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Generic, TypeVar

from hil_sim.errors import SimError

__all__ = ["ENV_SCHEDULER", "Engine", "EngineError", "EngineOptions", "add_engine_arguments", "options_from_args"]

#: The environment variable naming a scheduler when ``--scheduler`` is not given.
ENV_SCHEDULER = "DIFFTRACK_SCHEDULER"
#: How long to wait for a remote scheduler to answer and for its first worker.
CONNECT_TIMEOUT_S = 30.0
#: Worker time a batch of items aims at: long beside a task's own cost (a few ms), short beside a sweep.
BATCH_TARGET_S = 0.5
#: Items in one task, at most.
MAX_BATCH = 64

T = TypeVar("T")
R = TypeVar("R")
log = logging.getLogger(__name__)
#: In this process, a stop (Ctrl-C, SIGTERM) lets the running task end by itself for up to this long.
STOP_GRACE_S = 2.0


class EngineError(SimError):
    """The cluster cannot be used: no scheduler at the address, or workers without difftrack."""


@dataclass(frozen=True, slots=True)
class EngineOptions:
    """Where the tasks run.

    Attributes
    ----------
    scheduler
        A scheduler's address (``tcp://HOST:PORT``); ``None``: the
        environment variable :data:`ENV_SCHEDULER`, else an embedded
        ``LocalCluster``.
    workers
        Worker processes of the embedded cluster (``None``: one per core);
        ``0``: in this process.
    in_flight_per_thread
        Futures kept in flight per worker thread.
    """

    scheduler: str | None = None
    workers: int | None = None
    in_flight_per_thread: int = 2

    def address(self) -> str | None:
        """The scheduler to use, or ``None`` for an embedded cluster (or this process)."""
        return self.scheduler or os.environ.get(ENV_SCHEDULER) or None


def _probe() -> str:
    """Run on each worker: that it can import the runs' code, and its difftrack version."""
    from importlib.metadata import PackageNotFoundError, version

    importlib.import_module("hil_sim.sweep.task")
    try:
        return version("difftrack")
    except PackageNotFoundError:
        return "unknown"


def _local_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("difftrack")
    except PackageNotFoundError:
        return "unknown"


class Engine(Generic[T, R]):
    """A pool of workers for independent tasks (a context manager: it starts and stops the cluster).

    Parameters
    ----------
    options
        Where to run.
    label
        Prefix of the tasks' keys on the scheduler (what its dashboard shows).
    """

    def __init__(self, options: EngineOptions = EngineOptions(), *, label: str = "difftrack") -> None:
        self.options = options
        self.label = label
        self.description = ""
        self.dashboard: str | None = None
        self._client: Any = None
        self._cluster: Any = None
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._token = uuid.uuid4().hex[:8]
        #: The in-process engine's helper thread while it runs a task (Ctrl-C interrupts it).
        self._helper: int | None = None

    @property
    def in_process(self) -> bool:
        """Whether tasks run in this process (``workers=0`` and no scheduler)."""
        return self.options.address() is None and self.options.workers == 0

    def __enter__(self) -> Engine[T, R]:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> None:
        """Start the embedded cluster or connect to the scheduler.

        Raises
        ------
        EngineError
            The scheduler cannot be reached, has no worker within
            :data:`CONNECT_TIMEOUT_S`, or its workers cannot import difftrack.
        """
        if self.in_process:
            self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="difftrack-run")
            self.description = "in this process"
            return
        distributed: Any = importlib.import_module("distributed")  # untyped: its objects are Any here
        Client, LocalCluster = distributed.Client, distributed.LocalCluster  # noqa: N806 - their own names

        # difftrack's own logging is at INFO; the cluster's start and stop messages are not news.
        logging.getLogger("distributed").setLevel(logging.WARNING)

        address = self.options.address()
        if address is None:
            n = self.options.workers or os.cpu_count() or 1
            has_bokeh = importlib.util.find_spec("bokeh") is not None
            # Every listener on loopback, on a port of its own: ":8787" would mean all interfaces. The
            # workers start with SIGINT ignored: a terminal's Ctrl-C reaches the whole process group, and
            # stopping them is the client's to do (no worker traceback).
            with _children_ignore_sigint():
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0",
                                             worker_dashboard_address=None, silence_logs=logging.ERROR)
            self._client = Client(self._cluster, set_as_default=False)
            self.description = f"embedded LocalCluster, {n} worker process{'es' if n != 1 else ''} on 127.0.0.1"
            if has_bokeh:
                self.dashboard = str(self._client.dashboard_link)
        else:
            try:
                self._client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
                self._client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                self.close()
                raise EngineError(f"no Dask scheduler with workers at {address} ({type(exc).__name__}: {exc})") \
                    from exc
            self.description = f"Dask scheduler {address}"
        try:
            versions = self._client.run(_probe)
        except Exception as exc:
            self.close()
            raise EngineError(f"the workers cannot run difftrack's tasks ({type(exc).__name__}: {exc}); "
                              "install difftrack on them") from exc
        mine = _local_version()
        other = sorted({v for v in versions.values() if v != mine})
        if other:
            log.warning("workers run difftrack %s, this client %s", ", ".join(other), mine)
        if address is not None:
            self.description += f", {len(versions)} worker{'s' if len(versions) != 1 else ''} at start"

    def close(self) -> None:
        """Stop the embedded cluster (or disconnect); idempotent."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        # Stopping (a sweep done, or stopped by a signal while its workers run): the nannies' notes
        # that a busy worker had to be killed are not news.
        logging.getLogger("distributed").setLevel(logging.ERROR)
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def wait_for_workers(self, n: int, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        """Block until the cluster has ``n`` workers (nothing to wait for in this process)."""
        if self._client is not None:
            self._client.wait_for_workers(n, timeout=timeout_s)

    def threads(self) -> int:
        """Worker threads in the cluster now (1 in this process)."""
        if self._client is None:
            return 1
        return max(1, int(sum(self._client.nthreads().values())))

    def map_unordered(self, fn: Callable[[T], R], items: Iterable[T], *, key: Callable[[T], str],
                      on_failure: Callable[[T, BaseException], R]) -> Iterator[tuple[T, R]]:
        """Run ``fn`` on every item; yield ``(item, result)`` as each finishes.

        Parameters
        ----------
        fn
            A module-level function (it is pickled by reference for the workers).
        items
            Consumed lazily: at most a bounded number of them are submitted at once.
        key
            A short name of an item (the task's key on the scheduler, made unique).
        on_failure
            The result of an item whose task failed outside ``fn`` (a worker
            lost too often, a cancelled or unpicklable task, or ``fn`` raising).
        """
        if self._pool is not None:
            yield from self._map_here(self._pool, fn, items, on_failure)
            return
        if self._client is None:
            raise EngineError("the engine is not started (use it as a context manager)")
        yield from self._map_dask(fn, items, key, on_failure)

    def _map_dask(self, fn: Callable[[T], R], items: Iterable[T], key: Callable[[T], str],
                  on_failure: Callable[[T, BaseException], R]) -> Iterator[tuple[T, R]]:
        as_completed: Any = importlib.import_module("distributed").as_completed
        client = self._client
        source = iter(items)
        pending: dict[Any, list[T]] = {}
        done = as_completed(loop=client.loop)
        limit = self.options.in_flight_per_thread * self.threads() + 1
        next_check = time.monotonic() + 2.0
        seq = 0
        timing = _BatchSize()

        def submit_one() -> bool:
            nonlocal seq
            batch = [item for item in (next(source, _END) for _ in range(timing.size())) if item is not _END]
            if not batch:
                return False
            seq += 1
            fut = client.submit(_run_batch, fn, batch, key=f"{self.label}-{key(batch[0])}-{self._token}-{seq}",
                                pure=False)
            pending[fut] = batch
            done.add(fut)
            return len(batch) == timing.size()

        while len(pending) < limit and submit_one():
            pass
        try:
            for fut in done:
                batch = pending.pop(fut)
                try:
                    outcomes: list[tuple[bool, Any, float]] = fut.result()
                except Exception as exc:  # noqa: BLE001 - reported through on_failure
                    outcomes = [(False, exc, math.nan)] * len(batch)
                fut.release()
                for item, (ok, value, seconds) in zip(batch, outcomes, strict=True):
                    timing.took(seconds)
                    yield item, (value if ok else on_failure(item, value))
                if time.monotonic() >= next_check:  # workers may have joined or left
                    limit = self.options.in_flight_per_thread * self.threads() + 1
                    next_check = time.monotonic() + 2.0
                while len(pending) < limit and submit_one():
                    pass
        finally:
            if pending:
                client.cancel(list(pending))
            done.clear()

    def _map_here(self, pool: concurrent.futures.ThreadPoolExecutor, fn: Callable[[T], R], items: Iterable[T],
                  on_failure: Callable[[T, BaseException], R]) -> Iterator[tuple[T, R]]:
        for item in items:
            fut = pool.submit(self._on_helper, fn, item)
            try:
                res = fut.result()
            except BaseException as exc:
                if not isinstance(exc, Exception):  # Ctrl-C or SIGTERM here: the helper's task stops too
                    self._stop_helper(fut)
                    raise
                res = on_failure(item, exc)
            yield item, res

    def _on_helper(self, fn: Callable[[T], R], item: T) -> R:
        self._helper = threading.get_ident()
        try:
            return fn(item)
        finally:
            self._helper = None

    def _stop_helper(self, fut: concurrent.futures.Future[R]) -> None:
        """The helper's task ended by itself within :data:`STOP_GRACE_S`, or else interrupted.

        A task interrupted at an arbitrary instruction can leave what it was opening unclosed (a bus
        not shut down, reported when it is collected), and an interrupt raised while it starts a thread
        lands in that thread instead (a new thread's state carries its starter's id until it runs, and
        ``PyThreadState_SetAsyncExc`` takes the newest match): so a task that ends soon is let end.
        """
        concurrent.futures.wait([fut], timeout=STOP_GRACE_S)
        if not fut.done():
            self._interrupt_helper()

    def _interrupt_helper(self) -> None:
        """Raise ``KeyboardInterrupt`` in the task running on the helper thread (Ctrl-C on the main thread)."""
        tid = self._helper
        if tid is not None:
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(tid), ctypes.py_object(KeyboardInterrupt))

    def map(self, fn: Callable[[T], R], items: list[T], *, key: Callable[[T], str],
            on_failure: Callable[[T, BaseException], R],
            on_result: Callable[[int, T, R], None] | None = None) -> list[R]:
        """:meth:`map_unordered`, results in the order of ``items`` (for a list small enough to hold).

        ``on_result(n_done, item, result)`` is called as each arrives (progress).
        """
        out: list[Any] = [None] * len(items)
        run: Any = self.map_unordered  # over (index, item) pairs: the item types differ from T and R
        pairs = run(functools.partial(_apply_indexed, fn), list(enumerate(items)), key=lambda p: key(p[1]),
                    on_failure=lambda p, exc: (p[0], on_failure(p[1], exc)))
        for n, (pair, (i, res)) in enumerate(pairs, start=1):
            out[i] = res
            if on_result is not None:
                on_result(n, pair[1], res)
        return out


def _apply_indexed(fn: Callable[[Any], Any], pair: tuple[int, Any]) -> tuple[int, Any]:
    """``(i, fn(item))``: what :meth:`Engine.map` sends to a worker."""
    return pair[0], fn(pair[1])


@contextlib.contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """SIGINT ignored while the processes started now are (they inherit it, and Python keeps it ignored)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _BatchSize:
    """How many items the next task carries: one until an item's time is known, then about
    :data:`BATCH_TARGET_S` of work at the mean item time (1 to :data:`MAX_BATCH`)."""

    def __init__(self) -> None:
        self._total_s = 0.0
        self._timed = 0

    def took(self, seconds: float) -> None:
        """One item's time on its worker (NaN: not known, a lost task)."""
        if seconds == seconds:
            self._total_s += seconds
            self._timed += 1

    def size(self) -> int:
        """Items for the next task."""
        if self._timed == 0:
            return 1
        mean = self._total_s / self._timed
        return 1 if mean >= BATCH_TARGET_S else min(MAX_BATCH, max(1, int(BATCH_TARGET_S / max(mean, 1e-6))))


def _run_batch(fn: Callable[[Any], Any], batch: list[Any]) -> list[tuple[bool, Any, float]]:
    """On a worker: ``fn`` on each item in turn, ``(ok, result or exception, seconds)`` for each."""
    out: list[tuple[bool, Any, float]] = []
    for item in batch:
        t0 = time.perf_counter()
        try:
            out.append((True, fn(item), time.perf_counter() - t0))
        except Exception as exc:  # noqa: BLE001 - the client reports it through on_failure
            out.append((False, _picklable(exc), time.perf_counter() - t0))
    return out


def _picklable(exc: Exception) -> Exception:
    """``exc``, or a RuntimeError saying what it was when it cannot travel back to the client."""
    try:
        pickle.dumps(exc)
    except Exception:  # noqa: BLE001 - any failure to pickle
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


class _EndType:
    pass


_END: Any = _EndType()


def add_engine_arguments(parser: Any, *, workers_default: int | None = None, workers_flag: str = "--workers") -> None:
    """``--scheduler`` and ``--workers`` (or another name for the worker count) on a command's parser."""
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help=f"a running Dask scheduler (default: ${ENV_SCHEDULER}, else an embedded "
                             "LocalCluster on 127.0.0.1)")
    default = "one per core" if workers_default is None else str(workers_default)
    parser.add_argument(workers_flag, type=int, default=workers_default, metavar="N", dest="workers",
                        help=f"worker processes of the embedded cluster (default {default}; 0: in this process)")


def options_from_args(args: Any) -> EngineOptions:
    """:class:`EngineOptions` from the parsed ``--scheduler`` / ``--workers``."""
    workers = getattr(args, "workers", None)
    if workers is not None and workers < 0:
        raise EngineError(f"--workers must be >= 0, got {workers}")
    return EngineOptions(scheduler=getattr(args, "scheduler", None), workers=workers)
