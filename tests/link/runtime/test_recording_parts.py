"""The recording's parts: the JSON numbers, the frames' rotations, the live view's address and rate, the
driven path's segments, and the recorder with its taps (CAN, MAVLink) into a real run.mcap."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import can
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from firmware_model.feedback import DriveFeedback
from firmware_model.loop import LoopInputs
from link.canlog import CanLogger
from link.mavlink.tlog import TlogWriter
from link.runtime.observer import CycleRecord
from link.runtime.parts import build_loop, load_reference
from link.runtime.recording import encode as enc
from link.runtime.recording import recorder as recorder_module
from link.runtime.recording.cycle_messages import SEGMENT_S, Trail
from link.runtime.recording.errors import RecordingError
from link.runtime.recording.live import live_every, parse_address
from link.runtime.recording.mcap_sink import McapSink
from link.runtime.recording.recorder import Recorder
from link.runtime.runtime_config import load_config


@pytest.mark.parametrize("x", [0.1 + 0.2, 1e-300, -0.0, 123456.789, 5e-324, -2.5])
def test_a_finite_float_is_written_as_the_text_that_reads_back_to_it(x: float) -> None:
    assert json.loads(enc.num(x)) == x and math.copysign(1.0, json.loads(enc.num(x))) == math.copysign(1.0, x)


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf])
def test_a_float_that_is_not_finite_is_null(x: float) -> None:
    assert enc.num(x) == "null"


def _rotate(q: dict[str, float], v: tuple[float, float, float]) -> tuple[float, float, float]:
    """v rotated by the unit quaternion q: v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)."""
    ux, uy, uz, w = q["x"], q["y"], q["z"], q["w"]

    def cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
        return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]

    u = (ux, uy, uz)
    c1 = cross(u, v)
    c2 = cross(u, c1)
    return tuple(v[i] + 2.0 * w * c1[i] + 2.0 * c2[i] for i in range(3))  # type: ignore[return-value]


def _close(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(abs(x - y) < 1e-12 for x, y in zip(a, b, strict=True))


def test_the_display_frame_shows_north_up_east_right_and_down_into_the_ground() -> None:
    q = json.loads(enc.static_transform(enc.stamp(0), "map", "local_ned"))["rotation"]
    # local_ned's axes in map (east, north, up): north is +y, east +x, down -z.
    assert _close(_rotate(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0))
    assert _close(_rotate(q, (0.0, 1.0, 0.0)), (1.0, 0.0, 0.0))
    assert _close(_rotate(q, (0.0, 0.0, 1.0)), (0.0, 0.0, -1.0))


def test_a_heading_of_a_quarter_turn_points_the_robot_east() -> None:
    # theta is measured from north (x1) towards east (x2): at pi/2 the robot's x axis is local_ned's +y.
    tf = json.loads(enc.transform(enc.stamp(0), "local_ned", "base_link", 1.0, 2.0, math.pi / 2))
    assert _close(_rotate(tf["rotation"], (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0))
    assert (tf["translation"]["x"], tf["translation"]["y"]) == (1.0, 2.0)


@pytest.mark.parametrize(("text", "expected"), [
    ("8765", ("127.0.0.1", 8765)),  # no host given: loopback only
    ("127.0.0.1:0", ("127.0.0.1", 0)),
    ("0.0.0.0:9000", ("0.0.0.0", 9000)),  # another address only when the user gives one
    ("[::1]:8765", ("::1", 8765)),
    (":8765", ("127.0.0.1", 8765)),
])
def test_a_live_address_is_loopback_unless_a_host_is_given(text: str, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["", "host:", "host:port", "70000", "-1"])
def test_a_malformed_live_address_is_refused(text: str) -> None:
    with pytest.raises(RecordingError, match="--live"):
        parse_address(text)


@pytest.mark.parametrize(("period_s", "every"), [
    (0.05, 1),   # 20 Hz: every cycle (under 50 Hz)
    (0.02, 1),   # 50 Hz exactly: every cycle
    (0.01, 2),   # 100 Hz: every 2nd, 50 Hz
    (0.001, 20),  # 1 kHz: every 20th, 50 Hz
])
def test_the_live_view_sends_every_nth_cycle_for_at_most_50_hz(period_s: float, every: int) -> None:
    assert live_every(period_s) == every


def test_a_driven_path_closes_a_segment_a_second_each_joined_to_the_last() -> None:
    trail = Trail("true", enc.color(0, 1, 0))
    period = 0.25
    closed = [trail.add(k * period, enc.stamp(0), float(k), 0.0) for k in range(10)]
    segments = [json.loads(e) for e in closed if e is not None]
    # Points at t = 0, 0.25, ... 2.25 s: a segment closes at the first point SEGMENT_S after its first,
    # t = 1.0 (points 0..4) and t = 2.0 (points 4..8); 8, 9 stay open until the flush.
    assert SEGMENT_S == 1.0
    lines = [[p["x"] for p in s["lines"][0]["points"]] for s in segments]
    assert lines == [[0.0, 1.0, 2.0, 3.0, 4.0], [4.0, 5.0, 6.0, 7.0, 8.0]]
    assert [s["id"] for s in segments] == ["true/000000", "true/000001"]
    last = trail.flush(enc.stamp(0))
    assert last is not None and [p["x"] for p in json.loads(last)["lines"][0]["points"]] == [8.0, 9.0]


def _read(path: Path) -> list[tuple[str, dict[str, object]]]:
    with open(path, "rb") as f:
        return [(c.topic, json.loads(m.data)) for _s, c, m in make_reader(f).iter_messages()]


def test_the_can_tap_records_each_frame_as_logged_and_copies_its_bytes(tmp_path: Path) -> None:
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False, period_s=0.01)
    msg = can.Message(arbitration_id=0x0D, data=bytearray(b"\x01\x02\x03\x04"), is_extended_id=False)
    with CanLogger(tmp_path / "can.log", tap=rec) as logger:
        logger.write(msg, 1.5, is_rx=False)
        msg.data[0] = 0xFF  # the caller reuses its message: the record keeps what was logged
        logger.write(msg, 1.25, is_rx=True)  # earlier than the record before: logged at 1.5 (never backwards)
    rec.close()
    frames = [m for topic, m in _read(tmp_path / "run.mcap") if topic == "/can"]
    assert [(f["data"], f["rx"], f["timestamp"]) for f in frames] == [
        ([1, 2, 3, 4], False, {"sec": 1, "nsec": 500_000_000}),
        ([255, 2, 3, 4], True, {"sec": 1, "nsec": 500_000_000})]


def test_in_batches_the_can_tap_takes_each_records_line_and_the_frames_come_back_whole(tmp_path: Path) -> None:
    # Lockstep: the tap is handed the line made for can.log and the DLC; the writer reads the frame back
    # from the line with python-can's reader. A remote frame's DLC (not in the line) and an error frame
    # (its line holds neither id nor direction: it is tapped as a frame) come back as they were logged.
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False, period_s=0.01)
    sent = [
        (can.Message(arbitration_id=0x0D, data=bytearray(b"\x01\x02\x03\x04"), is_extended_id=False), 0.01, False),
        (can.Message(arbitration_id=0x2C, is_remote_frame=True, dlc=8, is_extended_id=False), 0.02, False),
        (can.Message(arbitration_id=0x2C, data=bytes(range(8)), is_extended_id=False), 0.02, True),
        (can.Message(arbitration_id=0x123, is_error_frame=True, data=bytes(8), is_extended_id=False), 0.021, True),
        (can.Message(arbitration_id=0x18FF50E5, data=b"\xaa", is_extended_id=True), 0.0300004, True),
    ]
    with CanLogger(tmp_path / "can.log", write_through=False, tap=rec) as logger:
        for msg, t, rx in sent:
            logger.write(msg, t, is_rx=rx)
    rec.close()
    frames = [m for topic, m in _read(tmp_path / "run.mcap") if topic == "/can"]
    assert [(f["id"], f["extended"], f["remote"], f["error"], f["dlc"], f["data"], f["rx"]) for f in frames] == [
        (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.dlc,
         [] if m.is_remote_frame else list(m.data), rx) for m, _, rx in sent]
    # The frames' times are can.log's (microseconds: the error frame, tapped whole, has its own).
    assert [f["timestamp"]["nsec"] for f in frames] == [10_000_000, 20_000_000, 20_000_000, 21_000_000, 30_000_000]


def test_the_tlog_tap_records_each_packet_decoded_with_its_direction(tmp_path: Path) -> None:
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False, period_s=0.01,
                   own_system_id=1)
    robot, gcs = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), mavlink2.MAVLink(None, srcSystem=255)
    sent = robot.heartbeat_encode(10, 3, 0, 0, 4).pack(robot)
    received = gcs.param_request_read_encode(1, 1, b"CTL_PERIOD", -1).pack(gcs)
    tlog = TlogWriter(tmp_path / "telemetry.tlog", tap=rec.mavlink_packet)
    tlog.write(100.0, sent)
    tlog.write(100.5, received)
    tlog.close()
    rec.close()
    msgs = [m for topic, m in _read(tmp_path / "run.mcap") if topic == "/mavlink"]
    assert [(m["name"], m["rx"], m["sysid"]) for m in msgs] == [("HEARTBEAT", False, 1),
                                                                ("PARAM_REQUEST_READ", True, 255)]
    assert msgs[0]["fields"]["type"] == 10 and msgs[1]["fields"]["param_id"] == "CTL_PERIOD"
    assert bytes.fromhex(str(msgs[0]["packet"])) == sent


def _first_cycle() -> CycleRecord:
    """Cycle 0 of the default configuration's firmware loop, its drives not heard yet."""
    config = load_config(None, [])
    loop = build_loop(config, load_reference(config))
    feedback = (DriveFeedback(), DriveFeedback())
    return CycleRecord(0.0, loop.step(LoopInputs(0.0, feedback, 0)), feedback, loop.reference)


