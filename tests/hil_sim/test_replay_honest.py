"""difftrack replay is honest about its input: each bad log refused in one line, or replayed with its problems named.

Every input is built here from one short lockstep run's ``can.log`` with
python-can's own writers (``can.Logger``: ``.csv`` keeps a frame's stamp as
given, where the candump and BLF writers clamp one that goes back to the
first frame's), then cut, reordered or re-addressed. Refused: exit 2, one
line on stderr naming the log, no exception text. Replayed with problems:
exit 1, each problem by its stable name on stderr and in ``replay.json``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import can
import pytest

from hil_sim.cli import main

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_replay_honest")

#: What a refusal must not print: a traceback or an exception's name from inside a reader.
RAW = re.compile(r"Traceback|Error:|Exception|struct\.|codec can't|unpack")


@pytest.fixture(scope="module")
def frames(tmp_path_factory: pytest.TempPathFactory) -> list[can.Message]:
    """The frames of a 3 s lockstep run (about 60 cycles: 2 setpoints, 20 encoder frames ... each)."""
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "--clock", "sim", "--no-progress", "--no-plot", "--out", str(out),
                 "--set", "scenario.duration_s=3.0"]) == 0
    return list(can.LogReader(str(out / "can.log")))


def _copy(m: can.Message, *, t: float | None = None, arb: int | None = None) -> can.Message:
    return can.Message(timestamp=m.timestamp if t is None else t,
                       arbitration_id=m.arbitration_id if arb is None else arb, data=m.data, dlc=m.dlc,
                       is_extended_id=False, is_remote_frame=m.is_remote_frame, is_rx=m.is_rx)


def _write(path: Path, msgs: list[can.Message]) -> Path:
    with can.Logger(str(path)) as writer:
        for m in msgs:
            writer.on_message_received(m)
    return path


def _replay(log: Path, capsys: pytest.CaptureFixture[str], *flags: str) -> tuple[int, str, Path]:
    out = log.parent / "out"
    code = main(["replay", str(log), "--no-plot", "--out", str(out), *flags])
    return code, capsys.readouterr().err, out


def _refused(log: Path, capsys: pytest.CaptureFixture[str], words: str) -> None:
    code, err, out = _replay(log, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"difftrack replay: {log}: ") and words in lines[0], err
    assert not RAW.search(err), err
    assert not (out / "trace.csv").exists()


def _flagged(log: Path, capsys: pytest.CaptureFixture[str], name: str) -> dict:
    code, err, out = _replay(log, capsys)
    assert code == 1
    summary = json.loads((out / "replay.json").read_text())
    assert name in [p["name"] for p in summary["problems"]]
    assert f"difftrack replay: {name}: " in err and not RAW.search(err), err
    return summary


def test_a_clean_log_replays_with_no_problem_exit_0(frames: list[can.Message], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    code, err, out = _replay(_write(tmp_path / "clean.csv", frames), capsys)
    summary = json.loads((out / "replay.json").read_text())
    assert (code, summary["problems"], len(summary["sessions"])) == (0, [], 1) and err == ""
    assert summary["odometry_reorigins"] == 0 and summary["cycles"] > 55


def test_timestamps_going_backwards_throughout_are_refused(frames: list[can.Message], tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    # The frames in file order, their stamps reversed: each is stamped before the one it follows.
    stamps = [m.timestamp for m in frames]
    log = _write(tmp_path / "reversed.csv", [_copy(m, t=stamps[-1 - i]) for i, m in enumerate(frames)])
    _refused(log, capsys, "not in time order")


def test_every_50th_frame_5_s_back_is_left_out_and_named_and_the_rest_replays_as_the_clean_log(
        frames: list[can.Message], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    clean_code, _, clean_out = _replay(_write(tmp_path / "clean.csv", frames), capsys)
    clean = json.loads((clean_out / "replay.json").read_text())
    back = [_copy(m, t=m.timestamp - 5.0) if i % 50 == 49 else m for i, m in enumerate(frames)]
    (tmp_path / "b").mkdir()
    summary = _flagged(_write(tmp_path / "b" / "back.csv", back), capsys, "frames_out_of_order")
    # len(frames) // 50 of them, each 5 s back; no re-origin (it made 17 once), the odometry within
    # the few encoder samples lost of the clean log's distance.
    assert summary["frames_out_of_order"] == len(frames) // 50
    assert "(up to 5.000 s back)" in summary["problems"][0]["text"]
    assert summary["odometry_reorigins"] == 0 and clean_code == 0
    assert summary["distance_m"] == pytest.approx(clean["distance_m"], rel=0.01)


def test_a_blf_cut_in_half_replays_its_first_half_and_says_it_was_cut(
        frames: list[can.Message], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    whole = _write(tmp_path / "whole.blf", frames).read_bytes()
    (tmp_path / "cut.blf").write_bytes(whole[:len(whole) // 2])
    summary = _flagged(tmp_path / "cut.blf", capsys, "log_cut_short")
    assert 0 < summary["cycles"] < 45  # about half of some 60
    assert f"of the {len(whole):,} bytes its header gives" in summary["problems"][0]["text"]


def test_a_blf_cut_to_100_bytes_is_refused(frames: list[can.Message], tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    whole = _write(tmp_path / "whole.blf", frames).read_bytes()
    (tmp_path / "tiny.blf").write_bytes(whole[:100])
    _refused(tmp_path / "tiny.blf", capsys, "holds no CAN frame")


def test_a_blf_cut_inside_its_header_is_refused(frames: list[can.Message], tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    whole = _write(tmp_path / "whole.blf", frames).read_bytes()
    (tmp_path / "stub.blf").write_bytes(whole[:40])
    _refused(tmp_path / "stub.blf", capsys, "cannot be read as a .blf log")


def test_an_empty_log_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty.log").write_text("")
    _refused(tmp_path / "empty.log", capsys, "holds no CAN frame")


def test_a_garbage_asc_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "garbage.asc").write_text("hello world\nthis is not\x01 a log\n12 34 56\n")
    _refused(tmp_path / "garbage.asc", capsys, "holds no CAN frame")


def test_binary_bytes_in_a_candump_log_are_refused_without_the_decoders_text(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "binary.log").write_bytes(bytes(range(256)) * 8)
    _refused(tmp_path / "binary.log", capsys, "bytes that are not text")


def test_a_candump_log_with_a_broken_last_line_replays_what_came_before_and_says_where_it_stopped(
        frames: list[can.Message], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A line cut after its interface name (python-can's reader once let "not enough values to unpack" out).
    log = _write(tmp_path / "broken.log", frames)
    log.write_text(log.read_text() + "(1.0) can0\n")
    summary = _flagged(log, capsys, "log_unreadable_after")
    assert f"past frame {len(frames)}" in summary["problems"][0]["text"]
    assert summary["cycles"] > 55  # every frame before the broken line replayed


def test_a_log_of_other_node_ids_is_refused_naming_the_ones_it_has(
        frames: list[can.Message], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Nodes 0 and 1 moved to 3 and 4 (CANSimple ids are node << 5 | command).
    moved = [_copy(m, arb=(m.arbitration_id & 0x1F) | ((m.arbitration_id >> 5) + 3) << 5) for m in frames]
    log = _write(tmp_path / "other.log", moved)
    _refused(log, capsys, "node ids 3, 4")
    code, _, out = _replay(log, capsys, "--set", "drives.node_id_left=3", "--set", "drives.node_id_right=4")
    assert code == 0 and json.loads((out / "replay.json").read_text())["cycles"] > 55


def test_a_log_of_several_sessions_is_split_each_its_own_trace_and_selectable(
        frames: list[can.Message], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Three runs' frames, 20 s of silence between: three sessions, each from the start pose.
    span = frames[-1].timestamp - frames[0].timestamp + 20.0
    log = _write(tmp_path / "three.log", [_copy(m, t=m.timestamp + k * span) for k in range(3) for m in frames])
    code, err, out = _replay(log, capsys)
    summary = json.loads((out / "replay.json").read_text())
    assert code == 0 and err == "" and [s["dir"] for s in summary["sessions"]] == ["session-1", "session-2",
                                                                                  "session-3"]
    one = [json.loads((out / f"session-{i}" / "replay.json").read_text()) for i in (1, 2, 3)]
    assert len({(s["cycles"], round(s["distance_m"], 12)) for s in one}) == 1  # the same run three times
    assert [s["t_start_s"] for s in one] == pytest.approx([one[0]["t_start_s"] + k * span for k in range(3)])
    assert all((out / f"session-{i}" / "trace.csv").is_file() for i in (1, 2, 3))
    code, _, picked = _replay(log, capsys, "--session", "2")
    assert code == 0 and json.loads((picked / "replay.json").read_text())["session"] == 2
    assert main(["replay", str(log), "--no-plot", "--out", str(tmp_path / "x"), "--session", "4"]) == 2
