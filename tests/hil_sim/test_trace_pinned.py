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
batched logs changed nothing else. Updated again when the re-join from a
large offset began with a rollout of the exact model under the wheel
limiter (``controller.rejoin_rollout``, the default; issue 17): the start
transient differs, so every row from the first AUTO step does. With
``controller.rejoin_rollout=false`` every run still writes the previous
bytes, pinned here as well, so the change is that and nothing else.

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

_QUINTIC = "controller.rejoin_rollout=false"
PINNED = {
    "figure8 (defaults)": ([], "239a2d667fd213a33210c8d49af69ebf197d922af55c9dfc6395803c93ffb13b"),
    "waypoints": (["scenario.kind=waypoints"],
                  "17927259bfa9cd63c2b79e5daf998d0dc889fffe06456a94d63fce2333a828c6"),
    "figure8, stepped physics": (["emulator.integration=substeps"],
                                 "0ea000cde753920fd3838a5455981b22c71fd7aa3eac61409d68d20673600273"),
    "waypoints, stepped physics": (["scenario.kind=waypoints", "emulator.integration=substeps"],
                                   "769f4359e3266f7a5c94db69a906500b7867e9fc945cfec9ea9d00226fc95ef6"),
    # The quintic re-join alone: the bytes every run wrote before the rollout.
    "figure8, quintic re-join": ([_QUINTIC], "dbe653b218caf3b7397e50f7f9551fc75ef2df1555588bcb8b9294cad94219ba"),
    "waypoints, quintic re-join": (["scenario.kind=waypoints", _QUINTIC],
                                   "1460aba1d45ae0b841a4e15d481d76facc0d8ce6118ef67d82ceab902759c841"),
    "figure8, stepped physics, quintic re-join": (
        ["emulator.integration=substeps", _QUINTIC],
        "e9ec8ad33d8a92eac299e98016861b2ff8da6599b8c92c23574da23198e3ffdd"),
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
    "exact physics": ([], "3487ee9e74fc63fc66603c4451957b8f302ad0d0d5493b9d85d7464daf706685"),
    "stepped physics": (["emulator.integration=substeps"],
                        "b16e3bf80905edc96080486e4f149a120e1aefa15b48d5fa091e194ca93c8c1f"),
    "stepped physics, quintic re-join": (["emulator.integration=substeps", _QUINTIC],
                                         "864be6c8445b414989d44b68657c81cddc97de4199ab322b9ef02a9ab64024f9"),
}


@pytest.mark.parametrize("name", list(PINNED_CAN_LOG))
def test_lockstep_can_log_of_the_main_job_is_byte_identical_to_the_pinned_one(tmp_path: Path, name: str) -> None:
    overrides, digest = PINNED_CAN_LOG[name]
    run(load_config(None, overrides), RunOptions(plant="realistic", clock="sim", out_dir=tmp_path,
                                                 progress=False, plot=False))
    assert hashlib.sha256((tmp_path / "can.log").read_bytes()).hexdigest() == digest
