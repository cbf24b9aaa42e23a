"""Processes of the wall-time cases: start, watch, kill (by pid), restart, always reap.

:class:`Children` owns every process a case starts and kills what is left
when the case ends, whatever happened, so no case leaves a process behind.
Times are on the monotonic clock, which the emulator's logs and truth, the
controller's cycles and logs, and this module share (CLOCK_MONOTONIC is
system-wide).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from hil_sim.campaign.logcheck import read_trace


def _renice(increment: int) -> None:
    """In the child before exec: change its niceness, or keep it when not permitted."""
    try:
        os.nice(increment)
    except OSError:
        pass


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct UDP ports free on IPv6 loopback a moment ago (each case its own).

    The sockets are held open together while the ports are chosen: ports
    picked one after the other may come back equal once the first is closed,
    and two cases on one port would talk to each other's processes.
    """
    socks = [socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for sock in socks:
            sock.bind(("::1", 0))
        return [int(sock.getsockname()[1]) for sock in socks]
    finally:
        for sock in socks:
            sock.close()


@dataclass(slots=True)
class Child:
    """One started process, its name, and where its stderr goes."""

    name: str
    popen: subprocess.Popen[bytes]
    stderr_path: Path

    @property
    def returncode(self) -> int | None:
        """Exit status once reaped (negative: killed by that signal)."""
        return self.popen.poll()

    def stderr(self) -> str:
        """What the process wrote to stderr."""
        try:
            return self.stderr_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""


@dataclass(slots=True)
class Children:
    """The processes of one case; a context manager that reaps them all on exit."""

    out_dir: Path
    children: list[Child] = field(default_factory=list)

    def start(self, name: str, argv: list[str], *, nice: int = 0) -> Child:
        """Start ``argv`` with stdin closed, stdout and stderr to ``<name>.stdout``/``.stderr``.

        ``nice`` is added to the child's niceness (negative: more CPU share against
        other work; needs the privilege, else the child runs at the usual niceness).
        """
        err = self.out_dir / f"{name}.stderr"
        with open(self.out_dir / f"{name}.stdout", "wb") as out_fh, open(err, "wb") as err_fh:
            popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out_fh, stderr=err_fh,
                                     preexec_fn=(lambda: _renice(nice)) if nice else None)
        child = Child(name, popen, err)
        self.children.append(child)
        return child

    def kill(self, child: Child) -> float:
        """SIGKILL ``child`` (by its pid) and reap it; the monotonic time of the kill."""
        t = time.monotonic()
        if child.popen.poll() is None:
            os.kill(child.popen.pid, signal.SIGKILL)
        child.popen.wait()
        return t

    def stop(self, child: Child, timeout_s: float = 10.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; the exit status."""
        if child.popen.poll() is None:
            child.popen.send_signal(signal.SIGTERM)
            try:
                child.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill(child)
        return int(child.popen.returncode)

    def wait(self, child: Child, timeout_s: float) -> int | None:
        """Wait for ``child`` to exit by itself; its status, or ``None`` on time-out."""
        try:
            return int(child.popen.wait(timeout=timeout_s))
        except subprocess.TimeoutExpired:
            return None

    def __enter__(self) -> Children:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for child in self.children:
            if child.popen.poll() is None:
                self.kill(child)


def emulator_argv(bus: str, config: Path, out_dir: Path, tag: str) -> list[str]:
    """``difftrack emulator`` with its log, truth, summary and ready files named after ``tag``."""
    return [sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus, "--config", str(config),
            "--log", str(out_dir / f"{tag}.log"), "--truth", str(out_dir / f"{tag}-truth.csv"),
            "--summary", str(out_dir / f"{tag}.json"), "--ready", str(out_dir / f"{tag}.ready")]


def controller_argv(bus: str, config: Path, out_dir: Path, policy: dict[str, Any], max_duration_s: float) -> list[str]:
    """The campaign's controller process (:mod:`hil_sim.campaign.controller_main`)."""
    return [sys.executable, "-m", "hil_sim.campaign.controller_main", "--bus", bus, "--config", str(config),
            "--out", str(out_dir), "--policy", json.dumps(policy), "--max-duration", str(max_duration_s)]


def wait_until(predicate: Callable[[], bool], timeout_s: float, *, alive: tuple[Child, ...] = (),
               poll_s: float = 0.02) -> bool:
    """Poll ``predicate`` until true; ``False`` on time-out or when one of ``alive`` exits."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        if any(c.popen.poll() is not None for c in alive):
            return predicate()
        time.sleep(poll_s)
    return predicate()


def max_ref_k(trace_path: Path) -> int:
    """Largest reference step in a trace being written (-1 when none yet)."""
    try:
        rows = read_trace(trace_path)
    except (OSError, ValueError, KeyError):
        return -1
    best = -1
    for r in rows:
        try:
            best = max(best, int(r["ref_k"]))
        except (KeyError, ValueError, TypeError):
            continue
    return best


def back_in_auto_s(trace_path: Path) -> float:
    """How long a trace being written has been in AUTO since it came back to it after leaving it (0: not yet)."""
    try:
        rows = read_trace(trace_path)
    except (OSError, ValueError, KeyError):
        return 0.0
    was_auto = left = False
    since: float | None = None
    latest = 0.0
    for r in rows:
        auto = r.get("state") == "AUTO"
        if not auto:
            left, since = left or was_auto, None
        elif left:
            try:
                latest = float(r["t_s"])
            except (KeyError, ValueError, TypeError):
                continue
            since = latest if since is None else since
        was_auto = was_auto or auto
    return 0.0 if since is None else latest - since
