"""The emulator's GNSS receiver and gyro in this process: through the robot's conversions, into the fusion.

Lockstep runs on the realistic plant (the emulated drives on the virtual
bus), 6 s of the default figure-eight: the emulated receiver (5 Hz, 2 cm,
100 ms, RTK fixed) reaches the fusion through the same fix conversion gpsd's
reports take on a robot, the gyro (100 Hz) through the IMU conversion, and a
run repeats bit for bit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config

SHORT = ["scenario.duration_s=6.0"]
GPS = ["localisation.enabled=true", "gnss.enabled=true", "emulator_gnss.enabled=true"]
GYRO = ["localisation.enabled=true", "localisation.gyro=true", "emulator_imu.enabled=true"]


def _run(tmp: Path, name: str, overrides: list[str]) -> tuple[dict[str, object], str]:
    out = tmp / name
    run(load_config(None, SHORT + overrides), RunOptions(clock="sim", out_dir=out, progress=False, plot=False))
    report = json.loads((out / "report.json").read_text())
    return report, hashlib.sha256((out / "trace.csv").read_bytes()).hexdigest()


def test_the_emulated_receivers_fixes_are_fused_at_their_epochs_and_the_run_repeats(tmp_path: Path) -> None:
    report, trace = _run(tmp_path, "a", GPS)
    loc = report["localisation"]
    source = loc["sources"]["gnss"]
    # 5 Hz over the run (arming, 6 s of reference, one cycle more): about 31 epochs, every one an RTK fix.
    assert 29 <= source["epochs"] <= 33 and source["taken"] == source["epochs"]
    assert source["last_fix_type"] == 6 and sum(source["refused"].values()) == 0
    # 100 ms late, the loop's period 50 ms: fused in the past (late) at their stamps; none lost but
    # possibly the first, stamped before the fusion's history began.
    assert loc["fused"] >= source["taken"] - 1 and loc["late"] == loc["fused"]
    _, again = _run(tmp_path, "b", GPS)
    assert again == trace
    _, other_seed = _run(tmp_path, "c", [*GPS, "seed=2"])
    assert other_seed != trace


def test_the_emulated_gyros_samples_are_fused_each_cycle(tmp_path: Path) -> None:
    report, _ = _run(tmp_path, "gyro", GYRO)
    gyro = report["localisation"]["gyro"]
    imu = report["localisation"]["sources"]["imu"]
    # 100 Hz for about 6.2 s: ~620 samples, each taken; one heading increment per cycle (~124).
    assert 600 <= imu["samples"] <= 640 and imu["taken"] == imu["samples"] == gyro["samples"]
    assert gyro["fused"] >= 115 and gyro["rejected"] == 0
    assert report["localisation"]["fused"] == 0   # no pose source: the gyro alone


def test_without_the_robots_side_on_the_emulator_sensors_change_nothing(tmp_path: Path) -> None:
    # The emulated receiver on, the robot's [gnss] off: nothing is attached, the run is the plain one.
    _, plain = _run(tmp_path, "plain", [])
    _, receiver_only = _run(tmp_path, "rx", ["emulator_gnss.enabled=true", "emulator_imu.enabled=true"])
    assert receiver_only == plain
