"""The emulator as an external pose source ([emulated_pose]): what it publishes, and the runs that fuse it.

The packets are pymavlink's, decoded here by pymavlink (what a ground
station would see) and in the runs by the robot's deployed companion link.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from hil_sim.emulator.pose_config import EmulatedPoseConfig
from hil_sim.emulator.pose_source import PosePublisher
from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config
from link.runtime.report import summary_table

M = mavlink2
QUIET = EmulatedPoseConfig(enabled=True, position_noise_m=0.0, heading_noise_rad=0.0)


def _publish(cfg: EmulatedPoseConfig, truth: Any = lambda t: (t, 0.5 * t, 0.1 * t), *, until_s: float = 2.0,
             seed: int = 1) -> list[tuple[float, Any]]:
    """``(arrival, decoded message)`` of every pose sent up to ``until_s``, sampled at 20 Hz cycles."""
    sent: list[tuple[float, bytes]] = []
    pub = PosePublisher(cfg, seed, lambda t, b: sent.append((t, b)), start_s=0.0)
    for k in range(round(until_s / 0.05) + 1):
        now = k * 0.05
        if pub.due(now):
            pub.sample(now, truth(now))
    parser = M.MAVLink(None)
    return [(t, parser.decode(bytearray(b))) for t, b in sent]


def _xy(msg: Any) -> tuple[float, float]:
    return msg.x, msg.y


def test_a_quiet_source_publishes_the_truth_at_its_rate_latency_and_stamps() -> None:
    got = _publish(replace(QUIET, latency_s=0.05, clock_offset_s=100.0))
    assert len(got) == 21   # 10 Hz over 0..2 s, both ends
    for t_arrive, msg in got:
        t_true = msg.time_usec * 1e-6 - 100.0
        assert msg.get_type() == "ODOMETRY" and msg.frame_id == M.MAV_FRAME_LOCAL_FRD
        assert t_arrive == pytest.approx(t_true + 0.05)
        assert _xy(msg) == pytest.approx((t_true, 0.5 * t_true), abs=1e-6)   # float32 on the wire
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 197)


def test_noise_has_its_configured_spread_and_the_covariance_says_so() -> None:
    got = _publish(EmulatedPoseConfig(enabled=True, position_noise_m=0.02), truth=lambda t: (0.0, 0.0, 0.0),
                   until_s=100.0)
    xs = [m.x for _, m in got]
    sd = math.sqrt(sum(x * x for x in xs) / len(xs))
    assert 0.018 < sd < 0.022   # 1001 draws of N(0, 0.02): the sample sd within 10 %
    assert got[0][1].pose_covariance[0] == pytest.approx(0.02 ** 2)


def test_the_same_seed_publishes_the_same_bytes_and_another_seed_does_not() -> None:
    cfg = EmulatedPoseConfig(enabled=True, latency_jitter_s=0.02, dropout_rate=0.1, outlier_rate=0.1)

    def packets(seed: int) -> list[tuple[float, bytes]]:
        return [(t, bytes(m.get_msgbuf())) for t, m in _publish(cfg, seed=seed)]

    assert packets(3) == packets(3)
    assert packets(3) != packets(4)


def test_lost_frozen_jump_delay_and_reset_do_what_they_say() -> None:
    lost = _publish(replace(QUIET, lost_start_s=0.5, lost_duration_s=1.0))
    assert all(not 0.5 <= m.time_usec * 1e-6 < 1.5 for _, m in lost) and len(lost) == 11
    frozen = _publish(replace(QUIET, frozen_start_s=0.5, frozen_duration_s=1.0))
    assert {_xy(m) for _, m in frozen if 0.5 <= m.time_usec * 1e-6 < 1.5} == {_xy(frozen[5][1])}
    jump = _publish(replace(QUIET, jump_at_s=1.0, jump_m=1.0))
    assert jump[12][1].x == pytest.approx(1.2 + 1.0, abs=1e-6) and jump[8][1].x == pytest.approx(0.8, abs=1e-6)
    burst = _publish(replace(QUIET, delay_burst_start_s=1.0, delay_burst_duration_s=0.5, delay_burst_s=0.5))
    lags = [t - m.time_usec * 1e-6 for t, m in burst]
    assert lags[10] == pytest.approx(0.55) and lags[15] == pytest.approx(0.05)
    reset = _publish(replace(QUIET, reset_at_s=1.0, reset_offset=(1.0, 0.0, 0.0)))
    assert [m.reset_counter for _, m in reset] == [0] * 10 + [1] * 11
    # The new frame's origin is 1 m along x1: the same world point reads 1 m less.
    assert reset[12][1].x == pytest.approx(1.2 - 1.0, abs=1e-6)


def test_vision_position_estimate_and_a_position_only_source() -> None:
    (_, vpe), *_ = _publish(replace(QUIET, message="vision_position_estimate"), until_s=0.0)
    assert vpe.get_type() == "VISION_POSITION_ESTIMATE"
    (_, odo), *_ = _publish(replace(QUIET, heading_noise_rad=None), until_s=0.0)
    assert math.isnan(odo.q[0])


def _lockstep(tmp_path: Path, name: str, *sets: str) -> dict[str, Any]:
    config = load_config(None, ["scenario.duration_s=8", "localisation.enabled=true",
                                "emulated_pose.enabled=true", "mavlink.pose_delay_s=0.05", *sets])
    out = tmp_path / name
    run(config, RunOptions(plant="realistic", clock="sim", out_dir=out, progress=False, plot=False))
    report = json.loads((out / "report.json").read_text())
    report["trace_sha256"] = hashlib.sha256((out / "trace.csv").read_bytes()).hexdigest()
    return report


def test_in_lockstep_the_fused_run_is_bit_for_bit_repeatable_and_fuses_every_pose(tmp_path: Path) -> None:
    # With jitter the clocks' offset is configured: estimated from arrivals the link reads once a
    # cycle, it would carry up to a period of that quantisation here (docs/mavlink.md says why).
    jittery = ("emulated_pose.latency_jitter_s=0.03", "emulated_pose.dropout_rate=0.05",
               "emulated_pose.clock_offset_s=250.0", "mavlink.pose_clock_offset_s=-250.0")
    a = _lockstep(tmp_path, "a", *jittery)
    b = _lockstep(tmp_path, "b", *jittery)
    assert a["trace_sha256"] == b["trace_sha256"]
    loc, src = a["localisation"], a["emulated_pose"]
    # 10 Hz over ~8 s of run, less the dropouts; every pose sent arrived (but the one in flight at the
    # end: at most 80 ms late, 10 Hz) and was fused, none refused.
    assert loc["received"] == loc["fused"] and 0 <= src["sent"] - loc["received"] <= 1 and src["dropped"] > 0
    assert loc["sources"]["mavlink"]["links"]["companion"]["pose_accepted"] == loc["received"]


def test_without_jitter_the_estimated_clock_offset_is_the_latency_and_nothing_is_refused(tmp_path: Path) -> None:
    report = _lockstep(tmp_path, "c", "emulated_pose.clock_offset_s=1000.0")
    loc = report["localisation"]
    (sender,) = loc["sources"]["mavlink"]["senders"].values()
    # The source's clock is 1000 s ahead and every pose arrives 50 ms after it was true, on a cycle:
    # the robot minus the source is -1000 + 0.05, which pose_delay_s = 0.05 takes back to the true time.
    assert sender["clock_offset_s"] == pytest.approx(-1000.0 + 0.05, abs=1e-6)
    assert loc["rejected"] == 0 and loc["fused"] == loc["received"] > 70


def test_the_shipped_example_turns_the_emulated_source_and_the_fusion_on(tmp_path: Path) -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "configs" / "external-pose.toml"
    config = load_config(example, ["scenario.duration_s=4"])
    assert config.localisation.enabled and config.emulated_pose.enabled
    run(config, RunOptions(plant="realistic", clock="sim", out_dir=tmp_path, progress=False, plot=False))
    report = json.loads((tmp_path / "report.json").read_text())
    loc = report["localisation"]
    assert loc["fused"] > 30 and loc["rejected"] == 0
    # Its source's clock is 1000 s ahead, each pose 50 ms late: estimated, less the configured 50 ms.
    (sender,) = loc["sources"]["mavlink"]["senders"].values()
    assert sender["clock_offset_s"] == pytest.approx(-1000.0 + 0.05, abs=1e-6)
    assert "external poses fused" in summary_table(report)
