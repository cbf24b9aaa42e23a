"""pytest fixtures for a robot's own acceptance tests (registered through the ``pytest11`` entry point).

``hil_run``
    Runs the firmware against the emulated robot in lockstep:
    ``hil_run(overrides, faults=..., plant=...)`` returns a
    :class:`~difftrack.HilResult` (the report, the trace as numpy arrays);
    each run in its own directory under the test's ``tmp_path``.
``emulated_drives``
    Makes :class:`~difftrack.EmulatedDrives` (two emulated ODrive axes on a
    bus of their own) for testing your own CAN code:
    ``drives = emulated_drives(overrides, faults=...)``; shut down after the test.

Fault injection is configuration: ``faults={"drop_rate": 0.2}``,
``faults={"heartbeat_stop_start_s": 5.0}`` (the keys of ``[faults]``,
``difftrack config --explain faults``).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Protocol

import pytest

from difftrack.api import HilResult, Overrides, run
from difftrack.emulated import EmulatedDrives, Pose


class HilRun(Protocol):
    """The ``hil_run`` fixture: one lockstep run per call."""

    def __call__(self, overrides: Overrides = (), *, config: Path | None = None,
                 faults: Mapping[str, object] | None = None, plant: str = "realistic",
                 duration_s: float | None = None, start_s: float = 0.0, plot: bool = False) -> HilResult: ...


class MakeDrives(Protocol):
    """The ``emulated_drives`` fixture: emulated drives per call, shut down after the test."""

    def __call__(self, overrides: Overrides = (), *, config: Path | None = None,
                 faults: Mapping[str, object] | None = None,
                 start_pose: Pose = (0.0, 0.0, 0.0)) -> EmulatedDrives: ...


@pytest.fixture
def hil_run(tmp_path: Path) -> HilRun:
    """A lockstep HIL run with config overrides and faults, returning a :class:`~difftrack.HilResult`."""
    counter = itertools.count(1)

    def run_once(overrides: Overrides = (), *, config: Path | None = None,
                 faults: Mapping[str, object] | None = None, plant: str = "realistic",
                 duration_s: float | None = None, start_s: float = 0.0, plot: bool = False) -> HilResult:
        return run(overrides, config=config, faults=faults, plant=plant, clock="sim",
                   out_dir=tmp_path / f"hil-run-{next(counter)}", duration_s=duration_s, start_s=start_s,
                   plot=plot)

    return run_once


@pytest.fixture
def emulated_drives() -> Iterator[MakeDrives]:
    """Emulated ODrive axes on a virtual bus of their own, advanced in lockstep by the test."""
    made: list[EmulatedDrives] = []

    def make(overrides: Overrides = (), *, config: Path | None = None,
             faults: Mapping[str, object] | None = None, start_pose: Pose = (0.0, 0.0, 0.0)) -> EmulatedDrives:
        drives = EmulatedDrives(overrides, config=config, faults=faults, start_pose=start_pose)
        made.append(drives)
        return drives

    yield make
    for drives in made:
        drives.close()
