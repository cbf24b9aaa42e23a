"""A ``difftrack run --bus udp`` killed with SIGKILL keeps its streamed trace and leaves no emulator behind."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil_sim.campaign.run_cases import processes_mentioning

pytestmark = pytest.mark.wall


def _trace_rows(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


def test_sigkilled_udp_run_keeps_its_trace_rows_and_its_emulator_exits(tmp_path: Path, free_udp_port: int) -> None:
    out = tmp_path / "killed-run"
    proc = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "run", "--bus", f"udp:{free_udp_port}",
                             "--no-progress", "--no-plot", "--out", str(out),
                             "--set", "failsafe.encoder_timeout_s=0.3", "--set", "failsafe.heartbeat_timeout_s=0.6"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while _trace_rows(out / "trace.csv") < 40 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert processes_mentioning(str(out / "run-config.toml")), "the emulator child did not start"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    rows = _trace_rows(out / "trace.csv")
    # Rows are streamed as the cycles run (2 s at T = 0.05 s is 40), not kept until the end.
    assert rows >= 40
    deadline = time.monotonic() + 10
    while processes_mentioning(str(out / "run-config.toml")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_mentioning(str(out / "run-config.toml")) == [], "the emulator outlived its parent"
    assert (out / "emulator.json").exists()  # it ended by itself and wrote its summary
