"""The pytest plugin: registered on install, its fixtures usable from a user's own test file."""

from __future__ import annotations

from importlib.metadata import entry_points

import pytest

pytest_plugins = ["pytester"]

USER_TESTS = '''
import struct
import can


def test_a_run(hil_run):
    result = hil_run({"scenario.kind": "circle"}, plant="ideal")
    assert result.completed
    assert result.out_dir.name == "hil-run-1"
    assert hil_run({"scenario.kind": "line"}, plant="ideal").out_dir.name == "hil-run-2"


def test_faults_by_config(hil_run):
    result = hil_run(faults={"heartbeat_stop_start_s": 2.0}, duration_s=4.0)
    assert result.outcome == "failsafe"


def test_drives(emulated_drives):
    drives = emulated_drives({"drives.node_id_left": 5})
    drives.bus.send(can.Message(arbitration_id=5 << 5 | 0x07, data=struct.pack("<II", 8, 0), is_extended_id=False))
    drives.advance(0.2)
    assert drives.stats.frames_rx == 1
    KEEP.append(drives)


KEEP = []


def test_drives_were_shut_down_after_the_test():
    assert KEEP and KEEP[0].bus._is_shutdown
'''


def test_the_plugin_is_registered_through_the_pytest11_entry_point() -> None:
    (ep,) = [e for e in entry_points(group="pytest11") if e.name == "difftrack"]
    assert ep.value == "difftrack.pytest_plugin"


def test_a_users_test_file_gets_the_fixtures_from_the_installed_plugin(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_TESTS)
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=4)
