"""run.mcap of a lockstep run: every message reads back with its schema, and holds what the run's other outputs hold.

One short lockstep run (2 s of the default figure-eight, the emulated drives
on the in-process bus) is recorded once for the module; each test reads its
``run.mcap`` with the ``mcap`` package's reader and compares it with the
run's ``trace.csv``, ``can.log`` and ``report.json``, value by value. The
recorder never sees a wall clock in lockstep, so a second run's file is the
same bytes.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import can
import jsonschema
import pytest
from mcap.reader import make_reader

from hil_sim.harness import RunOptions, run
from hil_sim.run_config import load_config
from link.runtime.recording.channels import BY_TOPIC
from link.runtime.recording.options import RecordingOptions
from link.runtime.recording.schemas import SCHEMAS

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_mcap_run")

OVERRIDES = ["scenario.duration_s=2.0"]


def _record(out: Path, overrides: list[str] = OVERRIDES) -> Path:
    run(load_config(None, overrides), RunOptions(plant="realistic", clock="sim", out_dir=out, progress=False,
                                                 plot=False, recording=RecordingOptions(mcap=True)))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _record(tmp_path_factory.mktemp("recorded") / "run")


def _messages(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Topic -> [(log time ns, message)] in file order."""
    out: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, json.loads(message.data)))
    return out


