"""The CiA 402 family's configuration: ``[cia402]`` and ``[drives] protocol``, and what importing the family loads."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_model.errors import ParameterError
from link.cia402 import Cia402Config, Cia402Setup
from link.drives_config import DrivesConfig
from link.runtime.runtime_config import load_config

ROOT = Path(__file__).resolve().parents[3]


def test_defaults_are_valid_and_combine_the_shared_drive_keys() -> None:
    setup = Cia402Setup()
    # 0x1017 holds whole ms: [drives] heartbeat_period_s = 0.1 s -> 100 ms.
    assert (setup.node_ids, setup.heartbeat_period_ms, setup.cia402.pdo_mapping) == ((1, 2), 100, "sdo")
    units = Cia402Setup(DrivesConfig(gear_ratio=10.0, direction_right=-1)).units(1)
    assert (units.counts_per_rev, units.gear_ratio, units.direction) == (8192, 10.0, -1)


def test_config_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Cia402Config().counts_per_rev = 2  # type: ignore[misc]


def test_every_violation_is_named_by_its_key() -> None:
    with pytest.raises(ParameterError) as info:
        Cia402Config(node_id_left=0, node_id_right=128, counts_per_rev=0, velocity_unit="mps", pdo_mapping="dcf",
                     rpdo_deadline_s=0.0, sdo_retries=-1, sync_window_s=1.0, max_profile_velocity_radps=-1.0)
    keys = {key for key, _ in info.value.violations}
    assert keys == {"node_id_left", "node_id_right", "counts_per_rev", "velocity_unit", "pdo_mapping",
                    "rpdo_deadline_s", "sdo_retries", "sync_window_s", "max_profile_velocity_radps"}


def test_equal_node_ids_are_refused() -> None:
    with pytest.raises(ParameterError, match="node_id_right"):
        Cia402Config(node_id_left=5, node_id_right=5)


def test_the_loader_takes_the_protocol_and_the_cia402_section_and_names_a_bad_key() -> None:
    config = load_config(None, ["drives.protocol=cia402", "cia402.node_id_left=5", "drives.gear_ratio=2.0"])
    assert (config.drives.protocol, config.cia402.node_id_left, config.drives.gear_ratio) == ("cia402", 5, 2.0)
    with pytest.raises(ParameterError) as info:
        load_config(None, ["drives.protocol=canopen", "cia402.counts_per_rev=-1"])
    assert {key for key, _ in info.value.violations} == {"drives.protocol", "cia402.counts_per_rev"}


def test_the_configuration_imports_no_canopen_and_the_family_no_bench_module() -> None:
    code = ("import sys\nimport link.cia402, link.runtime.runtime_config\nprint('canopen' in sys.modules)\n"
            "import link.cia402.tools, link.cia402.preflight, link.runtime.cia402_drives\n"
            "print('\\n'.join(sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                         check=True).stdout.split()
    assert out[0] == "False"  # a robot on ODrives loads the configuration without canopen installed
    assert sorted(m for m in out[1:] if m.split(".")[0] in ("hil_sim", "matplotlib")) == []
    assert "canopen" in out
