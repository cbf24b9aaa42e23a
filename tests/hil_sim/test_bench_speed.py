"""``difftrack bench speed --quick``: what the benchmark measures (never its timings)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from hil_sim.bench.speed import FULL_STACK_PERIODS
from hil_sim.bench.speed_loops import CONTROLLERS
from hil_sim.bench.speed_plant import INTEGRATIONS, PHYSICS_INTERVALS_S
from hil_sim.cli import main


def test_bench_speed_quick_measures_every_figure(tmp_path: Path) -> None:
    assert main(["bench", "speed", "--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    doc = json.loads((tmp_path / "speed.json").read_text())
    assert doc["meta"]["quick"] is True
    rows = {c["controller"]: c for c in doc["controller_compute"]}
    assert set(rows) == set(CONTROLLERS)
    for c in rows.values():
        assert c["steps"] > 0
        assert 0.0 < c["compute_median_us"] <= c["compute_p99_us"] <= c["compute_max_us"]
        assert c["lockstep_exact_plant_cycles_per_s"] > 0.0
    est = doc["estimator_compute"]
    # 60 cycles of reference at T = 0.05 s with a 10 Hz pose: poses came, on about every other cycle.
    assert est["cycles"] >= 60 and 0 < est["cycles_with_pose"] <= est["poses"]
    assert est["cycles_with_pose"] < est["cycles"]
    for phase in (est["estimate"], est["controller_compute"], est["odometry_alone"]):
        assert 0.0 < phase["median_us"] <= phase["p99_us"] <= phase["max_us"]
    assert est["estimator_over_controller"] == est["estimate"]["median_us"] / est["controller_compute"]["median_us"]
    assert est["met"] == (est["estimator_over_controller"] <= est["target"] == 1.0)
    assert est["replay_matches_loop"] is True  # the timed estimate computed what the loop's own did
    assert [s["period_s"] for s in doc["full_stack"]] == list(FULL_STACK_PERIODS)
    for s in doc["full_stack"]:
        # 1 s of reference at T plus arming: at least the reference's steps ran.
        assert s["cycles"] >= round(1.0 / s["period_s"])
        assert s["cycles_per_s"] > 0.0 and s["harness_cycles_per_s"] > 0.0
        assert s["emulator_substeps_per_cycle"] == round(s["period_s"] / 0.001)
        per_cycle = (s["controller_exact_us"], s["firmware_loop_exact_us"], s["full_stack_us"], s["harness_us"])
        assert all(x > 0.0 for x in per_cycle)
        # The ratios are of the per-cycle figures of the same run.
        assert s["full_stack_over_controller"] == s["full_stack_us"] / s["controller_exact_us"]
        assert s["harness_over_full_stack"] == s["harness_us"] / s["full_stack_us"]
        assert s["full_stack_over_firmware_loop"] == s["full_stack_us"] / s["firmware_loop_exact_us"]
        # The best of the rounds is their minimum, no more than their median; a round of one
        # (--quick) makes the paired ratio that round's ratio, the best's.
        for key, figure in (("stack", "full_stack_us"), ("loop", "firmware_loop_exact_us")):
            assert s[figure] == min(s["rounds_us"][key]) <= s["median_us"][key]
        assert len(s["rounds_us"]["stack"]) == 1
        assert math.isclose(s["paired"]["full_stack_over_firmware_loop"], s["full_stack_over_firmware_loop"])
        assert set(s["parts_us"]) == {"emulator", "drive port sense", "firmware loop step", "drive port act"}
        assert all(v > 0.0 for v in s["parts_us"].values())
    # The full stack on each drive family at each period, the same loop against each family's drives.
    assert [[r["drives"] for r in rows] for rows in doc["drive_families"]] == [["odrive", "cia402"]] * 2
    for rows in doc["drive_families"]:
        assert all(r["full_stack_us"] > 0.0 and r["can_frames_per_cycle"] > 0.0 for r in rows)
        assert rows[0]["over_odrive"] == 1.0 and all(v > 0.0 for r in rows for v in r["parts_us"].values())
    # The floor: a frame's least cost (its log line on top), times the frames the full stack's can.log
    # carried per cycle, and the physics of a cycle alone, one encoder interval per 10 ms of the period.
    floor = doc["frame_floor"]
    # (Each a least time of its own rounds: which is larger is the bench's figure, not the structure's.)
    assert 0.0 < floor["frame_us"] and 0.0 < floor["logged_us"]
    assert [f["period_s"] for f in doc["floor"]] == list(FULL_STACK_PERIODS)
    for f, s, p in zip(doc["floor"], doc["full_stack"], doc["physics_per_cycle"], strict=True):
        assert f["frames_per_cycle"] == s["can_frames_per_cycle"] > 0.0
        assert f["frames_floor_us"] == f["frames_per_cycle"] * floor["logged_us"]
        assert f["physics_intervals"] == p["intervals"] == round(s["period_s"] / 0.01)
        assert f["physics_floor_us"] == p["us_per_cycle"] > 0.0
        assert f["floor_us"] == f["frames_floor_us"] + f["physics_floor_us"]
        assert f["allowed_us"] == (2.0 - 1.0) * s["firmware_loop_exact_us"]  # the 2x target beyond the loop
        assert f["target_below_floor"] == (f["floor_us"] > f["allowed_us"])
        assert f["beyond_loop_us"] == s["full_stack_us"] - s["firmware_loop_exact_us"]
    buses = {b["bus"] for b in doc["bus_per_frame"]}
    assert len(buses) == 3 and all(b["send_recv_us"] > 0.0 for b in doc["bus_per_frame"])
    assert [b["period_s"] for b in doc["emulator_integration"]] == list(FULL_STACK_PERIODS)
    for block in doc["emulator_integration"]:
        rows = block["rows"]
        assert [r["integration"] for r in rows] == [label for label, _ in INTEGRATIONS]
        reference = rows[-1]
        assert reference["max_position_difference_m"] == 0.0  # the reference against itself
        # Every run moved the robot, and differs from the 0.1 ms reference by less than a millimetre.
        assert all(0.0 < r["max_position_difference_m"] < 1e-3 for r in rows[:-1])
        assert all(r["final_position_difference_m"] <= r["max_position_difference_m"] for r in rows)
        assert all(r["emulator_us_per_cycle"] > 0.0 for r in rows)
    phys = doc["physics_per_interval"]
    assert {(r["integration"], r["interval_s"]) for r in phys} == {
        (i, x) for i in ("exact", "substeps") for x in PHYSICS_INTERVALS_S}
    assert all(r["us_per_interval"] > 0.0 and r["substeps"] == round(r["interval_s"] / 0.001) for r in phys)
    mem = doc["memory"]
    assert 0 < mem["tracemalloc_peak_bytes"] and mem["tracemalloc_end_bytes"] <= mem["tracemalloc_peak_bytes"]
    assert mem["max_rss_bytes"] > mem["tracemalloc_peak_bytes"]
    prof = doc["profile_full_stack_T0.01"]
    assert prof and all(0.0 <= r["own_share"] <= 1.0 for r in prof)
    assert [r["own_s"] for r in prof] == sorted((r["own_s"] for r in prof), reverse=True)
    for p in doc["profiles"]:
        shares = [g["own_share"] for g in p["by_component"]]
        assert all(0.0 <= x <= 1.0 for x in shares) and abs(sum(shares) - 1.0) < 1e-6  # every own second booked once
    md = (tmp_path / "speed.md").read_text()
    assert "Target: the estimate's median at most 1x the controller's" in md
    assert "Target: median below 50 us" in md and "Target: at least 5000 cycles/s" in md
    assert "Target: full stack at most 2x the firmware loop alone with the exact plant" in md
    assert "Target: firmware loop at most 2x the controller alone with the exact plant" in md
    assert "## The floor under the full stack / firmware loop target (2x)" in md
    assert all(f"- T = {f['period_s']} s: " in md for f in doc["floor"])


def test_codec_fast_layout_decodes_exactly_as_cantools() -> None:
    # The hot-path optimisation of link.odrive's codec: a struct layout compiled once
    # per byte-aligned message must give cantools' values (and types, and
    # errors) for any payload.
    import random

    import can

    from link.errors import DecodeError
    from link.odrive import PROFILES, Codec

    rng = random.Random(7)

    def decode(codec: Codec, msg: can.Message) -> tuple:
        try:
            d = codec.decode(msg)
        except DecodeError as exc:
            return ("error", str(exc))
        assert d is not None
        return ("ok", d.node_id, d.cmd, tuple((k, type(v), v if v == v else "nan") for k, v in d.values.items()))

    for profile in PROFILES:
        fast, slow = Codec(profile), Codec(profile)
        for entry in slow._by_id.values():  # noqa: SLF001 - the reference decoder: cantools only
            object.__setattr__(entry, "fast", None)
        assert any(e.fast is not None for e in fast._by_id.values())  # noqa: SLF001
        for frame_id, entry in fast._by_id.items():  # noqa: SLF001
            for _ in range(20):
                data = bytes(rng.randrange(256) for _ in range(entry.dlc))
                msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
                assert decode(fast, msg) == decode(slow, msg)


def test_codec_reuses_a_bit_field_decode_only_for_the_same_frame_and_never_a_refusal() -> None:
    # The heartbeat's bit fields go through cantools; the codec keeps each payload's Decoded
    # (immutable), so the same frame decodes to the same values, another frame to its own, and a
    # malformed one is refused every time.
    import can
    import pytest

    from link.errors import DecodeError
    from link.odrive import Codec

    codec = Codec("odrive-0.6")
    closed = codec.heartbeat(3, 0, 8, procedure_result=0, trajectory_done=True)
    idle = codec.heartbeat(3, 0x20, 1, procedure_result=0, trajectory_done=True)
    first, again, other = codec.decode(closed), codec.decode(closed), codec.decode(idle)
    assert first is not None and again is not None and other is not None
    assert first == again and dict(first.values) == {"axis_error": 0, "axis_state": 8, "procedure_result": 0,
                                                    "trajectory_done_flag": 1}
    assert dict(other.values)["axis_state"] == 1 and dict(other.values)["axis_error"] == 0x20
    bad = can.Message(arbitration_id=closed.arbitration_id, data=bytes([0, 0, 0, 0, 99, 0, 1, 0]),
                      is_extended_id=False)  # axis state 99: not an AxisState
    for _ in range(2):
        with pytest.raises(DecodeError):
            codec.decode(bad)
