"""``difftrack replay``'s ``run.mcap``: a CAN log's decoded cycles and its frames, for the viewers a run's opens in.

The replay (:mod:`hil_sim.replay`) decodes a log into cycles: the wheel
commands sent, the speeds the drives reported, the odometry pose. This
writes them as a run's recording does (:mod:`link.runtime.recording`): the
odometry pose as ``/tf`` and ``/pose/estimate``, its path as
``/path/driven`` segments, ``/wheels``, and every frame of the log on
``/can``, all at the log's own times (the cycles at their first frame's),
so that a replay's file lies on the same timeline as the run's own
``run.mcap`` in Foxglove. What a log cannot know (the truth, the
reference, the errors, the supervisor) has no channel.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator
from pathlib import Path

import can

from hil_sim.replay import ReplayCycle, ReplayResult
from hil_sim.replay_input import LogFrames
from link.runtime.recording import encode as enc
from link.runtime.recording.channels import BY_TOPIC, MAP_FRAME, PLANE_FRAME, ROBOT_FRAME
from link.runtime.recording.cycle_messages import CycleMessages, Message, Trail
from link.runtime.recording.mcap_sink import McapSink, config_metadata
from link.runtime.recording.options import MCAP_NAME
from link.runtime.runtime_config import RuntimeConfig

_TF, _EST, _WHEELS, _DRIVEN = (BY_TOPIC[t] for t in ("/tf", "/pose/estimate", "/wheels", "/path/driven"))


def _cycle(row: ReplayCycle, t_ns: int, trail: Trail) -> list[Message]:
    s, num = enc.stamp(t_ns), enc.num
    x1, x2, th = row.x1_est_m, row.x2_est_m, row.theta_est_rad
    out: list[Message] = [
        (_TF, t_ns, enc.frame_transforms((enc.static_transform(s, MAP_FRAME, PLANE_FRAME),
                                          enc.transform(s, PLANE_FRAME, ROBOT_FRAME, x1, x2, th)))),
        (_EST, t_ns, enc.pose_in_frame(s, PLANE_FRAME, x1, x2, th)),
        (_WHEELS, t_ns, enc.record(s, (
            ("cmd_left_radps", num(row.wheel_left_cmd_radps)), ("cmd_right_radps", num(row.wheel_right_cmd_radps)),
            ("reported_left_radps", num(row.wheel_left_reported_radps)),
            ("reported_right_radps", num(row.wheel_right_reported_radps)),
            ("true_left_radps", "null"), ("true_right_radps", "null"), ("demanded_peak_radps", "null"),
            ("saturated", "false")))),
    ]
    segment = trail.add(row.t_s, s, x1, x2)
    if segment is not None:
        out.append((_DRIVEN, t_ns, enc.scene_update((segment,))))
    return out


def _cycles(result: ReplayResult, t0_s: float) -> Iterator[Message]:
    trail = Trail("estimate", enc.color(1.0, 0.55, 0.0))
    t_ns = 0
    for row in (row for session in result.sessions for row in session.rows):  # the log's timeline
        t_ns = enc.time_ns(t0_s + row.t_s)
        yield from _cycle(row, t_ns, trail)
    last = trail.flush(enc.stamp(t_ns))
    if last is not None:
        yield _DRIVEN, t_ns, enc.scene_update((last,))


def _frames(frames: Iterator[can.Message]) -> Iterator[Message]:
    for msg in frames:
        yield CycleMessages.can_frame(float(msg.timestamp), msg.arbitration_id, msg.is_extended_id,
                                      msg.is_remote_frame, msg.is_error_frame, msg.dlc, bytes(msg.data), msg.is_rx)


def write_replay_mcap(result: ReplayResult, log_path: Path, config: RuntimeConfig, out_dir: Path) -> Path | None:
    """Write ``out_dir/run.mcap`` of a replayed log (see the module docstring); its path (``None``: an empty log).

    Raises
    ------
    OSError, ValueError
        The log cannot be read again, or the file cannot be written.
    """
    path = Path(out_dir) / MCAP_NAME
    sink = McapSink(path, period_s=config.controller.period_s,
                    metadata={"difftrack.run": {"command": "replay", "log": Path(log_path).name},
                              "difftrack.config": config_metadata(config.as_dict())})
    try:
        # Read as the replay read it (hil_sim.replay_input.LogFrames): a log unreadable part-way gives the
        # frames before that point, as the replay's own outputs do.
        frames = iter(LogFrames(Path(log_path)))
        first = next(frames, None)
        t0 = float(first.timestamp) if first is not None else 0.0  # the replay's times are from this frame
        chained = itertools.chain(() if first is None else (first,), frames)
        # In time order; a frame before the cycle it begins (a tie keeps the frames' stream first).
        for spec, t_ns, data in heapq.merge(_frames(chained), _cycles(result, t0), key=lambda m: m[1]):
            sink.write(spec, t_ns, data, -1)
    finally:
        sink.close()  # removes a file that got no message
    return path if path.exists() else None
