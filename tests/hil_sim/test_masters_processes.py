"""Two controllers on one bus, two drives on one node id: what the deployed processes do.

``difftrack controller`` and ``difftrack emulator`` in processes of their own
on this test's udp port (wall time, tolerant bounds), the cases of the
reliability issue: a second controller sending setpoints to our drives, and
a second emulator answering with the same node ids.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from emulator_proc import running_emulator

pytestmark = pytest.mark.wall

WIDE = ("failsafe.encoder_timeout_s=0.3", "failsafe.heartbeat_timeout_s=0.6", "failsafe.max_consecutive_overruns=none")


def _sets(*overrides: str) -> list[str]:
    return [a for o in (*WIDE, *overrides) for a in ("--set", o)]


def _controller(bus: str, out: Path, *overrides: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", bus, "--arm-auto",
                             "--no-progress", "--out", str(out), *_sets(*overrides)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def _report(out: Path) -> dict[str, object]:
    return json.loads((out / "report.json").read_text())


def _wait_armed(out: Path, timeout_s: float = 20.0) -> None:
    """Until the controller's trace has rows (it is running its cycles) and a bit more."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        trace = out / "trace.csv"
        if trace.exists() and trace.stat().st_size > 2_000:
            time.sleep(1.0)
            return
        time.sleep(0.05)
    raise AssertionError("the first controller never ran")


def test_a_second_controller_is_refused_by_its_pre_flight_and_the_first_runs_on(tmp_path: Path,
                                                                               free_udp_port: int) -> None:
    with running_emulator(tmp_path, free_udp_port) as emu:
        first = _controller(emu.bus_spec, tmp_path / "a", "scenario.duration_s=8.0")
        try:
            _wait_armed(tmp_path / "a")
            second = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", emu.bus_spec,
                                     "--arm-auto", "--no-progress", "--out", str(tmp_path / "b"), *_sets()],
                                    capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
            out_a, err_a = first.communicate(timeout=60)
        finally:
            if first.poll() is None:
                first.send_signal(signal.SIGTERM)
                first.communicate(timeout=20)
    assert second.returncode == 2, second.stdout + second.stderr
    assert "node_ids (left, node 0): another host sends this drive motion commands" in second.stderr
    assert first.returncode == 0, out_a + err_a
    report = _report(tmp_path / "a")
    assert report["completed"]
    assert not [e for e in report["events"] if any("second_master" in t for t in e["triggers"])]


def test_a_second_controller_without_pre_flight_is_refused_arming_by_the_supervisor(tmp_path: Path,
                                                                                    free_udp_port: int) -> None:
    with running_emulator(tmp_path, free_udp_port) as emu:
        first = _controller(emu.bus_spec, tmp_path / "a", "scenario.duration_s=8.0")
        try:
            _wait_armed(tmp_path / "a")
            second = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", emu.bus_spec,
                                     "--arm-auto", "--no-progress", "--out", str(tmp_path / "b"),
                                     *_sets("drives.preflight=false", "scenario.duration_s=2.0")],
                                    capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        finally:
            first.send_signal(signal.SIGTERM)
            first.communicate(timeout=30)
    refused = [e["reason"] for e in _report(tmp_path / "b")["events"] if "arming refused" in e["reason"]]
    assert refused and "another master on the bus" in refused[0], second.stdout + second.stderr
    assert second.returncode == 1  # never armed: the run did not complete


def test_two_emulators_on_the_same_node_ids_are_refused_or_trip_duplicate_node(tmp_path: Path,
                                                                              free_udp_port: int) -> None:
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    # The second drive set beats every 90 ms: never in step with the first for long (two drives
    # sending bit-identical heartbeats within 1 ms of each other look like a bus duplicating frames)
    with running_emulator(tmp_path / "one", free_udp_port) as emu:
        with running_emulator(tmp_path / "two", free_udp_port, "emulator.heartbeat_period_s=0.09"):
            refused = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", emu.bus_spec,
                                      "--arm-auto", "--no-progress", "--out", str(tmp_path / "p"), *_sets()],
                                     capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
            ran = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", emu.bus_spec,
                                  "--arm-auto", "--no-progress", "--out", str(tmp_path / "q"),
                                  *_sets("drives.preflight=false", "scenario.duration_s=3.0")],
                                 capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "node_ids (left, node 0): two drives answer with this node id" in refused.stderr
    events = _report(tmp_path / "q")["events"]
    fired = {t for e in events for t in e["triggers"]}
    assert {"duplicate_node_left", "duplicate_node_right"} <= fired, (ran.stdout + ran.stderr, events)
