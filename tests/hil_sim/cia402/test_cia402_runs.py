"""Whole lockstep runs of the harness with ``drives.protocol = "cia402"``: tracking against the ODrive family's,
repeatability, and the faults only a CANopen node has, each feeding a failsafe trigger the loop already knows.

The bench picks the family from the configuration alone (:mod:`hil_sim.drive_families`); nothing here builds a
plant by hand. The bus and drive rows of ``[faults]`` run on both families in ``difftrack bench faults
--drives odrive,cia402``; the suite keeps the CANopen-only ones.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config

CIA402 = ("drives.protocol=cia402",)
#: The default figure-eight, shortened (8 s instead of 20 s) to keep the suite fast.
SHORT = ("scenario.duration_s=8.0",)


def _run(out: Path, overrides: tuple[str, ...], *, max_duration_s: float | None = None) -> dict[str, object]:
    options = RunOptions(plant="realistic", clock="sim", bus="virtual:cia402-runs", out_dir=out, progress=False,
                         plot=False, max_duration_s=max_duration_s, stop_on_disarm=False,
                         end_at_reference_end=max_duration_s is None)
    return run(load_config(overrides=overrides), options).report


def _rms(report: dict[str, object]) -> float:
    tracking = report["tracking"]
    assert isinstance(tracking, dict)
    return float(tracking["rms_cross_track_error_m"])


def test_the_figure_eight_tracks_like_the_odrive_family_and_repeats_bit_for_bit(tmp_path: Path) -> None:
    odrive = _run(tmp_path / "odrive", SHORT)
    a = _run(tmp_path / "a", (*SHORT, *CIA402))
    _run(tmp_path / "b", (*SHORT, *CIA402))
    assert a["status"]["outcome"] == "completed"  # type: ignore[index]
    # The target: within 10 % of the ODrive run's RMS cross-track error (the same wheel physics
    # and encoders; only the wire and the sample's age differ).
    assert abs(_rms(a) - _rms(odrive)) <= 0.10 * _rms(odrive)
    for name in ("trace.csv", "can.log"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    can, emulator = a["can"], a["emulator"]
    assert isinstance(can, dict) and can["frames_rejected"] == 0 and can["send_errors"] == 0
    assert isinstance(emulator, dict) and emulator["watchdog_trips"] == [0, 0]
    assert isinstance(a["cia402"], dict) and a["cia402"]["left"]["state"] == "OPERATION ENABLED"


def _triggers(report: dict[str, object]) -> set[str]:
    events = report["events"]
    assert isinstance(events, list)
    return {t for ev in events for t in ev["triggers"]}


@pytest.mark.parametrize(("fault", "expected"), [
    ("faults.cia402_nmt_stop_at_s=1.0", "drive_not_closed_loop_left"),  # 0x6007: the enabled drive faults...
    ("faults.cia402_reboot_at_s=1.0", "encoder_stale_left"),            # a node rebooting is silent first
    ("faults.cia402_bus_off_start_s=1.0", "encoder_stale_left"),        # its own controller bus-off: silent
    ("faults.error_raise_start_s=1.0", "drive_error_left"),             # an EMCY fault
], ids=["nmt_stop", "reboot", "node_bus_off", "emcy"])
def test_each_canopen_fault_feeds_the_failsafe(tmp_path: Path, fault: str, expected: str) -> None:
    report = _run(tmp_path / "run", (*CIA402, fault), max_duration_s=2.0)
    assert expected in _triggers(report), report["events"]
    injected = report["emulator"]["faults_injected"]  # type: ignore[index]
    assert sum(injected.values()) >= 1, injected
