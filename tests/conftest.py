"""Project-wide test fixtures.

``no_leaks`` (autouse) fails a test that leaves behind, from its own run
(setup, call, teardown of its function-scoped fixtures):

* an open python-can bus (any :class:`can.BusABC` not shut down), the
  back-to-back pattern of python-can's own suite;
* a child process still alive or not reaped (zombie), except
  multiprocessing's own long-lived helpers (resource tracker, forkserver);
* a thread still running after a short grace period, except the few a
  library keeps for the life of the process (dask.distributed's offload
  executor).

What leaked is cleaned up (bus shut down, process killed and reaped) so one
leak does not cascade into later tests. Buses and processes created by
module- or session-scoped fixtures are outside any one test and not checked.
A bus nobody references any more was already shut down by python-can's own
``__del__`` (which logs a warning) and is not reported.
Mark a test ``@pytest.mark.allow_leaks`` to opt out (say why beside it).

``free_udp_port`` gives a UDP port free on loopback, for tests that open a
``udp:PORT`` bus (each test its own port, so parallel helpers never meet).
"""

from __future__ import annotations

import functools
import itertools
import os
import signal
import socket
import threading
import time
import weakref
from collections.abc import Iterator
from typing import Any

import can
import pytest

_THREAD_GRACE_S = 1.0
#: Threads a library keeps for the life of the process, once started (like multiprocessing's helpers):
#: dask.distributed's offload executor, started by the first client or cluster.
_PROCESS_WIDE_THREADS = ("Dask-Offload",)
_PROCESS_GRACE_S = 1.0

_bus_seq = itertools.count()
_buses: list[tuple[int, weakref.ref[can.BusABC]]] = []
_buses_lock = threading.Lock()
_original_bus_init = can.BusABC.__init__


@functools.wraps(_original_bus_init)
def _tracking_bus_init(self: can.BusABC, *args: Any, **kwargs: Any) -> None:
    _original_bus_init(self, *args, **kwargs)
    with _buses_lock:
        _buses.append((next(_bus_seq), weakref.ref(self)))


can.BusABC.__init__ = _tracking_bus_init  # type: ignore[method-assign]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "allow_leaks: do not fail this test for leaked buses/processes/threads")


def _next_bus_seq() -> int:
    with _buses_lock:
        alive = [(s, r) for s, r in _buses if r() is not None]
        _buses[:] = alive
        return _buses[-1][0] + 1 if _buses else 0


def _open_buses_since(seq: int) -> list[can.BusABC]:
    with _buses_lock:
        found = [r() for s, r in _buses if s >= seq]
    return [b for b in found if b is not None and not getattr(b, "_is_shutdown", True)]


def _children() -> set[int]:
    pids: set[int] = set()
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return pids
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/children", encoding="ascii") as fh:
                pids.update(int(p) for p in fh.read().split())
        except OSError:
            continue
    return pids


def _multiprocessing_helpers() -> set[int]:
    pids: set[int] = set()
    try:
        from multiprocessing import forkserver, resource_tracker
        tracker_pid = getattr(resource_tracker._resource_tracker, "_pid", None)
        fs_pid = getattr(forkserver._forkserver, "_forkserver_pid", None)
        pids.update(p for p in (tracker_pid, fs_pid) if p)
    except (ImportError, AttributeError):
        pass
    return pids


def _describe(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            cmd = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return f"pid {pid}"
    return f"pid {pid} state {state} {cmd[:120]!r}"


def _reap(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        pass
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


@pytest.fixture(autouse=True)
def no_leaks(request: pytest.FixtureRequest) -> Iterator[None]:
    """Fail the test if it leaks an open CAN bus, a child process or a thread."""
    seq = _next_bus_seq()
    children_before = _children()
    threads_before = set(threading.enumerate())
    yield
    if request.node.get_closest_marker("allow_leaks") is not None:
        return
    problems: list[str] = []

    for bus in _open_buses_since(seq):
        problems.append(f"open CAN bus {type(bus).__name__} ({bus.channel_info})")
        try:
            bus.shutdown()
        except Exception as exc:  # noqa: BLE001 - cleanup must go on
            problems.append(f"  ... and its shutdown raised {exc!r}")

    deadline = time.monotonic() + _THREAD_GRACE_S
    for thread in set(threading.enumerate()) - threads_before:
        if thread.name.startswith(_PROCESS_WIDE_THREADS):
            continue
        thread.join(max(0.0, deadline - time.monotonic()))
        if thread.is_alive():
            problems.append(f"running thread {thread.name!r} (daemon={thread.daemon})")

    new = _children() - children_before - _multiprocessing_helpers()
    deadline = time.monotonic() + _PROCESS_GRACE_S
    while new and time.monotonic() < deadline:
        time.sleep(0.02)  # a child may be exiting right now; it is still ours to reap
        new = _children() - children_before - _multiprocessing_helpers()
    for pid in sorted(new):
        problems.append(f"child process {_describe(pid)}")
        _reap(pid)

    if problems:
        pytest.fail("test leaked:\n  " + "\n  ".join(problems), pytrace=False)


@pytest.fixture
def free_udp_port() -> int:
    """A UDP port number currently free on IPv6 loopback."""
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as sock:
        sock.bind(("::1", 0))
        return int(sock.getsockname()[1])
