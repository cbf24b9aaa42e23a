"""Lockstep traces pinned by hash: a refactor that changes a bit of any row fails here.

The hashes are of ``trace.csv`` as written by the main job in lockstep
(realistic plant: the emulator on the virtual bus) before the runtime moved
to ``link/runtime/``, for the default figure-eight and for the waypoint
square; the same runs afterwards must write the same bytes. A deliberate
change of behaviour updates them in the same commit, saying why.

They hold for this platform's floating point (x86-64, CPython's ``math`` on
glibc): a lockstep run is bit-for-bit repeatable on one machine, not across
libm implementations.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_sim.config import load_config
from hil_sim.harness import RunOptions, run

PINNED = {
    "figure8 (defaults)": ([], "a9e66965b7894d921145df012f0071b78fb6cee1cc38e02fa0d8c9fc0d5eead1"),
    "waypoints": (["scenario.kind=waypoints"],
                  "2d9deb8ae48450f93f64b9a9d61290516d6e9bdf4776f8e64f941451cdd3dc4f"),
}


@pytest.mark.parametrize("name", list(PINNED))
def test_lockstep_trace_of_the_main_job_is_byte_identical_to_the_pinned_one(tmp_path: Path, name: str) -> None:
    overrides, digest = PINNED[name]
    run(load_config(None, overrides), RunOptions(plant="realistic", clock="sim", out_dir=tmp_path,
                                                 progress=False, plot=False))
    assert hashlib.sha256((tmp_path / "trace.csv").read_bytes()).hexdigest() == digest
