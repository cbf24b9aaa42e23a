"""A bus that remembers what passed through it: the witness of the log check.

:class:`BusWitness` wraps any ``can.BusABC`` (python-can's pattern: it
implements ``send`` and ``_recv_internal``) and records, in order, every
frame its owner received from it and every frame its owner sent through it
without an error. It is placed directly under the code whose log is checked
(the drive client, the emulator node), so it sees exactly what that code saw,
after fault injection, independently of the logger.
"""

from __future__ import annotations

import can

#: One witnessed frame: (is_rx, arbitration_id, is_extended_id, is_remote_frame, data).
FrameKey = tuple[bool, int, bool, bool, bytes]


def frame_key(msg: can.Message, *, is_rx: bool) -> FrameKey:
    """The fields a candump ``.log`` keeps of a frame (an RTR frame's DLC is not kept)."""
    data = b"" if msg.is_remote_frame else bytes(msg.data)
    return (is_rx, int(msg.arbitration_id), bool(msg.is_extended_id), bool(msg.is_remote_frame), data)


class BusWitness(can.BusABC):
    """Record every frame received from and sent through ``bus``.

    Parameters
    ----------
    bus
        The bus to wrap; it is shut down with this one.

    Attributes
    ----------
    frames
        :data:`FrameKey` of each frame, in the order the owner saw them.
    send_errors
        ``send`` calls that raised (the frame did not go out; not recorded).
    """

    def __init__(self, bus: can.BusABC) -> None:
        self._inner = bus
        self.frames: list[FrameKey] = []
        self.send_errors = 0
        self.channel_info = f"BusWitness({bus.channel_info})"
        super().__init__(channel="witness")

    @property
    def inner(self) -> can.BusABC:
        """The wrapped bus."""
        return self._inner

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send through the wrapped bus; record the frame once it went out."""
        try:
            self._inner.send(msg, timeout)
        except Exception:
            self.send_errors += 1
            raise
        self.frames.append(frame_key(msg, is_rx=False))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self._inner.recv(timeout)
        if msg is not None:
            self.frames.append(frame_key(msg, is_rx=True))
        return msg, False

    def shutdown(self) -> None:
        """Shut this bus and the wrapped one down (idempotent)."""
        if not getattr(self._inner, "_is_shutdown", False):
            self._inner.shutdown()
        super().shutdown()
