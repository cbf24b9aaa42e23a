"""A real gpsd on loopback for the tests: through gpsfake (a log replayed) or reading a UDP source (live).

Both run in a process group of their own, so that stopping them ends gpsd
too (gpsfake spawns gpsd as its child). Tests that need them skip with the
reason when gpsd or gpsfake are not installed (Debian: ``gpsd`` and
``gpsd-clients``), except in CI: ``.ci/run`` installs both and sets
``DIFFTRACK_REQUIRE_GPSD=1``, and there a missing one fails the test.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from link.gnss.gnss_config import GnssConfig
from link.gnss.gpsd_reader import GpsdReader
from link.mavlink.mission import LocalOrigin

ORIGIN = LocalOrigin(-35.363262, 149.165237, 584.0)


def require(*programs: str) -> None:
    """Skip the test unless every program is on the PATH (gpsd lives in /usr/sbin); in CI, fail instead."""
    path = os.environ.get("PATH", "") + os.pathsep + "/usr/sbin"
    missing = [p for p in programs if shutil.which(p, path=path) is None]
    if missing:
        why = f"{', '.join(missing)} not installed (Debian packages gpsd and gpsd-clients)"
        if os.environ.get("DIFFTRACK_REQUIRE_GPSD") == "1":
            pytest.fail(f"{why}: .ci/run installs them")
        pytest.skip(why)


def gpsd_path() -> str:
    found = shutil.which("gpsd", path=os.environ.get("PATH", "") + os.pathsep + "/usr/sbin")
    assert found is not None
    return found


def free_port(kind: socket.SocketKind = socket.SOCK_STREAM) -> int:
    """A port free on 127.0.0.1 now (the OS picks it)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM to the process group the test started (gpsfake stops its gpsd), SIGKILL to what is left."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass


@contextmanager
def gpsfake(log: Path, port: int, *, cycle_s: float = 0.01) -> Iterator[subprocess.Popen[bytes]]:
    """gpsfake replaying ``log`` once into its own gpsd listening on ``127.0.0.1:port``.

    Pipe mode (``-p``): gpsfake's own client makes gpsd open the fake device
    and waits 1.4 s before the first sentence, time for the reader to connect.
    """
    proc = subprocess.Popen(
        ["gpsfake", "-1", "-p", "-q", "-P", str(port), "-W", "5", "-c", str(cycle_s), "-s", "115200", str(log)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        yield proc
    finally:
        _stop_group(proc)


@contextmanager
def gpsd_udp(port: int, udp_port: int, tmp: Path) -> Iterator[subprocess.Popen[bytes]]:
    """gpsd in the foreground reading NMEA datagrams on ``udp://127.0.0.1:udp_port``, JSON on ``port``."""
    env = dict(os.environ, GPSD_SHM_KEY=f"0x4770{port & 0xFFFF:04X}")   # gpsfake's rule: a key per port
    proc = subprocess.Popen(
        [gpsd_path(), "-N", "-n", "-b", "-S", str(port), "-F", str(tmp / f"gpsd-{port}.sock"),
         f"udp://127.0.0.1:{udp_port}"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        start_new_session=True)
    try:
        yield proc
    finally:
        _stop_group(proc)


def reader(port: int, **overrides: object) -> GpsdReader:
    """A reader of ``127.0.0.1:port`` with short back-offs (tests wait for gpsd to come up)."""
    settings: dict[str, object] = {"port": port, "backoff_initial_s": 0.05, "backoff_max_s": 0.2, **overrides}
    return GpsdReader(GnssConfig(**settings), ORIGIN)  # type: ignore[arg-type]


def wait_for(predicate: object, timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll ``predicate()`` until it is true or ``timeout_s`` passes (a deadline, not a timing assertion)."""
    assert callable(predicate)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())
