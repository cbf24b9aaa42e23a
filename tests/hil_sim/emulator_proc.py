"""Test helper: ``difftrack emulator`` in a process of its own on a test's udp port.

Not a test module. The emulator runs as shipped (``python -m hil_sim.cli
emulator``); :func:`running_emulator` waits for its ready file and stops it with
SIGTERM, returning its stderr for the caller to check.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can

from link.bus import UDP_GROUP


@dataclass
class EmulatorProcess:
    """A running emulator: its process, bus spec, and (after the block) its stderr."""

    proc: subprocess.Popen[str]
    bus_spec: str
    port: int
    stderr: str = ""


@contextlib.contextmanager
def running_emulator(tmp: Path, port: int, *overrides: str, duration_s: float = 120.0,
                     summary: Path | None = None) -> Iterator[EmulatorProcess]:
    """``difftrack emulator --bus udp:PORT`` with ``--set`` overrides, until the block ends."""
    ready = tmp / f"emulator-{port}.ready"
    argv = [sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", f"udp:{port}", "--duration",
            str(duration_s), "--ready", str(ready)]
    if summary is not None:
        argv += ["--summary", str(summary)]
    for o in overrides:
        argv += ["--set", o]
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    emu = EmulatorProcess(proc, f"udp:{port}", port)
    try:
        deadline = time.monotonic() + 30.0
        while not ready.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the emulator did not start: {proc.communicate(timeout=5)[1]}")
            time.sleep(0.02)
        yield emu
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            _, emu.stderr = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, emu.stderr = proc.communicate(timeout=5)


def udp_bus(port: int) -> can.BusABC:
    """A python-can bus of the test's own on the interface-local group (what a third-party
    client is handed instead of its own ``get_can_bus()``)."""
    return can.Bus(interface="udp_multicast", channel=UDP_GROUP, port=port)
