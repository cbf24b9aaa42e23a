"""candump lines of a log written in batches against python-can's own ``.log`` writer, byte for byte."""

from __future__ import annotations

import io
import random

import can
from can.io.canutils import CanutilsLogWriter

from link.candump import CandumpLines


def _frames(rng: random.Random, n: int) -> list[tuple[can.Message, float, str, bool]]:
    """Frames of every kind a log meets, with timestamps that repeat (a tick's frames), go back,
    and include 0.0 and -0.0 (equal, printed differently), on two channels."""
    out = []
    t = 0.0
    for k in range(n):
        kind = rng.choice(["classic", "classic", "classic", "extended", "remote", "fd", "error"])
        data = bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 4, 8])))
        msg = can.Message(arbitration_id=rng.randrange(0x20000000 if kind == "extended" else 0x800),
                          is_extended_id=kind == "extended", is_remote_frame=kind == "remote",
                          is_fd=kind == "fd", is_error_frame=kind == "error",
                          bitrate_switch=kind == "fd" and rng.random() < 0.5,
                          error_state_indicator=kind == "fd" and rng.random() < 0.5,
                          data=None if kind == "remote" else data, dlc=8 if kind == "remote" else None)
        step = rng.choice([0.0, 0.0, 0.001, 0.01, -0.002])
        t = rng.choice([0.0, -0.0]) if k % 97 == 0 else t + step
        out.append((msg, t, rng.choice(["vcan0", "vcan0", "can1"]), rng.random() < 0.5))
    return out


def test_lines_are_python_cans_candump_bytes_for_any_frame_stamp_and_channel():
    # python-can's writer takes each record as a Message carrying its stamp, direction and channel;
    # CandumpLines gets the same fields: the texts must be equal, record by record.
    rng = random.Random(31)
    for first in (0.0, -0.0, 5.0):
        frames = _frames(rng, 3000)
        buffer = io.StringIO()
        writer = CanutilsLogWriter(buffer)
        lines = CandumpLines()
        got = []
        for i, (msg, t, channel, is_rx) in enumerate(frames):
            stamp = first if i == 0 else t
            record = can.Message(
                timestamp=stamp, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame, dlc=msg.dlc,
                data=None if msg.is_remote_frame else msg.data, is_fd=msg.is_fd,
                bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                is_rx=is_rx, channel=channel)
            writer.on_message_received(record)
            got.append(lines.line(msg, stamp, channel, is_rx))
        assert "".join(got) == buffer.getvalue()
