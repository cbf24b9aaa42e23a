"""The drive client's receive path: drain the bus without blocking, sort every frame, hand on feedback.

:class:`FrameReceiver` takes what a python-can bus holds (at most a budget
per drain), decodes each frame with the profile's codec and sorts it: an
echo of our own (dropped), an error frame, a frame the codec refuses, an id
that is not the profile's (each counted, logged, not used), another host's
command (evidence of a second master when it moves one of our wheels), or a
drive's frame, handed to the client of its node with its receive time on the
loop's time base (:class:`link.receive.ReceiveTimes`). Which client a node
id means is the ``route`` the receiver is given: the pair's two wheels, or
every node heard for the bus monitor. Nothing here raises into the loop.

The frames of every cycle (each followed drive's Get_Encoder_Estimates, ``fast``)
take a short path: a table by frame id, the frame's fixed-layout decoder
(:meth:`~link.odrive.codec.Codec.value_decoder`) and
:meth:`~link.odrive.client.DriveClient.encoder_estimates`, with the same
counts (the bus load's once per drain), log record and feedback as the general path, and no :class:`Decoded`,
no dictionary and no DBC lookup per frame. Anything else about such a frame
(another length, RTR, an error or FD frame, a value the codec refuses) goes
the general way.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import can

from link.busload import BusTraffic
from link.canlog import CanLogger
from link.errors import DecodeError
from link.odrive.client import DriveClient
from link.odrive.codec import Codec
from link.odrive.messages import ValueDecoder
from link.odrive.protocol import MOTION_COMMANDS, Cmd, Decoded
from link.receive import EchoMemory, ReceiveTimes, drain_bus

#: Address frames kept for the tools that ask (64 drives' answers, and some).
ADDRESSES_KEPT = 128

Route = Callable[[int, bool], DriveClient | None]
"""``route(node_id, create) -> client``: the client of a node (``create``: a drive sent the frame)."""

#: Standard (11-bit) frame ids: the size of the fast path's table.
_STANDARD_IDS = 0x800


class FrameReceiver:
    """Drains ``bus`` and dispatches what it holds (see the module docstring).

    Parameters
    ----------
    bus, codec
        The bus to drain and the codec of the drives' profile.
    route
        The client of a node id, or ``None`` for a node not followed.
    times, echoes, traffic, logger
        Shared with the sending side: receive and log times, the frames sent
        (to recognise their echoes), the bus load counts, the frame log.
    fast
        The clients ``route`` always answers for their node, by node id
        (the pair's two drives): their encoder estimates take the short path
        (see the module docstring). Empty: every frame goes the general way.
    """

    def __init__(self, bus: can.BusABC, codec: Codec, route: Route, *, times: ReceiveTimes,
                 echoes: EchoMemory, traffic: BusTraffic, logger: CanLogger | None,
                 fast: dict[int, DriveClient] | None = None) -> None:
        self.bus = bus
        self.codec = codec
        self.route = route
        # Frame id -> (client, decoder) of the followed drives' encoder estimates (the short path).
        self._encoders: list[tuple[DriveClient, ValueDecoder] | None] = [None] * _STANDARD_IDS
        self._encoder_dlc = codec.dlc(Cmd.GET_ENCODER_ESTIMATES)
        self._fast_taken = 0  # short-path frames of this drain, not yet in the bus load
        for node_id, client in (fast or {}).items():
            self._encoders[codec.frame_id(node_id, Cmd.GET_ENCODER_ESTIMATES)] = (
                client, codec.value_decoder(node_id, Cmd.GET_ENCODER_ESTIMATES))
        self.times = times
        self.echoes = echoes
        self.traffic = traffic
        self.logger = logger
        self.frames_rx = 0
        self.frames_rejected = 0
        self.frames_unknown = 0
        self.frames_echo = 0
        #: ``recv`` raised (an error frame or datagram the interface could not unpack): skipped.
        self.rx_errors = 0
        #: Error frames received as such (``is_error_frame``): logged, skipped.
        self.error_frames = 0
        #: Address data frames heard (0.6 discovery answers), newest last, the last
        #: :data:`ADDRESSES_KEPT` only: for tools (``difftrack drives scan``), not the loop.
        self.addresses: deque[Decoded] = deque(maxlen=ADDRESSES_KEPT)

    def drain(self, now_s: float, max_frames: int) -> int:
        """Take up to ``max_frames`` frames without blocking; the number taken.

        A ``recv`` that raises is counted in ``rx_errors`` and uses one frame
        of the budget; only :data:`~link.receive.MAX_CONSECUTIVE_RX_ERRORS` in a row end the
        drain early.
        """
        try:
            taken, errors = drain_bus(self.bus, max_frames, self._receive, now_s, self.times.wall_s())
            self.rx_errors += errors
        finally:
            # The short path's frames, counted in the bus load once per drain (each at now_s, as one
            # by one: the same counts and span).
            fast = self._fast_taken
            if fast:
                self._fast_taken = 0
                self.traffic.received_classic(fast, self._encoder_dlc, now_s)
        return taken

    def _decode(self, msg: can.Message) -> tuple[Decoded | None, bool]:
        """The decoded frame (``None``: not one of the profile's), and whether it was refused."""
        try:
            return self.codec.decode(msg), False
        except Exception:  # noqa: BLE001 - a DecodeError or worse: a bad frame must never reach the loop
            return None, True

    def _receive(self, msg: can.Message, now_s: float, wall_s: float | None) -> None:
        if not msg.is_extended_id:
            fast = self._encoders[msg.arbitration_id & 0x7FF]
            if (fast is not None and len(msg.data) == self._encoder_dlc
                    and not (msg.is_remote_frame or msg.is_error_frame or msg.is_fd)):
                try:
                    pos, vel = fast[1](msg.data)
                except DecodeError:
                    pass  # refused: the general path counts it, logs it and says why
                else:  # what _received and feedback_time do, with the times in one call
                    self.frames_rx += 1
                    self._fast_taken += 1  # the bus load: counted at the end of the drain
                    t, log_t = self.times.stamp(msg.timestamp, now_s, wall_s)
                    if self.logger is not None:
                        self.logger.write(msg, log_t, is_rx=True)
                    if t is not None:
                        fast[0].encoder_estimates(t, pos, vel)
                    return
        decoded, rejected = self._decode(msg)
        from_host = decoded is not None and (decoded.is_request
                                             or decoded.cmd in self.codec.host_commands)
        if from_host and self.echoes.take_echo(msg):  # our own frame, looped back by the bus
            self.frames_echo += 1
            return
        age = self._received(msg, now_s, wall_s)
        if not self._unusable(msg, decoded, rejected) and decoded is not None:
            self._dispatch(decoded, from_host, msg, age, now_s, wall_s)

    def _received(self, msg: can.Message, now_s: float, wall_s: float | None) -> float:
        """Count and log a frame taken from the bus (not an echo); its age on the bus's clock (NaN: no
        clock or no stamp), once for the log and the feedback."""
        self.frames_rx += 1
        self.traffic.received(msg, now_s)
        ts = msg.timestamp
        age = self.times.age_s(wall_s, ts)
        if self.logger is not None:
            self.logger.write(msg, self.times.received_log_time(ts, age, now_s), is_rx=True)
        return age

    def _dispatch(self, decoded: Decoded, from_host: bool, msg: can.Message, age: float, now_s: float,
                  wall_s: float | None) -> None:
        """Hand a decoded frame to the client of its node, if that node is followed (an Address
        answer, which shares its id with the host's Address, is kept for the tools instead)."""
        if from_host and decoded.cmd is Cmd.ADDRESS:
            if not decoded.is_request:
                self.addresses.append(decoded)
            return
        client = self.route(decoded.node_id, not from_host)
        if client is None:
            return
        if from_host:
            # Another host's command or request: not feedback. A motion command to one of
            # our drives means a second master on the bus.
            if decoded.cmd in MOTION_COMMANDS:
                t = self.times.feedback_time(age, now_s, wall_s)
                client.foreign_command(now_s if t is None else t)
            return
        t = self.times.feedback_time(age, now_s, wall_s)
        if t is not None:  # the payload is compared for heartbeats only (a frame delivered twice)
            client.handle(decoded, t, bytes(msg.data) if decoded.cmd is Cmd.HEARTBEAT else b"")

    def _unusable(self, msg: can.Message, decoded: Decoded | None, rejected: bool) -> bool:
        """Count a frame that carries nothing to dispatch (error frame, refused, unknown id)."""
        if msg.is_error_frame:
            self.error_frames += 1
        elif rejected:
            self.frames_rejected += 1
        elif decoded is None:
            self.frames_unknown += 1
        else:
            return False
        return True
