"""What the endpoint takes in: bounded reading, parsing, and what reaches a handler.

:meth:`Inbox.receive` takes input within one call's budget
(``max_rx_messages`` units, ``max_rx_bytes`` bytes) and parses it;
:meth:`Inbox.accept` drops what no handler should see (bad data, unknown
message ids, messages for another system or component), counting each, logs
the rest to the tlog and hands it on with its type name. Input is polled on
a grid of ``input_rate_hz`` (:meth:`Inbox.advance_grid`), so a cycle with
nothing due costs no system call.

On a datagram link every call first drains the socket into a backlog of at
most ``rx_backlog`` datagrams (a ``recvfrom`` each, no parsing), sorted by the
message id in the first packet's header: bulk traffic (parameters, missions:
:data:`BULK_MESSAGE_IDS`) waits in its own queue and at most ``max_rx_bulk``
of it is handled per call, everything else (heartbeats, arming, mode, stop,
guided targets) first. A flood of PARAM_SETs thus neither fills the socket
buffer, where the kernel would drop the station's heartbeats with it, nor
costs a cycle more than its share; what waits is answered later, what
overflows the backlog is counted (``rx_bulk_dropped``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.tlog import TlogWriter
from link.mavlink.transport import Transport

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: ground stations only adopt vehicles with it
#: Message ids of bulk traffic: parameter and mission protocols (handled at most ``max_rx_bulk`` per call).
BULK_MESSAGE_IDS = frozenset((
    mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    mavlink2.MAVLINK_MSG_ID_PARAM_SET, mavlink2.MAVLINK_MSG_ID_MISSION_ITEM,
    mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST, mavlink2.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
    mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, mavlink2.MAVLINK_MSG_ID_MISSION_COUNT,
    mavlink2.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, mavlink2.MAVLINK_MSG_ID_MISSION_ACK,
    mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT,
))


def message_id(datagram: bytes) -> int | None:
    """The message id in the header of the packet ``datagram`` starts with (``None``: not a packet start)."""
    if len(datagram) >= 10 and datagram[0] == mavlink2.PROTOCOL_MARKER_V2:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 6 and datagram[0] == mavlink2.PROTOCOL_MARKER_V1:
        return datagram[5]
    return None


#: Receives each accepted message: ``(type name, message, now_s)``.
Deliver = Callable[[str, Any, float], None]


class Inbox:
    """Reads, parses and filters the input.

    Parameters
    ----------
    cfg
        Budgets (``max_rx_messages``, ``max_rx_bytes``), ``input_rate_hz``
        and the ``system_id`` messages must be for.
    mav, transport
        The parser and where the bytes come from.
    deliver
        Called with every message that passed the filter.
    counters
        The endpoint's counters (``rx_*``).
    tlog, wall_clock
        The telemetry log (or ``None``) and its Unix time source.
    """

    def __init__(self, cfg: MavlinkConfig, mav: Any, transport: Transport, deliver: Deliver, *,
                 counters: dict[str, int], tlog: TlogWriter | None, wall_clock: Callable[[], float]) -> None:
        self._cfg = cfg
        self._mav = mav
        self._transport = transport
        self._deliver = deliver
        self._counters = counters
        self._tlog = tlog
        self._wall = wall_clock
        self._period_s = 1.0 / cfg.input_rate_hz
        #: When the input is polled next (a slot of the ``input_rate_hz`` grid).
        self.next_rx_s = -math.inf
        #: The last call left input for the next one (its budget ran out).
        self.deferred = False
        #: Datagrams drained from the socket, not handled yet: everything but bulk traffic, and bulk traffic.
        self._urgent: deque[bytes] = deque()
        self._bulk: deque[bytes] = deque()
        self._bulk_left = cfg.max_rx_bulk

    @property
    def backlog(self) -> int:
        """Datagrams read and waiting to be handled."""
        return len(self._urgent) + len(self._bulk)

    @property
    def busy(self) -> bool:
        """Input is waiting in the parser, or the parser must start afresh: the next call has work."""
        return self._mav.buf_len() > 0 or self._transport.reset_parser or self.deferred or self.backlog > 0

    def advance_grid(self, now_s: float) -> None:
        """Move the next input poll to the first slot of the ``input_rate_hz`` grid after ``now_s``."""
        if now_s >= self.next_rx_s:
            period = self._period_s
            grid = self.next_rx_s if math.isfinite(self.next_rx_s) else now_s
            self.next_rx_s = grid + period * (math.floor((now_s - grid) / period) + 1)

    def receive(self, now_s: float) -> None:
        """Take input within this call's budget: ``max_rx_messages`` units and ``max_rx_bytes`` bytes.

        A unit is a message handled, or a chunk (datagram) that completed
        none: a flood of packet fragments, each ending mid-packet, is bounded
        as surely as a flood of whole packets. What is left waits in the
        socket (or the parser) for the next call, counted in ``rx_deferred``.
        """
        self.advance_grid(now_s)
        self.deferred = False
        transport, mav = self._transport, self._mav
        if transport.reset_parser:
            transport.reset_parser = False
            self._reset_parser()
        elif not mav.buf and not self.backlog and not transport.readable():
            return  # nothing waiting: the common case, one poll()
        if transport.datagrams:
            self._drain()
        self._bulk_left = self._cfg.max_rx_bulk
        units, taken = self._cfg.max_rx_messages, 0
        byte_budget = self._cfg.max_rx_bytes
        while True:
            if units <= 0 or taken >= byte_budget:
                if mav.buf_len() > 0 or self.backlog or transport.readable():
                    self._counters["rx_deferred"] += 1
                    self.deferred = True  # the rest in the next call, not the next poll
                return
            msg = self._parse(b"") if mav.buf_len() > 0 else None  # leftovers of the last chunk first
            if msg is None:
                chunk = self._next_chunk()
                if chunk is None:
                    if self.backlog:  # bulk traffic past this call's share
                        self._counters["rx_deferred"] += 1
                        self.deferred = True
                    return
                taken += len(chunk)
                msg = self._parse(chunk)
                if msg is None:
                    units -= 1
                    continue
            units -= 1
            self.accept(msg, now_s)

    def _drain(self) -> None:
        """Read what waits in the socket (at most twice ``rx_backlog`` datagrams a call) into the backlog."""
        transport, counters = self._transport, self._counters
        cap = self._cfg.rx_backlog
        reads = 2 * cap
        while reads > 0 and transport.readable():
            chunks = transport.receive(min(reads, cap))
            if not chunks:
                break
            reads -= len(chunks)
            for chunk in chunks:
                counters["rx_bytes"] += len(chunk)
                self._hold(chunk)

    def _hold(self, chunk: bytes) -> None:
        """Queue a datagram read; with the backlog full, bulk traffic gives way (the oldest goes), counted.

        On a signed link everything waits in one queue in arrival order (a
        signature's timestamp must grow per stream: a command handled before
        the parameter set sent ahead of it would make that set a replay);
        the bulk budget still holds, the drain still keeps the heartbeats out
        of the kernel's drops, but a command waits behind the bulk ahead of it.
        """
        bulk = message_id(chunk) in BULK_MESSAGE_IDS
        ordered = self._mav.signing.secret_key is not None
        if self.backlog >= self._cfg.rx_backlog:
            if bulk or ordered or not self._bulk:
                self._counters["rx_bulk_dropped" if bulk else "rx_backlog_dropped"] += 1
                return
            self._bulk.popleft()
            self._counters["rx_bulk_dropped"] += 1
        (self._bulk if bulk or ordered else self._urgent).append(chunk)

    def _next_chunk(self) -> bytes | None:
        """The next datagram (or TCP chunk), ``None`` when nothing waits (or only bulk past its budget)."""
        transport = self._transport
        if transport.datagrams:
            if self._urgent:
                chunk = self._urgent.popleft()
            elif self._bulk:
                if message_id(self._bulk[0]) in BULK_MESSAGE_IDS:  # (on a signed link, not all of it is)
                    if self._bulk_left <= 0:
                        return None
                    self._bulk_left -= 1
                chunk = self._bulk.popleft()
            else:
                return None
        else:
            if not transport.readable():
                return None
            chunks = transport.receive(1)
            if not chunks:
                return None
            chunk = chunks[0]
            self._counters["rx_bytes"] += len(chunk)
        if transport.datagrams and self._mav.buf_len() > 0:
            # the previous datagram ended inside a packet: those bytes are
            # garbage, and must not swallow the start of this datagram
            self._counters["rx_bad"] += 1
            self._reset_parser()
        return chunk

    def _reset_parser(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def _parse(self, data: bytes) -> Any:
        try:
            return self._mav.parse_char(data)
        except Exception:
            self._counters["rx_bad"] += 1
            self._reset_parser()
            return None

    def accept(self, msg: Any, now_s: float) -> None:
        """Count and drop what no handler should see; log and deliver the rest."""
        kind = msg.get_type()
        counters = self._counters
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            counters["rx_refused_signature" if "signature" in reason else "rx_bad"] += 1
            return
        if kind.startswith("UNKNOWN_"):
            counters["rx_unknown"] += 1
            return
        counters["rx_packets"] += 1
        if self._tlog is not None and kind != "SETUP_SIGNING":  # (it would carry a key)
            self._tlog.write(self._wall(), msg.get_msgbuf())
        target_sys = getattr(msg, "target_system", None)
        target_comp = getattr(msg, "target_component", None)
        if (target_sys not in (None, 0, self._cfg.system_id)
                or target_comp not in (None, 0, COMPONENT_ID)):
            counters["rx_not_for_us"] += 1
            return
        self._deliver(kind, msg, now_s)
