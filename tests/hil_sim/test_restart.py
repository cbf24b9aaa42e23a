"""Restart without harm: processes killed (SIGKILL) mid-path and restarted, in wall time over udp.

Both process cases of the campaign run once for the module, side by side
(each on its own udp port): the controller killed and restarted while the
emulator runs on, and the emulator killed and restarted while the
controller runs on. The checks are the campaign's own; each is asserted
here by name so a failure says which property broke.
"""

from __future__ import annotations

import concurrent.futures
from typing import Any

import pytest

from hil_sim.campaign.cases import process_cases
from hil_sim.campaign.process_run import run_process_case
from hil_sim.campaign.procs import free_udp_ports

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_restart")

RESTART_CASES = ("emulator_restart", "controller_restart")


@pytest.fixture(scope="module")
def rows(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    out = tmp_path_factory.mktemp("restart")
    # The two restart cases only: process_cases() also lists the ground-station and `difftrack run` cases,
    # which nothing here asserts (their own tests are test_campaign_gcs_cases.py, test_kill_udp_run.py,
    # test_run_status.py); running them here cost a minute of the fixture.
    cases = [c for c in process_cases(quick=True) if c.name in RESTART_CASES]
    assert [c.name for c in cases] == list(RESTART_CASES)
    ports = free_udp_ports(len(cases))  # distinct: the two cases run side by side
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        futures = {c.name: pool.submit(run_process_case, c, out / c.name, quick=True, port=p)
                   for c, p in zip(cases, ports, strict=True)}
        return {name: fut.result() for name, fut in futures.items()}


CONTROLLER_CHECKS = [
    "no crash", "controller 1 reached the kill point", "drives' watchdog tripped",
    "zero wheel speed within bound", "comes up DISARMED",
    "sees the drives' state (arming refused on the latched error)", "nothing moves the robot until armed",
    "no motion without an operator request", "resumed on command", "logs intact",
]


@pytest.mark.parametrize("check", CONTROLLER_CHECKS)
def test_controller_killed_mid_path_and_restarted(rows: dict[str, dict[str, Any]], check: str) -> None:
    row = rows["controller_restart"]
    assert row["checks"].get(check), (check, row.get("error"), row.get("restart"), row.get("stop"))


EMULATOR_CHECKS = [
    "no crash", "controller reached the kill point", "expected trigger", "detected within timeout + 2T",
    "command at zero within bound", "restart detected (heartbeat gap, IDLE)",
    "holds: nothing that moves the new drives sent before the operator arms",
    "no motion without an operator request", "resumed on command", "logs intact",
]


@pytest.mark.parametrize("check", EMULATOR_CHECKS)
def test_emulator_killed_and_restarted(rows: dict[str, dict[str, Any]], check: str) -> None:
    row = rows["emulator_restart"]
    assert row["checks"].get(check), (check, row.get("error"), row.get("restart"), row.get("failsafe"))


def test_odometry_does_not_move_while_a_restarted_drive_is_at_rest(rows: dict[str, dict[str, Any]]) -> None:
    assert rows["emulator_restart"]["checks"]["odometry unchanged while at rest (< 0.01 m)"]


def test_every_check_of_both_cases_is_named_above(rows: dict[str, dict[str, Any]]) -> None:
    # A check added to the campaign must be asserted here too.
    assert set(rows["controller_restart"]["checks"]) == set(CONTROLLER_CHECKS)
    assert set(rows["emulator_restart"]["checks"]) == {*EMULATOR_CHECKS,
                                                        "odometry unchanged while at rest (< 0.01 m)"}


def test_killed_processes_lost_no_log_record(rows: dict[str, dict[str, Any]]) -> None:
    logs_c = rows["controller_restart"]["log_check"]
    logs_e = rows["emulator_restart"]["log_check"]
    assert logs_c["controller_1_can_log (killed)"]["lost_tail"] == 0
    assert logs_e["emulator_1_log (killed)"]["lost_tail"] == 0
