"""The bench's in-process CAN bus for lockstep runs: python-can's ``virtual``, without its costs.

:class:`LockstepBus` is a :class:`can.BusABC` (python-can's pattern: it
implements ``send`` and ``_recv_internal``; filters, context management and
``shutdown`` are python-can's own, and so is ``recv`` except for its two
cases a lockstep drain meets every time: a frame waiting and no filter set,
and nothing waiting with a zero timeout, answered at once, with python-can's
own debug record of the frame when that level is on). Handles opened on the
same channel in one process see each other's frames, as on python-can's
``virtual`` bus, with the same delivery guarantees: every other handle on the
channel receives its own copy of each frame, in order, exactly once; the
sender does not receive its own frames (unless ``receive_own_messages``).
What it leaves out is what a lockstep run pays for and never uses:

- ``virtual`` deep-copies each frame per receiver through :func:`copy.deepcopy`
  (its generic memo machinery); here the copy is one :class:`can.Message`
  construction with the same fields (the payload copied, so a sender may
  reuse its message);
- ``virtual`` puts each frame through a :class:`queue.Queue` (a lock and a
  condition per ``put`` and ``get``, even for ``recv(timeout=0)``); here a
  :class:`collections.deque`, whose ``append`` and ``popleft`` are atomic,
  and a condition only while a ``recv`` with a timeout waits;
- ``virtual`` stamps each frame with ``time.time()`` unless
  ``preserve_timestamps``; here the sender's timestamp is kept (in lockstep
  it is the simulated time the emulator sent the frame at);
- ``BusABC.recv`` reads the wall clock twice and looks at the filters for
  every frame; here a drain's ``recv(timeout=0)`` takes the frame waiting.

``difftrack bench speed`` measures both buses per frame side by side; the
bench's :class:`~hil_sim.plants.EmulatedPlant` uses this one in lockstep
only, and python-can's ``virtual`` in wall time. The bus contract suite
(``tests/link/test_bus_contract.py``) runs against it as against every bus.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any, Final

import can
from can.bus import CanProtocol

#: Open handles per channel (a channel is any string, as ``virtual``'s are), replaced, never
#: changed in place, when a handle joins or leaves: a ``send`` iterates a stable tuple.
_channels: Final[dict[str, tuple[LockstepBus, ...]]] = {}
_channels_lock: Final = threading.Lock()

#: python-can's own logger of received frames (``BusABC.recv`` writes to it at RECV_LOGGING_LEVEL).
_CAN_LOG: Final = logging.getLogger("can.bus")


class LockstepBus(can.BusABC):
    """One handle on an in-process channel; see the module docstring.

    Parameters
    ----------
    channel
        The channel name; handles of this process on the same name see each other.
    receive_own_messages
        Also receive a copy of the frames this handle sends.
    """

    def __init__(self, channel: str = "difftrack", *, receive_own_messages: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.channel_id = channel
        self.channel_info = f"lockstep bus channel {channel}"
        self._can_protocol = CanProtocol.CAN_20
        self.receive_own_messages = receive_own_messages
        self._queue: deque[can.Message] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._waiting = 0
        self._open = True
        with _channels_lock:
            _channels[channel] = (*_channels.get(channel, ()), self)

    def _check_open(self) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of ``msg`` to every other open handle on the channel (never blocks).

        Raises
        ------
        can.CanOperationError
            This handle is shut down.
        """
        if not self._open:
            self._check_open()
        channel = self.channel_id
        for peer in _channels.get(channel, ()):
            if peer is self and not self.receive_own_messages:
                continue
            # Positionally: timestamp, id, extended, remote, error, channel, dlc, data, fd, rx, brs, esi.
            remote = msg.is_remote_frame
            copy = can.Message(msg.timestamp, msg.arbitration_id, msg.is_extended_id, remote,
                               msg.is_error_frame, channel, msg.dlc, None if remote else bytearray(msg.data),
                               msg.is_fd, peer is not self, msg.bitrate_switch, msg.error_state_indicator)
            peer._queue.append(copy)
            if peer._waiting:
                with peer._cond:
                    peer._cond.notify_all()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's ``recv``; a frame waiting with no filter set, or none with ``timeout <= 0``, at once.

        Raises
        ------
        can.CanOperationError
            This handle is shut down.
        """
        if self._filters is None and self._open:
            queue = self._queue
            if queue:
                msg = queue.popleft()
                if _CAN_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
                    _CAN_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
                return msg
            if timeout is not None and timeout <= 0.0:
                return None
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._check_open()
        queue = self._queue
        if queue:
            return queue.popleft(), False
        if timeout is not None and timeout <= 0.0:
            return None, False
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._waiting += 1
            try:
                while not queue:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0.0:
                        return None, False
                    self._cond.wait(remaining)
                    self._check_open()
                return queue.popleft(), False
            finally:
                self._waiting -= 1

    def shutdown(self) -> None:
        """Leave the channel (idempotent); frames still queued for this handle are dropped."""
        super().shutdown()
        if not self._open:
            return
        self._open = False
        with _channels_lock:
            rest = tuple(p for p in _channels.get(self.channel_id, ()) if p is not self)
            if rest:
                _channels[self.channel_id] = rest
            else:
                _channels.pop(self.channel_id, None)
        with self._cond:
            self._cond.notify_all()
