"""Lockstep traces pinned by hash: a refactor that changes a bit of any row fails here.

The hashes are of ``trace.csv`` as written by the main job in lockstep
(realistic plant: the emulator on the virtual bus) for the default
figure-eight and for the waypoint square; the same runs must keep writing the
same bytes. A deliberate change of behaviour updates them in the same commit,
saying why. History: pinned when the runtime moved to ``link/runtime/`` (the
move changed no byte); updated once when every run began to show the
firmware's own view (four more columns: the estimated errors and the drives'
reported wheel speeds) and a re-timed reference was driven to its end instead
of stopping on time (the first 402 rows' contract columns are unchanged);
updated once more when the emulator began to integrate its physics exactly
between events (``[emulator] integration = "exact"``, the default: the
wheels' lag with its acceleration limit and the robot's path in closed form,
instead of 1 ms steps with the speed held over each): the true pose moves by
up to 2.5e-4 m (the default figure-eight), and every row from the fourth on
differs. The stepped integration (``integration = "substeps"``)
still writes the previous bytes, pinned here too: the lockstep bus and the
batched logs changed nothing else.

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
    "figure8 (defaults)": ([], "dbe653b218caf3b7397e50f7f9551fc75ef2df1555588bcb8b9294cad94219ba"),
    "waypoints": (["scenario.kind=waypoints"],
                  "1460aba1d45ae0b841a4e15d481d76facc0d8ce6118ef67d82ceab902759c841"),
    "figure8, stepped physics": (["emulator.integration=substeps"],
                                 "e9ec8ad33d8a92eac299e98016861b2ff8da6599b8c92c23574da23198e3ffdd"),
    "waypoints, stepped physics": (["scenario.kind=waypoints", "emulator.integration=substeps"],
                                   "5667fe44a1710b1a472b4a430cbab789a473058ae91e5bed90c6d35bf7369114"),
}


@pytest.mark.parametrize("name", list(PINNED))
def test_lockstep_trace_of_the_main_job_is_byte_identical_to_the_pinned_one(tmp_path: Path, name: str) -> None:
    overrides, digest = PINNED[name]
    run(load_config(None, overrides), RunOptions(plant="realistic", clock="sim", out_dir=tmp_path,
                                                 progress=False, plot=False))
    assert hashlib.sha256((tmp_path / "trace.csv").read_bytes()).hexdigest() == digest


#: ``can.log`` of the default run: with the exact physics, and with the stepped physics, whose
#: bytes are those every lockstep run wrote before the lockstep bus and the batched logs (the log
#: records what the firmware sent and received, stamped with the cycle's simulated time).
PINNED_CAN_LOG = {
    "exact physics": ([], "552dd367844f1fefa752f0451d835c0ffbe7c935c00f4475c272b907f633e16b"),
    "stepped physics": (["emulator.integration=substeps"],
                        "864be6c8445b414989d44b68657c81cddc97de4199ab322b9ef02a9ab64024f9"),
}


@pytest.mark.parametrize("name", list(PINNED_CAN_LOG))
def test_lockstep_can_log_of_the_main_job_is_byte_identical_to_the_pinned_one(tmp_path: Path, name: str) -> None:
    overrides, digest = PINNED_CAN_LOG[name]
    run(load_config(None, overrides), RunOptions(plant="realistic", clock="sim", out_dir=tmp_path,
                                                 progress=False, plot=False))
    assert hashlib.sha256((tmp_path / "can.log").read_bytes()).hexdigest() == digest