def test_in_wall_time_a_queue_past_its_bound_is_emptied_and_counted_at_the_next_cycle(tmp_path: Path) -> None:
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=True, period_s=0.01,
                   max_backlog=3)
    msg = can.Message(arbitration_id=1, data=b"\x00")
    for _ in range(5):  # the taps only append; no cycle has woken the writer
        rec.can_frame(msg, 1.0, False)
    rec.on_cycle(_first_cycle())  # 5 records >= 3: all 5 dropped, the recording goes on from this cycle
    rec.close()
    assert rec.dropped == 5
    topics = [topic for topic, _ in _read(tmp_path / "run.mcap")]
    assert "/can" not in topics and topics.count("/status") == 1


def test_in_lockstep_the_queue_is_written_between_cycles_once_it_holds_a_batch(tmp_path: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(recorder_module, "LOCKSTEP_BATCH", 4)
    monkeypatch.setattr(recorder_module, "LOCKSTEP_MAX", 10)
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False, period_s=0.01)
    line = "(0.010000) vcan0 009#0000000000000000 R\n"
    for _ in range(3):
        rec.can_line(line, 8)
    rec.idle()
    assert rec.messages == 0  # 3 records: not a batch yet
    rec.can_line(line, 8)
    rec.idle()
    assert rec.messages == 4  # a batch: written between the cycles
    for _ in range(9):  # a scheduler that never calls idle: the cycle writes the queue at LOCKSTEP_MAX
        rec.can_line(line, 8)
    rec.on_cycle(_first_cycle())
    assert rec.messages > 4 + 9
    rec.close()


