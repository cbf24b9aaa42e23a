"""candump ``-L`` lines as python-can's own ``.log`` writer writes them, for a log written in batches.

:class:`CandumpLines` turns a frame into the line
:class:`can.io.CanutilsLogWriter` would write for it, byte for byte (the
same timestamp rule, channel name, id width, flags and direction; the tests
compare the two on arbitrary frames). :class:`link.canlog.CanLogger` uses it
in lockstep, where records reach the file in batches: a line per record, one
``write`` per batch, instead of python-can's writer taking a
:class:`can.Message` per record.
"""

from __future__ import annotations

from typing import Final

import can

#: python-can's candump constants (``can.io.canutils``).
CAN_ERR_FLAG: Final = 0x20000000
CAN_ERR_BUSERROR: Final = 0x00000080
CANFD_BRS: Final = 0x01
CANFD_ESI: Final = 0x02
_ERROR_ID: Final = f" {CAN_ERR_FLAG | CAN_ERR_BUSERROR:08X}#"


def candump_channel(channel: str | int | None, default: str = "vcan0") -> str:
    """The channel name a record carries: ``channel`` (a number ``n`` is ``can<n>``), else the writer's default."""
    name = channel if channel is not None else default
    if isinstance(name, int) or (isinstance(name, str) and name.isdigit()):
        return f"can{name}"
    return str(name)


class CandumpLines:
    """Lines of one ``.log`` file, in order (python-can's writer keeps one timestamp of state).

    As :class:`can.io.CanutilsLogWriter`: the first record's timestamp (0
    when it has none) is the floor of every later one; a record stamped
    earlier carries that timestamp instead.
    """

    def __init__(self) -> None:
        self.last_timestamp: float | None = None
        # The classic frames of every cycle, their text in pieces kept: the newest timestamp's
        # "(...) " (the frames of one tick share it), and " <channel> <id>#" per id and direction.
        self._stamp_value = 0.0
        self._stamp_text = ""
        self._heads_channel = ""
        self._heads: dict[int, str] = {}

    def line(self, msg: can.Message, timestamp: float, channel: str, is_rx: bool) -> str:
        """The line of ``msg`` stamped ``timestamp`` on ``channel`` (its direction ``is_rx``), newline included."""
        if self.last_timestamp is None:
            self.last_timestamp = timestamp or 0.0
        if timestamp < self.last_timestamp:
            timestamp = self.last_timestamp
        error = msg.is_error_frame
        if not (error or msg.is_extended_id or msg.is_remote_frame or msg.is_fd):  # every cycle's frames
            # The same text as f"({timestamp:f}) {channel} {id:03X}#{data}" + " R\n" / " T\n", its
            # pieces kept. A zero is formatted each time (0.0 and -0.0 are equal, their texts are not).
            if timestamp != self._stamp_value or not timestamp:
                self._stamp_value = timestamp
                self._stamp_text = f"({timestamp:f})"
            if channel != self._heads_channel:
                self._heads_channel = channel
                self._heads = {}
            key = msg.arbitration_id << 1 | is_rx
            head = self._heads.get(key)
            if head is None:
                head = self._heads[key] = f" {channel} {msg.arbitration_id:03X}#"
            return self._stamp_text + head + msg.data.hex().upper() + (" R\n" if is_rx else " T\n")
        if error:
            head, eol = _ERROR_ID, "\n"
        else:
            head = f" {msg.arbitration_id:08X}#" if msg.is_extended_id else f" {msg.arbitration_id:03X}#"
            eol = " R\n" if is_rx else " T\n"
        text = f"({timestamp:f}) {channel}{head}"
        if msg.is_remote_frame:
            return f"{text}R{eol}"
        if msg.is_fd:
            flags = (CANFD_BRS if msg.bitrate_switch else 0) | (CANFD_ESI if msg.error_state_indicator else 0)
            text += f"#{flags:X}"
        return f"{text}{msg.data.hex().upper()}{eol}"
