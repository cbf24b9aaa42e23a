"""The CiA 402 drive tools (scan, status, clear-errors; ``difftrack drives`` on CANopen) and the pre-flight
against emulated drives running in a thread on python-can's virtual bus (wall time, tolerant waits, no timing
assertion)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator.cia402 import Cia402Emulator
from hil_sim.emulator.emulator_config import EmulatorConfig
from link.bus import open_bus
from link.cia402 import Cia402Config, Cia402Setup, tools
from link.preflight_result import PreflightError
from link.runtime.cia402_drives import Cia402Drives
from link.tools import drives_cli

#: SDO replies may take a while on a loaded machine (the default is 0.3 s).
TOLERANT = Cia402Config(sdo_timeout_s=2.0)


def _port(spec: str, log: Path, **changes: object) -> Cia402Drives:
    return Cia402Drives(spec, Cia402Setup(cia402=replace(TOLERANT, **changes)), log, preflight_period_s=0.05)


@pytest.fixture
def drives() -> Iterator[tuple[str, Cia402Emulator]]:
    channel = f"cia402-tools-{time.monotonic_ns()}"
    bus = open_bus(f"virtual:{channel}")
    emu = Cia402Emulator(bus, EmulatorConfig(), Cia402Setup(), RobotConfig(), 1)
    stop = threading.Event()
    thread = threading.Thread(target=emu.run_realtime, args=(stop,), name="cia402-emulator")
    thread.start()
    try:
        yield f"virtual:{channel}", emu
    finally:
        stop.set()
        thread.join(timeout=10.0)
        bus.shutdown()


def test_scan_finds_both_nodes_their_identity_and_402_state(drives: tuple[str, Cia402Emulator]) -> None:
    spec, _ = drives
    found = tools.scan(spec, listen_s=0.3)
    assert [n.node_id for n in found] == [1, 2]
    for n in found:
        assert n.is_402 and (n.vendor_id, n.product_code, n.serial) == (0, 0x402, n.node_id)
        assert n.state == "SWITCH ON DISABLED" and n.nmt_state == "PRE_OPERATIONAL"
    assert tools.lines(found)[0].startswith("node   1: NMT PRE_OPERATIONAL vendor 0x00000000 product 0x00000402")


def test_scan_by_heartbeat_alone(drives: tuple[str, Cia402Emulator]) -> None:
    spec, _ = drives
    found = tools.scan(spec, listen_s=0.3, probe=False)  # heartbeats every 100 ms
    assert [n.node_id for n in found] == [1, 2]


def test_status_shows_a_fault_and_clear_errors_resets_it(drives: tuple[str, Cia402Emulator]) -> None:
    spec, emu = drives
    emu.call_soon(lambda e: e.raise_fault(1, 0x2310))
    deadline = time.monotonic() + 10.0
    while emu.nodes[1].drive.error_code == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    left, right = tools.status(spec, Cia402Setup())
    assert (left.state, left.error_code) == ("SWITCH ON DISABLED", 0)
    assert (right.state, right.error_code, right.error_register) == ("FAULT", 0x2310, 1)
    assert right.dc_link_v == pytest.approx(24.0, abs=0.5) and right.mode == 0 and right.position == 0
    left, right = tools.clear_errors(spec, Cia402Setup())
    assert (right.state, right.error_code, right.detail) == ("SWITCH ON DISABLED", 0, "")


def test_the_preflight_passes_warns_without_a_deadline_and_refuses_a_fault_and_a_wrong_unit(
        drives: tuple[str, Cia402Emulator], tmp_path: Path) -> None:
    spec, emu = drives
    lines: list[str] = []
    port = Cia402Drives(spec, Cia402Setup(cia402=replace(TOLERANT, rpdo_deadline_s=None)), tmp_path / "a.log",
                        preflight_period_s=0.05, notify=lines.append)
    try:
        assert port.wait_ready(20.0)
        assert [line.split()[0] for line in lines].count("warn") == 2, lines  # the watchdog, on each drive
        assert all("watchdog" in line for line in lines if line.startswith("warn"))
    finally:
        port.close()
    emu.call_soon(lambda e: e.raise_fault(0, 0x2310))
    port = _port(spec, tmp_path / "b.log", counts_per_rev=4096)
    try:
        # The drives have 8192 increments per revolution (0x608F): a unit they do not have, and a fault.
        with pytest.raises(PreflightError, match=r"errors \(left, node 1\): error 0x2310") as info:
            port.wait_ready(20.0)
        assert {c.name for c in info.value.result.failed} == {"errors", "units"}
    finally:
        port.close()


def test_difftrack_drives_scans_and_clears_canopen_nodes(drives: tuple[str, Cia402Emulator],
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    spec, emu = drives
    common = ["--bus", spec, "--set", "drives.protocol=cia402"]
    assert drives_cli.main(["scan", "--listen", "0.3", *common]) == 0
    out = capsys.readouterr().out
    assert "CANopen (CiA 402): 2 node(s)" in out and "(left)" in out and "(right)" in out
    emu.call_soon(lambda e: e.raise_fault(0, 0x2310))
    deadline = time.monotonic() + 10.0
    while emu.nodes[0].drive.error_code == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert drives_cli.main(["clear-errors", *common]) == 0
    assert "SWITCH ON DISABLED" in capsys.readouterr().out and emu.nodes[0].drive.error_code == 0
    assert drives_cli.main(["configure", *common]) == 2  # the bring-up configures a CiA 402 drive
