"""``difftrack drives`` and the controller's pre-flight against ``difftrack emulator --bus udp:PORT``.

Each command runs as a user runs it (``python -m hil_sim.cli drives ...``,
``python -m hil_sim.cli controller ...``), the emulator in its own process
on the test's own port. Wall time; tolerant bounds.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from emulator_proc import running_emulator

pytestmark = pytest.mark.wall


def _difftrack(*argv: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hil_sim.cli", *argv], capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL)


def _rows(out: str) -> dict[int, list[str]]:
    """The table rows of scan / status output, by node id (the first column)."""
    rows = {}
    for line in out.splitlines():
        cols = line.split()
        if cols and cols[0].isdigit():
            rows[int(cols[0])] = cols
    return rows


def test_scan_and_status_list_both_drives_with_their_versions_and_rates(tmp_path: Path,
                                                                        free_udp_port: int) -> None:
    with running_emulator(tmp_path, free_udp_port) as emu:
        scan = _difftrack("drives", "scan", "--bus", emu.bus_spec)
        status = _difftrack("drives", "status", "--bus", emu.bus_spec, "--duration", "2.2", "--interval", "1.0")
    assert scan.returncode == 0, scan.stdout + scan.stderr
    rows = _rows(scan.stdout)
    assert set(rows) == {0, 1}
    for node, role in ((0, "left"), (1, "right")):
        # node role state error firmware hardware heartbeat-ms encoder-ms serial (Address discovery:
        # the default [emulator] serial_numbers)
        assert rows[node][1:6] == [role, "IDLE", "0x00000000", "0.6.10", "6.2.0"]
        assert abs(float(rows[node][6]) - 100.0) < 10.0 and abs(float(rows[node][7]) - 10.0) < 3.0
        assert rows[node][8] == f"D1F70000000{node + 1}"
    assert "2 drive(s) heard in 1 s, 2 answered Address" in scan.stdout
    assert status.returncode == 0, status.stdout + status.stderr
    srows = _rows(status.stdout)
    assert set(srows) == {0, 1}
    # node state error pos vel bus-V bus-A hb-ms enc-ms: 24 V open circuit, 0.05 A idle each
    assert srows[0][1] == "IDLE" and 23.0 < float(srows[0][5]) <= 24.0 and float(srows[0][6]) > 0.0


def test_scan_finds_an_unaddressed_drive_by_address_discovery(tmp_path: Path, free_udp_port: int) -> None:
    # The right drive on node 0x3F (63) is unaddressed in 0.6: it sends no heartbeat, answers only
    # Address (after its random delay), and scan names it by its serial number.
    with running_emulator(tmp_path, free_udp_port, "drives.node_id_right=63") as emu:
        scan = _difftrack("drives", "scan", "--bus", emu.bus_spec)
    assert scan.returncode == 0, scan.stdout + scan.stderr
    assert set(_rows(scan.stdout)) == {0}
    assert "unaddressed: the drive with serial D1F700000002 has no node id (node 0x3F)" in scan.stdout
    assert "missing: the right drive (node 1) sent no heartbeat" in scan.stdout  # where scan expects it


def test_configure_dry_run_writes_nothing_then_configure_changes_encoder_rate_and_watchdog(
        tmp_path: Path, free_udp_port: int) -> None:
    summary = tmp_path / "emulator.json"
    with running_emulator(tmp_path, free_udp_port, summary=summary) as emu:
        dry = _difftrack("drives", "configure", "--bus", emu.bus_spec, "--dry-run", "--encoder-ms", "20",
                         "--watchdog", "0.2")
        after_dry = _difftrack("drives", "scan", "--bus", emu.bus_spec)
        real = _difftrack("drives", "configure", "--bus", emu.bus_spec, "--encoder-ms", "20", "--watchdog", "0.2")
        after = _difftrack("drives", "scan", "--bus", emu.bus_spec)
    assert dry.returncode == 0, dry.stdout + dry.stderr
    assert "axis0.config.can.encoder_msg_rate_ms: 10 -> 20" in dry.stdout
    assert "axis0.config.watchdog_timeout: 0.25 -> 0.2" in dry.stdout
    assert "(dry run: nothing written)" in dry.stdout and "read back" not in dry.stdout
    assert abs(float(_rows(after_dry.stdout)[0][7]) - 10.0) < 3.0  # still 10 ms
    assert real.returncode == 0, real.stdout + real.stderr
    for node in (0, 1):
        assert f"node {node} (endpoints of firmware 0.6.10 on hardware 6.2.0)" in real.stdout
    assert real.stdout.count("read back axis0.config.can.encoder_msg_rate_ms = 20") == 2
    assert real.stdout.count("read back axis0.config.watchdog_timeout = 0.2") == 2
    assert real.stdout.count("read back axis0.config.enable_watchdog = True") == 2
    # the stream itself changed: both encoders now measured at ~20 ms
    for node in (0, 1):
        assert abs(float(_rows(after.stdout)[node][7]) - 20.0) < 4.0
    sdo = json.loads(summary.read_text())["sdo"]
    assert sdo["writes"] == 2 * 4 and sdo["unknown"] == 0  # 4 endpoints per drive, read back each


def test_configure_save_keeps_the_setting_across_the_drive_s_reboot(tmp_path: Path, free_udp_port: int) -> None:
    with running_emulator(tmp_path, free_udp_port) as emu:
        saved = _difftrack("drives", "configure", "--bus", emu.bus_spec, "--node", "1", "--heartbeat-ms", "50",
                           "--save")
    assert saved.returncode == 0, saved.stdout + saved.stderr
    assert "save_configuration called on node 1" in saved.stdout
    assert "after the reboot axis0.config.can.heartbeat_msg_rate_ms = 50" in saved.stdout
    assert "NOT KEPT" not in saved.stdout and "node 0" not in saved.stdout


def test_clear_errors_clears_a_latched_watchdog_error(tmp_path: Path, free_udp_port: int) -> None:
    # arm drive 0 by hand (one Set_Axis_State, no setpoints): its 0.25 s watchdog trips and latches
    import time

    from emulator_proc import udp_bus

    from link.odrive import AxisState, get_codec

    with running_emulator(tmp_path, free_udp_port) as emu:
        with udp_bus(free_udp_port) as bus:
            bus.send(get_codec().set_axis_state(0, AxisState.CLOSED_LOOP_CONTROL))
            time.sleep(0.6)
        cleared = _difftrack("drives", "clear-errors", "--bus", emu.bus_spec)
    assert cleared.returncode == 0, cleared.stdout + cleared.stderr
    assert "node 0: error 0x01000000 -> 0x00000000" in cleared.stdout  # WATCHDOG_TIMER_EXPIRED cleared
    assert "node 1: error 0x00000000 -> 0x00000000" in cleared.stdout


@pytest.mark.parametrize(("emulator_set", "check", "detail"), [
    ("emulator.watchdog_enabled=false", "watchdog (left, node 0)", "watchdog disabled"),
    ("emulator.encoder_period_s=0.1", "encoder_stream (left, node 0)", "period 100"),
])
def test_controller_refuses_to_arm_naming_the_check(tmp_path: Path, free_udp_port: int, emulator_set: str,
                                                    check: str, detail: str) -> None:
    with running_emulator(tmp_path, free_udp_port, emulator_set) as emu:
        ctl = _difftrack("controller", "--bus", emu.bus_spec, "--arm-auto", "--no-progress", "--out",
                         str(tmp_path / "run"))
    assert ctl.returncode == 2, ctl.stdout + ctl.stderr
    assert "pre-flight refused arming" in ctl.stderr and check in ctl.stderr and detail in ctl.stderr
    assert "no bench" not in ctl.stderr
    assert not (tmp_path / "run" / "report.json").exists()  # nothing ran


def test_controller_pre_flight_passes_on_the_bench_emulator_and_is_in_the_report(tmp_path: Path,
                                                                                free_udp_port: int) -> None:
    common = ("--set", "scenario.duration_s=1.0", "--set", "failsafe.encoder_timeout_s=0.3",
              "--set", "failsafe.heartbeat_timeout_s=0.6", "--set", "failsafe.max_consecutive_overruns=none")
    with running_emulator(tmp_path, free_udp_port) as emu:
        ctl = _difftrack("controller", "--bus", emu.bus_spec, "--arm-auto", "--no-progress", "--out",
                         str(tmp_path / "run"), *common)
    assert ctl.returncode == 0, ctl.stdout + ctl.stderr
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    pre = report["preflight"]
    assert pre["ok"] and len(pre["checks"]) == 12  # 6 checks x 2 drives
    assert {c["check"] for c in pre["checks"]} == {"firmware", "encoder_stream", "watchdog", "bus_voltage",
                                                   "errors", "node_ids"}


def test_without_bus_the_tool_takes_python_can_s_environment(tmp_path: Path, free_udp_port: int) -> None:
    # CAN_INTERFACE / CAN_CHANNEL / CAN_CONFIG name the emulator's udp bus: no --bus given
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}
    env.update(HOME=str(tmp_path), CAN_INTERFACE="udp_multicast", CAN_CHANNEL="ff11:7079:7468:6f6e:6465:6d6f:6d63:6173",
               CAN_CONFIG=f'{{"port": {free_udp_port}}}')
    with running_emulator(tmp_path, free_udp_port):
        scan = subprocess.run([sys.executable, "-m", "hil_sim.cli", "drives", "scan"], capture_output=True,
                              text=True, timeout=60, env=env, stdin=subprocess.DEVNULL)
    assert scan.returncode == 0, scan.stdout + scan.stderr
    assert f"bus udp:{free_udp_port}" in scan.stdout and set(_rows(scan.stdout)) == {0, 1}