def test_a_recording_that_got_no_message_leaves_no_file(tmp_path: Path) -> None:
    rec = Recorder({"mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False, period_s=0.01)
    rec.close()
    assert not (tmp_path / "run.mcap").exists()


@pytest.mark.parametrize("command", ["link.runtime.main", "hil_sim.commands.run"])
def test_live_without_the_sdk_says_how_to_get_it_in_one_line_before_anything_opens(tmp_path: Path,
                                                                                   command: str) -> None:
    # A child process in which the SDK cannot be imported, as on a robot's base install.
    code = (f"import sys; sys.modules['foxglove'] = None; from {command} import main; "
            "sys.exit(main(sys.argv[1:]))")
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", code, "--bus", "virtual:nobody", "--arm-auto", "--no-progress",
                           "--live", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'difftrack[live]'" in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()


class _BrokenSink:
    """A sink whose medium has failed (a full disk): every write raises."""

    def write(self, spec: object, t_ns: int, data: bytes, k: int) -> None:
        raise OSError(28, "No space left on device")

    def close(self) -> None:
        pass

    def section(self) -> dict[str, object]:
        return {}


def test_a_sink_that_fails_is_left_out_and_the_other_goes_on(tmp_path: Path) -> None:
    rec = Recorder({"broken": _BrokenSink(), "mcap": McapSink(tmp_path / "run.mcap", period_s=0.01)}, wall=False,
                   period_s=0.01)
    msg = can.Message(arbitration_id=1, data=b"\x00")
    for _ in range(3):
        rec.can_frame(msg, 1.0, False)
    rec.close()
    assert rec.sink_errors == {"broken": 1} and rec.write_errors == 0
    assert [topic for topic, _ in _read(tmp_path / "run.mcap")] == ["/can"] * 3
