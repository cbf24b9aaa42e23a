"""MAVProxy, a real ground station, driven as a person drives it: commands on its console, its output read.

The fault campaign's parameter-file row (:mod:`hil_sim.campaign.mavproxy_cases`)
and the tests' MAVProxy scenarios use it. MAVProxy is not a dependency of the
bench (``pip install 'difftrack[test]'`` brings the pinned version):
:func:`mavproxy_script` says whether it is there.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

#: The modules MAVProxy loads: its defaults without the ones that want a display or a serial port.
MAVPROXY_MODULES = ("log,signing,wp,rally,fence,ftp,param,relay,tuneopt,arm,mode,calibration,rc,"
                    "auxopt,misc,cmdlong,battery,output,layout")


def mavproxy_script() -> str | None:
    """Path of ``mavproxy.py`` beside this interpreter, or on PATH."""
    local = Path(sys.executable).parent / "mavproxy.py"
    if local.exists():
        return str(local)
    return shutil.which("mavproxy.py")


class MavproxyProcess:
    """MAVProxy as a real ground station, driven like a person would.

    Started interactive with ``--no-state`` and ``HOME`` in a temporary
    directory (hermetic). Output is collected by a reader thread;
    :meth:`wait_for` keeps calling ``pump`` (the test's vehicle loop) while
    it waits, so the endpoint is serviced the whole time. Remember that
    MAVProxy's exit status is always 1.
    """

    def __init__(self, master: str, home: Path, *, cmds: Iterable[str] = (),
                 modules: str = MAVPROXY_MODULES) -> None:
        script = mavproxy_script()
        if script is None:
            raise FileNotFoundError("mavproxy.py not installed")
        env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
        env.pop("DISPLAY", None)
        args = [sys.executable, script, f"--master={master}", "--no-state",
                f"--default-modules={modules}"]
        cmd_text = "; ".join(cmds)
        if cmd_text:
            args.append(f"--cmd={cmd_text}")
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, cwd=home, env=env)
        self._chunks: list[str] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while True:
            try:
                data = os.read(fd, 4096)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                self._chunks.append(data.decode("utf-8", "replace"))

    @property
    def output(self) -> str:
        with self._lock:
            return "".join(self._chunks)

    def mark(self) -> int:
        """Position in the output, for waiting on text that comes after it."""
        return len(self.output)

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()

    def wait_for(self, needles: Iterable[str], timeout_s: float, pump: Callable[[], None],
                 since: int = 0) -> bool:
        """Pump until every needle appears in the output after ``since``."""
        wanted = list(needles)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            text = self.output[since:]
            if all(n in text for n in wanted):
                return True
            if self.proc.poll() is not None:
                return False
            pump()
            time.sleep(0.01)
        text = self.output[since:]
        return all(n in text for n in wanted)

    def pump_for(self, seconds: float, pump: Callable[[], None]) -> None:
        """Keep the vehicle loop running for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            pump()
            time.sleep(0.01)

    def close(self) -> None:
        """Close stdin (MAVProxy quits on EOF), then kill by PID if it lingers."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self._reader.join(timeout=2)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
