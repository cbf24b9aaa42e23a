"""The receive side of any drive client on a python-can bus: its own echoes, honest receive times.

Family-neutral (nothing here knows a drive protocol): the ODrive client
(:class:`link.odrive.pair.DrivePair`) uses both, and so can another drive
family on the same kind of bus.

:class:`EchoMemory`
    Buses that loop a node's own frames back to it (python-can's
    ``udp_multicast`` does) deliver copies of what this node sent: the
    memory recognises such a copy, identical to a frame just sent, so the
    client neither logs nor dispatches it.
:func:`drain_bus`
    A poll's frames taken without blocking, within a budget, a failing
    ``recv`` counted (:data:`MAX_CONSECUTIVE_RX_ERRORS` in a row end it).
:class:`ReceiveTimes`
    The time a received frame is stamped with on the loop's time base, from
    the clock python-can stamps frames on (``rx_clock``), and the time its
    log record carries (``log_clock``); frames too old to use, and
    timestamps that cannot be right, are counted.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, Final

import can

#: Frames remembered for echo recognition (a few cycles' worth).
ECHO_MEMORY: Final = 128
#: How far in the future a timestamp may be and still count as "arrived after the clock was read".
_EARLY_S: Final = 1e-3

#: ``recv`` calls raising in a row that end a drain (a failing bus: the next poll tries again).
MAX_CONSECUTIVE_RX_ERRORS: Final = 32

FrameKey = tuple[int, bool, int, bytes]
"""(id, remote, DLC, data): what makes two frames the same frame."""


def frame_key(msg: can.Message) -> FrameKey:
    """The identity of a frame for echo recognition (a remote frame's data does not count)."""
    return (msg.arbitration_id, msg.is_remote_frame, msg.dlc,
            b"" if msg.is_remote_frame else bytes(msg.data))


class EchoMemory:
    """The frames this node sent recently, to recognise the copies an echoing bus hands back.

    Parameters
    ----------
    enabled
        The bus loops our own frames back (``udp_multicast``). Off for buses
        that do not (virtual, socketcan without receive_own_messages), where
        an identical frame is another node's: nothing is remembered, nothing
        is an echo.
    """

    def __init__(self, enabled: bool, *, memory: int = ECHO_MEMORY) -> None:
        self.enabled = enabled
        self._sent: deque[FrameKey] = deque(maxlen=memory)

    def sent(self, msg: can.Message) -> None:
        """Remember a frame this node sent."""
        if self.enabled:
            self._sent.append(frame_key(msg))

    def take_echo(self, msg: can.Message) -> bool:
        """Whether ``msg`` is the copy of a frame this node sent (forgotten once recognised)."""
        if not self.enabled:
            return False
        key = frame_key(msg)
        if key in self._sent:
            self._sent.remove(key)
            return True
        return False


class ReceiveTimes:
    """Receive and log times of frames on the loop's time base (see :meth:`feedback_time`).

    Parameters
    ----------
    rx_clock
        The clock ``msg.timestamp`` of received frames is on, read once per
        drain (:meth:`wall_s`); ``None``: every frame is stamped with the
        drain's ``now_s``, as if it had just arrived.
    log_clock
        The clock of the log's records; ``None``: the loop's time base.
    max_rx_age_s
        Largest age a frame's timestamp may imply (with ``rx_clock``).

    Raises
    ------
    ValueError
        ``max_rx_age_s`` not finite and positive.
    """

    def __init__(self, rx_clock: Callable[[], float] | None, log_clock: Callable[[], float] | None,
                 max_rx_age_s: float) -> None:
        if not (math.isfinite(max_rx_age_s) and max_rx_age_s > 0.0):
            raise ValueError(f"max_rx_age_s must be > 0, got {max_rx_age_s!r}")
        self.rx_clock = rx_clock
        self.log_clock = log_clock
        self.max_rx_age_s = float(max_rx_age_s)
        #: Frames stamped ``now_s`` because their timestamp was implausible.
        self.suspect = 0
        #: Frames older than ``max_rx_age_s`` when taken: logged, not used as feedback.
        self.stale = 0

    def wall_s(self) -> float | None:
        """``rx_clock`` now (once per drain), or ``None`` without one."""
        return self.rx_clock() if self.rx_clock is not None else None

    @staticmethod
    def age_s(wall_s: float | None, timestamp: object) -> float:
        """A frame's age on the bus's clock; NaN without a clock or without a stamp."""
        return wall_s - timestamp if wall_s is not None and isinstance(timestamp, (int, float)) else math.nan

    def feedback_time(self, age_s: float, now_s: float, wall_s: float | None) -> float | None:
        """A frame's receive time on the loop's time base from its age; ``None``: too old to use.

        ``now_s`` without ``rx_clock``; with it, ``now_s - age``, never later
        than ``now_s`` (an age a little below zero, a frame that arrived after
        the clock was read, counts as 0). A timestamp in the future (beyond
        1 ms) is taken for a step of the wall clock between the kernel's stamp
        and our read, not for old data: stamped ``now_s`` and counted in
        :attr:`suspect`. One that is not a finite number cannot be aged: not
        used (counted in both :attr:`suspect` and :attr:`stale`).
        """
        if wall_s is None:
            return now_s
        age = age_s
        if 0.0 <= age <= self.max_rx_age_s:
            return now_s - age
        if -_EARLY_S <= age < 0.0:  # it arrived after the clock was read for this poll
            return now_s
        if not math.isfinite(age):
            self.suspect += 1
        elif age < 0.0:
            self.suspect += 1
            return now_s
        self.stale += 1
        return None

    def stamp(self, timestamp: object, now_s: float, wall_s: float | None) -> tuple[float | None, float]:
        """A received frame's (:meth:`feedback_time`, :meth:`received_log_time`), its age from
        :meth:`age_s`: what the receive path asks of a frame whose feedback it uses, in one call.

        The same values and counts as the three calls; the case of every
        frame of a lockstep run (a plausible age, no ``log_clock``) without them.
        """
        if wall_s is not None and self.log_clock is None and type(timestamp) is float:
            age = wall_s - timestamp
            if 0.0 <= age <= self.max_rx_age_s:
                t = now_s - age  # feedback_time's; received_log_time's too (age 0: now_s - 0.0 is now_s)
                return t, t
        age = self.age_s(wall_s, timestamp)
        return self.feedback_time(age, now_s, wall_s), self.received_log_time(timestamp, age, now_s)

    def received_log_time(self, timestamp: object, age_s: float, now_s: float) -> float:
        """The time a received frame's log record carries; counts nothing.

        Without ``log_clock``: its receive time on the loop's time base (``now_s``
        when its age is not plausible). With it: the bus's own timestamp when
        ``rx_clock`` is that clock and the age is plausible, else the clock's time.
        """
        plausible = -_EARLY_S <= age_s <= self.max_rx_age_s  # False for NaN
        if self.log_clock is None:
            return now_s - age_s if plausible and age_s > 0.0 else now_s
        if plausible and self.rx_clock is self.log_clock:
            return float(timestamp)  # type: ignore[arg-type]  # a number: its age is finite
        return self.log_clock()

    def sent_log_time(self, now_s: float) -> float:
        """The time a sent frame's log record carries: ``now_s``, or ``log_clock`` when there is one."""
        return now_s if self.log_clock is None else self.log_clock()


def drain_bus(bus: can.BusABC, max_frames: int, receive: Callable[[can.Message, float, Any], None], now_s: float,
              wall: Any) -> tuple[int, int]:
    """Take up to ``max_frames`` frames from ``bus`` without blocking, each handed to ``receive(msg, now_s, wall)``.

    A ``recv`` that raises (``can.CanError``, ``OSError``) uses one frame of
    the budget and is counted; only :data:`MAX_CONSECUTIVE_RX_ERRORS` in a
    row end the drain early. Returns (frames taken, ``recv`` errors).
    """
    taken = budget = errors = errors_in_row = 0
    recv = bus.recv
    while budget < max_frames:
        budget += 1
        try:
            msg = recv(timeout=0.0)
        except (can.CanError, OSError):
            errors += 1
            errors_in_row += 1
            if errors_in_row >= MAX_CONSECUTIVE_RX_ERRORS:
                break
            continue
        if msg is None:
            break
        errors_in_row = 0
        taken += 1
        receive(msg, now_s, wall)
    return taken, errors