def _trace(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "trace.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _nan_is_none(cell: str) -> float | None:
    value = float(cell)
    return None if math.isnan(value) else value


def test_every_message_reads_back_with_its_schema_and_is_valid_against_it(recorded: Path) -> None:
    counts: Counter[str] = Counter()
    with open(recorded / "run.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            # The channel's schema is the one the table names, stored as the module declares it.
            assert schema.name == BY_TOPIC[channel.topic].schema
            assert json.loads(schema.data) == SCHEMAS[schema.name]
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
            counts[channel.topic] += 1
    report = json.loads((recorded / "report.json").read_text(encoding="utf-8"))
    assert dict(counts) == report["recording"]["mcap"]["topics"]
    assert "run.mcap" in report["outputs"]
    assert report["recording"]["dropped"] == 0 and report["recording"]["write_errors"] == 0
    # A bench run has the truth; this configuration no fusion (no odometry of its own).
    assert {"/tf", "/pose/estimate", "/pose/true", "/pose/reference", "/path/reference", "/path/driven", "/wheels",
            "/errors", "/status", "/supervisor", "/can"} <= set(counts)
    assert "/pose/odometry" not in counts


def _pose(message: dict[str, Any]) -> tuple[float, float, float, float]:
    p, q = message["pose"]["position"], message["pose"]["orientation"]
    assert (p["z"], q["x"], q["y"]) == (0.0, 0.0, 0.0)
    return p["x"], p["y"], q["z"], q["w"]


def _expected_pose(row: dict[str, str], x: str, y: str, theta: str) -> tuple[float, float, float, float]:
    # A heading theta about local_ned's z is the quaternion (0, 0, sin(theta/2), cos(theta/2)).
    th = float(row[theta])
    return float(row[x]), float(row[y]), math.sin(0.5 * th), math.cos(0.5 * th)


def test_the_poses_equal_the_traces_to_the_float(recorded: Path) -> None:
    rows, messages = _trace(recorded), _messages(recorded / "run.mcap")
    estimate, true, status = messages["/pose/estimate"], messages["/pose/true"], messages["/status"]
    assert len(estimate) == len(true) == len(status) == len(rows)
    for row, (t_est, est), (t_true, tru), (t_st, st) in zip(rows, estimate, true, status, strict=True):
        assert _pose(est) == _expected_pose(row, "x1_est_m", "x2_est_m", "theta_est_rad")
        assert _pose(tru) == _expected_pose(row, "x1_m", "x2_m", "theta_rad")
        # The status record's own angle, and the times: the loop's clock (simulated: from 0) in ns.
        assert st["theta_est_rad"] == float(row["theta_est_rad"]) and st["t_run_s"] == float(row["t_s"])
        assert t_est == t_true == t_st == round(st["t_s"] * 1e9)
        assert est["frame_id"] == tru["frame_id"] == "local_ned"


def test_the_frame_transforms_place_the_robot_where_its_poses_are(recorded: Path) -> None:
    messages = _messages(recorded / "run.mcap")
    for (_, tf), (_, est), (_, tru) in zip(messages["/tf"], messages["/pose/estimate"], messages["/pose/true"],
                                           strict=True):
        by_child = {t["child_frame_id"]: t for t in tf["transforms"]}
        assert by_child["local_ned"]["parent_frame_id"] == "map"
        for child, pose in (("base_link", est), ("base_link_true", tru)):
            assert by_child[child]["parent_frame_id"] == "local_ned"
            assert by_child[child]["translation"] == pose["pose"]["position"]
            assert by_child[child]["rotation"] == pose["pose"]["orientation"]


def test_the_errors_and_the_wheels_equal_the_traces(recorded: Path) -> None:
    rows, messages = _trace(recorded), _messages(recorded / "run.mcap")
    for row, (_, err), (_, wh) in zip(rows, messages["/errors"], messages["/wheels"], strict=True):
        assert err["true"] is True  # the bench's truth: the errors are the true ones
        for ours, theirs in (("position_error_m", "position_error_m"), ("cross_track_error_m", "cross_track_error_m"),
                             ("position_error_est_m", "position_error_est_m"),
                             ("cross_track_error_est_m", "cross_track_error_est_m"), ("e1_full", "e1_full")):
            assert err[ours] == _nan_is_none(row[theirs]), ours
        for ours, theirs in (("cmd_left_radps", "wheel_left_cmd_radps"), ("cmd_right_radps", "wheel_right_cmd_radps"),
                             ("reported_left_radps", "wheel_left_reported_radps"),
                             ("true_right_radps", "wheel_right_actual_radps")):
            assert wh[ours] == _nan_is_none(row[theirs]), ours


def test_the_can_channel_holds_can_logs_records_in_order(recorded: Path) -> None:
    logged = list(can.LogReader(str(recorded / "can.log")))
    frames = _messages(recorded / "run.mcap")["/can"]
    assert len(frames) == len(logged) > 0
    for (t_ns, frame), record in zip(frames, logged, strict=True):
        # candump writes microseconds: the same instant to 1 us.
        assert abs(t_ns / 1e9 - record.timestamp) < 1e-6
        assert (frame["id"], bytes(frame["data"]), frame["rx"], frame["remote"]) == (
            record.arbitration_id, bytes(record.data), record.is_rx, record.is_remote_frame)
        # candump does not keep a request's DLC (link/canlog.py's notes); run.mcap does: the drive client
        # asks with the length of the reply, 8 for each request this run makes.
        assert frame["dlc"] == (record.dlc if not record.is_remote_frame else 8)


def test_on_cia402_drives_the_can_channel_holds_can_logs_records_too(tmp_path: Path) -> None:
    # The CAN tap rides the drive port's hooks, so the second family's port hands it can.log's frames as well
    # (its SYNC, PDOs and SDOs): as many on the channel as records in the log, at the log's times.
    out = _record(tmp_path / "cia402", [*OVERRIDES, 'drives.protocol="cia402"'])
    logged = list(can.LogReader(str(out / "can.log")))
    frames = _messages(out / "run.mcap")["/can"]
    assert len(frames) == len(logged) > 0
    assert all(abs(t_ns / 1e9 - record.timestamp) < 1e-6 and frame["id"] == record.arbitration_id
               for (t_ns, frame), record in zip(frames, logged, strict=True))


def test_the_driven_path_segments_join_into_the_true_path(recorded: Path) -> None:
    rows, messages = _trace(recorded), _messages(recorded / "run.mcap")
    points: list[tuple[float, float]] = []
    for _, update in messages["/path/driven"]:
        for entity in update["entities"]:
            if entity["id"].startswith("true/"):
                line = [(p["x"], p["y"]) for p in entity["lines"][0]["points"]]
                if points:  # each segment begins where the one before ended
                    assert line[0] == points[-1]
                    line = line[1:]
                points.extend(line)
    assert points == [(float(r["x1_m"]), float(r["x2_m"])) for r in rows]


def test_the_supervisors_events_are_log_messages(recorded: Path) -> None:
    report = json.loads((recorded / "report.json").read_text(encoding="utf-8"))
    logs = [m for _, m in _messages(recorded / "run.mcap")["/supervisor"]]
    # One line for the state at the start, then one per event of the report, in order.
    assert len(logs) == 1 + len(report["events"]) > 1
    for log, event in zip(logs[1:], report["events"], strict=True):
        assert event["reason"] in log["message"] and log["name"] == "supervisor"


def test_the_run_configuration_is_the_files_metadata_and_attachment(recorded: Path) -> None:
    with open(recorded / "run.mcap", "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    config = load_config(None, OVERRIDES)
    assert meta["difftrack.config"]["controller.period_s"] == json.dumps(config.controller.period_s)
    assert meta["difftrack.config"]["scenario.duration_s"] == "2.0"
    assert (meta["difftrack.run"]["command"], meta["difftrack.run"]["clock"]) == ("run", "sim")
    assert attachments["run-config.toml"] == (recorded / "run-config.toml").read_bytes()


def test_a_lockstep_recording_is_the_same_bytes_every_time(recorded: Path, tmp_path: Path) -> None:
    again = _record(tmp_path / "again")
    assert (again / "run.mcap").read_bytes() == (recorded / "run.mcap").read_bytes()


def test_with_localisation_on_the_odometrys_own_pose_is_a_channel(tmp_path: Path) -> None:
    out = _record(tmp_path / "fused", [*OVERRIDES, "localisation.enabled=true"])
    rows, messages = _trace(out), _messages(out / "run.mcap")
    odometry = messages["/pose/odometry"]
    assert len(odometry) == len(rows)
    for row, (_, pose) in zip(rows, odometry, strict=True):
        assert _pose(pose) == _expected_pose(row, "x1_odom_m", "x2_odom_m", "theta_odom_rad")
    assert all(st["position_sigma_m"] == float(r["position_sigma_m"])
               for r, (_, st) in zip(rows, messages["/status"], strict=True))


def test_a_replays_run_mcap_holds_its_trace_and_the_logs_frames_on_the_logs_timeline(recorded: Path) -> None:
    from hil_sim.commands.replay import main as replay_main

    out = recorded.parent / "replayed"
    assert replay_main([str(recorded / "can.log"), "--out", str(out), "--no-plot"]) == 0
    rows, messages = _trace(out), _messages(out / "run.mcap")
    estimate = messages["/pose/estimate"]
    assert len(estimate) == len(rows) > 0
    logged = list(can.LogReader(str(recorded / "can.log")))
    t0 = logged[0].timestamp  # the replay's times are from the log's first frame
    for row, (t_ns, pose) in zip(rows, estimate, strict=True):
        assert _pose(pose) == _expected_pose(row, "x1_est_m", "x2_est_m", "theta_est_rad")
        assert t_ns == round((t0 + float(row["t_s"])) * 1e9)
    assert len(messages["/can"]) == len(logged)
    # A lockstep run's log starts at simulated 0: the replay lies on the run's own timeline.
    assert messages["/can"][0][0] == _messages(recorded / "run.mcap")["/can"][0][0]
