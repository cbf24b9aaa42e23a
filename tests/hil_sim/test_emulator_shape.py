"""The emulator's shape: the wheel physics, encoder, robot and node core know no drive family.

Both drive families (ODrive CANSimple, CiA 402 over CANopen) reuse them as
they are, so none of them may import a family (``hil_sim.emulator.odrive``,
``hil_sim.emulator.cia402``) or a drive protocol's client (``link.odrive``,
``link.cia402``); each family's modules all live in its package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

EMULATOR = Path(__file__).resolve().parents[2] / "hil_sim" / "emulator"
#: The family-neutral modules of the emulator.
NEUTRAL = ("core", "wheel", "wheel_stepped", "wheel_motion", "thermal", "robot", "path", "lockstep_bus",
           "emulator_config", "fault_config")
#: What a family-neutral module must not import (a name, or any module under it).
FAMILY = ("hil_sim.emulator.odrive", "link.odrive", "hil_sim.emulator.cia402", "link.cia402")


def _imported(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


@pytest.mark.parametrize("module", NEUTRAL)
def test_family_neutral_module_imports_no_drive_family(module: str) -> None:
    imported = _imported(EMULATOR / f"{module}.py")
    bad = sorted(n for n in imported if any(n == f or n.startswith(f + ".") for f in FAMILY))
    assert bad == []


def test_every_emulator_module_is_either_family_neutral_or_in_a_family_package() -> None:
    # A new top-level module must say which it is (added to NEUTRAL, or moved into a family's package).
    top = {p.stem for p in EMULATOR.glob("*.py")} - {"__init__"}
    assert top == set(NEUTRAL)
