"""Fault injection on the wire: a python-can bus that loses, delays, duplicates,
reorders and corrupts frames, goes bus-off, mixes in garbage and error frames,
and carries a second master's setpoints or a second drive's frames.

:class:`FaultyBus` wraps any ``can.BusABC`` and is one itself (python-can's
pattern: it implements ``send`` and ``_recv_internal``), so the code above it
cannot tell it from a plain bus. Time comes from a clock callable passed in
(the simulated clock in lockstep, ``time.monotonic`` in wall time); every
random choice comes from generators seeded with the run seed, one per
direction and kind of fault, each drawn once per frame whether or not an
earlier stage already took the frame, so turning one fault on leaves the
others' draws unchanged.

Held frames (delayed, reordered) and garbage are released whenever the bus
is used (``send``, ``recv``) or :meth:`FaultyBus.poll` is called: in
lockstep, a frame due between two calls is released at the next call.
"""

from __future__ import annotations

import heapq
import itertools
import random
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import NamedTuple

import can

from hil_sim.emulator.fault_config import FaultConfig, in_window
from link.odrive import get_codec

#: Heartbeat and Get_Encoder_Estimates command ids: what a second drive on the same ids sends.
_GHOSTED_CMDS = frozenset({0x01, 0x09})


def _foreign_set_input_vel(node_id: int, vel_turns_per_s: float) -> can.Message:
    """Set_Input_Vel from a second master (the same frame in both profiles).

    The codec is fetched at the first such frame, not at import: compiling its
    DBC takes about a second, which a process that never sends one (a run
    refused at its configuration, a plant without a bus) need not pay.
    """
    return get_codec("odrive-0.6").set_input_vel(node_id, vel_turns_per_s)


@dataclass(frozen=True, slots=True)
class WireFamily:
    """What the faults that imitate another node need of the drive family on the bus.

    Attributes
    ----------
    name
        The family (``[drives] protocol``).
    foreign_setpoint
        The frame a second master sends to command node ``node`` at ``turns_per_s`` (motor turns/s).
    ghosted
        Whether a frame a drive sent is one a second drive on its id would send too (heartbeat, encoder).
    node_of
        The node id an 11-bit identifier is addressed to (what ``garbage_exclude_nodes`` lists).
    """

    name: str
    foreign_setpoint: Callable[[int, float], can.Message]
    ghosted: Callable[[can.Message], bool]
    node_of: Callable[[int], int]


#: The ODrive family: Set_Input_Vel from a second master, a second drive's heartbeat and encoder
#: estimates, the node id in the identifier's top six bits (``id >> 5``).
ODRIVE_WIRE = WireFamily(
    "odrive", _foreign_set_input_vel,
    lambda m: (m.arbitration_id & 0x1F) in _GHOSTED_CMDS, lambda arb: arb >> 5)


@dataclass(slots=True)
class FaultCounts:
    """What one direction of a :class:`FaultyBus` did to its frames."""

    passed: int = 0
    dropped: int = 0
    dropped_burst: int = 0
    dropped_window: int = 0
    delayed: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0
    garbage: int = 0
    bus_off_refused: int = 0
    bus_off_lost: int = 0
    release_errors: int = 0
    error_frames: int = 0
    error_frames_lost: int = 0
    foreign_setpoints: int = 0
    ghost_frames: int = 0


def copy_message(msg: can.Message, data: bytes | bytearray | None = None) -> can.Message:
    """A new :class:`can.Message` equal to ``msg`` (with ``data`` replaced when given)."""
    return can.Message(
        timestamp=msg.timestamp, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame, channel=msg.channel,
        dlc=msg.dlc, data=bytearray(msg.data if data is None else data), is_fd=msg.is_fd, is_rx=msg.is_rx,
        bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator)


class _Direction:
    """State of one direction (tx or rx): random streams, held frames, counters."""

    __slots__ = ("name", "counts", "burst_left", "held", "held_at", "heap", "ready", "next_garbage_s",
                 "r_drop", "r_burst", "r_delay", "r_dup", "r_reorder", "r_corrupt", "r_garbage", "r_error",
                 "next_error_s", "pending_errors", "last_was_error")

    def __init__(self, name: str, seed: int, now_s: float, garbage_rate: float) -> None:
        self.name = name
        self.counts = FaultCounts()
        self.burst_left = 0
        self.held: can.Message | None = None
        self.held_at = 0.0
        self.heap: list[tuple[float, int, can.Message]] = []
        self.ready: deque[can.Message] = deque()
        # str seeds are hashed with SHA-512 by random.seed: stable across runs and platforms.
        self.r_drop = random.Random(f"{seed}:{name}:drop")
        self.r_burst = random.Random(f"{seed}:{name}:burst")
        self.r_delay = random.Random(f"{seed}:{name}:delay")
        self.r_dup = random.Random(f"{seed}:{name}:duplicate")
        self.r_reorder = random.Random(f"{seed}:{name}:reorder")
        self.r_corrupt = random.Random(f"{seed}:{name}:corrupt")
        self.r_garbage = random.Random(f"{seed}:{name}:garbage")
        self.next_garbage_s = now_s + self.r_garbage.expovariate(garbage_rate) if garbage_rate > 0 else None
        self.r_error = random.Random(f"{seed}:{name}:error_frames")
        self.next_error_s: float | None = None
        self.pending_errors = 0
        self.last_was_error = False


class _Draws(NamedTuple):
    """One frame's draws, one per enabled fault (1.0 / 0 when the fault is off)."""

    drop: float
    burst: float
    corrupt: float
    bit: int
    dup: float
    delay: float
    delay_s: float
    reorder: float


#: Error frames that can wait to be received (a socket's buffer of about 256 frames).
MAX_PENDING_ERRORS = 256


class FaultyBus(can.BusABC):
    """A python-can bus wrapping another one and injecting the faults of a :class:`FaultConfig`.

    Parameters
    ----------
    bus
        The bus to wrap; it is shut down with this one.
    cfg
        The faults (``drop_*``, ``delay_*``, ``duplicate_rate``,
        ``reorder_*``, ``corrupt_rate``, ``bus_off_*``, ``garbage_*`` and
        ``bus_directions``); the emulator faults in it are ignored here.
    clock
        Returns the current time in seconds on the run's time base; fault
        windows are on that base.
    seed
        Seeds every random stream.
    wire
        The drive family's frames, for the faults that imitate another node
        (a second master, a second drive, garbage off the drives' ids).

    Notes
    -----
    Bus-off applies to both directions whatever ``bus_directions`` says:
    ``send`` raises :class:`can.CanOperationError`, ``recv`` returns nothing,
    frames arriving meanwhile and held frames falling due are lost (counted).
    Timestamps are left as they are (a delayed frame keeps its own).
    """

    def __init__(self, bus: can.BusABC, cfg: FaultConfig, clock: Callable[[], float], seed: int, *,
                 wire: WireFamily = ODRIVE_WIRE) -> None:
        self._inner = bus
        self._wire = wire
        self._cfg = cfg
        self._clock = clock
        self._seq = itertools.count()
        now = clock()
        self._tx = _Direction("tx", seed, now, cfg.garbage_frames_per_s)
        self._rx = _Direction("rx", seed, now, cfg.garbage_frames_per_s)
        self._tx_on = cfg.bus_directions in ("both", "tx")
        self._rx_on = cfg.bus_directions in ("both", "rx")
        self._excluded = frozenset(cfg.garbage_exclude_nodes)
        if cfg.error_frames_per_s > 0 and self._rx_on:
            self._rx.next_error_s = now + self._rx.r_error.expovariate(cfg.error_frames_per_s)
        self._next_foreign_s = cfg.foreign_setpoints_start_s
        self.channel_info = f"FaultyBus({bus.channel_info})"
        super().__init__(channel="faulty")

    # ------------------------------------------------------------------ public

    @property
    def inner(self) -> can.BusABC:
        """The wrapped bus."""
        return self._inner

    @property
    def counts_tx(self) -> FaultCounts:
        """Counters of the frames sent through this bus."""
        return self._tx.counts

    @property
    def counts_rx(self) -> FaultCounts:
        """Counters of the frames received through this bus."""
        return self._rx.counts

    def counts(self) -> dict[str, int]:
        """Every counter, flattened: ``{"tx_dropped": n, "rx_delayed": m, ...}``."""
        out: dict[str, int] = {}
        for d in (self._tx, self._rx):
            for k, n in asdict(d.counts).items():
                out[f"{d.name}_{k}"] = n
        return out

    def bus_off(self, now_s: float | None = None) -> bool:
        """True while the injected bus-off window is open."""
        t = self._clock() if now_s is None else now_s
        return in_window(t, self._cfg.bus_off_start_s, self._cfg.bus_off_duration_s)

    def poll(self) -> None:
        """Release the held frames now due and the garbage now due (also done by send/recv)."""
        self._poll(self._clock())

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` through the faults of the tx direction.

        Raises
        ------
        can.CanOperationError
            During an injected bus-off, or when the wrapped bus raises it.
        """
        now = self._clock()
        self._poll(now)
        if self.bus_off(now):
            self._tx.counts.bus_off_refused += 1
            raise can.CanOperationError("bus-off (injected fault)")
        if not self._tx_on:
            self._tx.counts.passed += 1
            self._inner.send(msg, timeout)
            return
        for m in self._process(self._tx, msg, now):
            self._inner.send(m, timeout)

    def shutdown(self) -> None:
        """Shut down this bus and the wrapped one."""
        if not self._is_shutdown:
            self._inner.shutdown()
        super().shutdown()

    # ------------------------------------------------------------------ receive

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        now = self._clock()
        self._poll(now)
        rx = self._rx
        if self.bus_off(now):
            self._lose_arrivals(timeout)
            return None, False
        if rx.pending_errors and not rx.last_was_error:
            self._error_frame()  # interleaved: at most one error frame before each frame
        rx.last_was_error = False
        msg, filtered = self._recv_frames(timeout, now)
        if msg is None and rx.pending_errors:
            self._error_frame()
        return msg, filtered

    def _error_frame(self) -> None:
        """Receive one pending error frame: raise as python-can's udp_multicast does."""
        rx = self._rx
        rx.pending_errors -= 1
        rx.last_was_error = True
        rx.counts.error_frames += 1
        raise can.CanOperationError("could not unpack received message (injected error frame)")

    def _recv_frames(self, timeout: float | None, now: float) -> tuple[can.Message | None, bool]:
        rx = self._rx
        if rx.ready:
            return rx.ready.popleft(), False
        if rx.heap and rx.heap[0][0] <= now:
            return heapq.heappop(rx.heap)[2], False
        wait = timeout
        while True:
            if rx.heap:
                until_due = max(0.0, rx.heap[0][0] - now)
                wait = until_due if wait is None else min(wait, until_due)
            msg = self._inner.recv(wait)
            if msg is None:
                now = self._clock()
                if rx.heap and rx.heap[0][0] <= now:
                    return heapq.heappop(rx.heap)[2], False
                return None, False
            if not self._rx_on:
                rx.counts.passed += 1
                return msg, False
            out = self._process(rx, msg, now)
            if out:
                rx.ready.extend(out[1:])
                return out[0], False
            wait = 0.0  # the frame was taken: look for the next one without blocking

    def _lose_arrivals(self, timeout: float | None) -> None:
        """During bus-off, what arrives is lost; block at most a little to avoid a busy loop."""
        wait = 0.0 if not timeout else min(timeout, 0.01)
        msg = self._inner.recv(wait)
        while msg is not None:
            self._rx.counts.bus_off_lost += 1
            msg = self._inner.recv(0.0)

    # ------------------------------------------------------------------ the faults

    def _process(self, d: _Direction, msg: can.Message, now: float) -> list[can.Message]:
        """Apply the faults to one frame; return what passes now (in order)."""
        cfg = self._cfg
        u = self._draw(d)
        c = d.counts
        if self._dropped(d, u, now):
            return []
        msg = self._corrupted(d, u, msg)
        frames = [msg]
        if u.dup < cfg.duplicate_rate:
            frames.append(copy_message(msg))
            c.duplicated += 1
        if u.delay < cfg.delay_rate:
            # The upper end is included, never zero: uniform(0, max) may return 0.0.
            due = now + (u.delay_s if u.delay_s > 0.0 else cfg.delay_max_s)
            for m in frames:
                heapq.heappush(d.heap, (due, next(self._seq), m))
            c.delayed += 1
            return []
        if u.reorder < cfg.reorder_rate and d.held is None:
            d.held = frames[0]
            d.held_at = now
            c.reordered += 1
            return frames[1:]
        c.passed += 1
        if d.held is not None:
            frames.append(d.held)
            d.held = None
        if d is self._rx and self._ghost_active(now):
            self._ghost(d, frames, now)
        return frames

    def _draw(self, d: _Direction) -> _Draws:
        """One draw per enabled fault for every frame, so the streams stay aligned with the traffic."""
        cfg = self._cfg
        # Arguments are evaluated left to right: the draws' order is the streams' order.
        return _Draws(
            drop=d.r_drop.random() if cfg.drop_rate else 1.0,
            burst=d.r_burst.random() if cfg.drop_burst_rate else 1.0,
            corrupt=d.r_corrupt.random() if cfg.corrupt_rate else 1.0,
            bit=d.r_corrupt.randrange(64) if cfg.corrupt_rate else 0,
            dup=d.r_dup.random() if cfg.duplicate_rate else 1.0,
            delay=d.r_delay.random() if cfg.delay_rate else 1.0,
            delay_s=d.r_delay.uniform(0.0, cfg.delay_max_s) if cfg.delay_rate else 0.0,
            reorder=d.r_reorder.random() if cfg.reorder_rate else 1.0)

    def _dropped(self, d: _Direction, u: _Draws, now: float) -> bool:
        """The frame is lost: in the drop window, in (or starting) a burst, or at the drop rate (counted)."""
        cfg = self._cfg
        c = d.counts
        if in_window(now, cfg.drop_window_start_s, cfg.drop_window_duration_s):
            c.dropped_window += 1
            return True
        if d.burst_left > 0:
            d.burst_left -= 1
            c.dropped_burst += 1
            return True
        if u.burst < cfg.drop_burst_rate:
            d.burst_left = cfg.drop_burst_frames - 1
            c.dropped_burst += 1
            return True
        if u.drop < cfg.drop_rate:
            c.dropped += 1
            return True
        return False

    def _corrupted(self, d: _Direction, u: _Draws, msg: can.Message) -> can.Message:
        """The frame with one bit flipped at the corruption rate (a data frame with data), else as it is."""
        if not (u.corrupt < self._cfg.corrupt_rate and msg.dlc > 0 and not msg.is_remote_frame):
            return msg
        data = bytearray(msg.data)
        n_bits = 8 * len(data)
        if not n_bits:
            return msg
        b = u.bit % n_bits
        data[b // 8] ^= 1 << (b % 8)
        d.counts.corrupted += 1
        return copy_message(msg, data)

    def _ghost(self, d: _Direction, frames: list[can.Message], now: float) -> None:
        """A second drive on the same ids: a copy of each of its frames, received ``ghost_drive_delay_s`` later."""
        delay_s = self._cfg.ghost_drive_delay_s
        for m in frames:
            if not (m.is_extended_id or m.is_remote_frame) and self._wire.ghosted(m):
                # A second drive sends its own frame, at its own time (a delayed copy of a
                # frame keeps its send time; the ghost's is stamped when the ghost sends it).
                ghost = copy_message(m)
                ghost.timestamp = m.timestamp + delay_s  # on the frame's own time base
                heapq.heappush(d.heap, (now + delay_s, next(self._seq), ghost))
                d.counts.ghost_frames += 1

    def _ghost_active(self, now: float) -> bool:
        return in_window(now, self._cfg.ghost_drive_start_s, self._cfg.ghost_drive_duration_s)

    def _poll(self, now: float) -> None:
        off = self.bus_off(now)
        self._poll_error_frames(now, off)
        self._poll_foreign_setpoints(now, off)
        for d in (self._tx, self._rx):
            if d.held is not None and now - d.held_at >= self._cfg.reorder_hold_s:
                self._release(d, d.held, off)
                d.held = None
            if d is self._tx:
                while d.heap and d.heap[0][0] <= now:
                    self._release(d, heapq.heappop(d.heap)[2], off)
            elif off:
                while d.heap and d.heap[0][0] <= now:
                    heapq.heappop(d.heap)
                    d.counts.bus_off_lost += 1
            if d.next_garbage_s is not None and ((d is self._tx and self._tx_on) or (d is self._rx and self._rx_on)):
                while d.next_garbage_s <= now:
                    if not off:
                        d.counts.garbage += 1
                        self._release(d, self._garbage(d, d.next_garbage_s), off)
                    d.next_garbage_s += d.r_garbage.expovariate(self._cfg.garbage_frames_per_s)

    def _poll_error_frames(self, now: float, off: bool) -> None:
        """Error frames now due wait to be received (lost during bus-off or when too many wait)."""
        rx = self._rx
        rate = self._cfg.error_frames_per_s
        while rx.next_error_s is not None and rx.next_error_s <= now:
            if off or rx.pending_errors >= MAX_PENDING_ERRORS:
                rx.counts.error_frames_lost += 1
            else:
                rx.pending_errors += 1
            rx.next_error_s += rx.r_error.expovariate(rate)

    def _poll_foreign_setpoints(self, now: float, off: bool) -> None:
        """The second master's Set_Input_Vel now due: to the drives (sent) and to us (received)."""
        cfg = self._cfg
        while (self._next_foreign_s is not None and self._next_foreign_s <= now
               and in_window(self._next_foreign_s, cfg.foreign_setpoints_start_s, cfg.foreign_setpoints_duration_s)):
            t = self._next_foreign_s
            self._next_foreign_s = t + 1.0 / cfg.foreign_setpoints_per_s
            if off:
                continue
            for node in cfg.foreign_setpoint_nodes:
                msg = self._wire.foreign_setpoint(node, cfg.foreign_setpoint_turns_per_s)
                msg.timestamp = t
                self._rx.counts.foreign_setpoints += 1
                self._rx.ready.append(copy_message(msg))
                try:
                    self._inner.send(msg)
                except can.CanError:
                    self._tx.counts.release_errors += 1

    def _release(self, d: _Direction, msg: can.Message, off: bool) -> None:
        """Pass a held or generated frame on: tx to the wrapped bus, rx to the ready queue."""
        if off:
            d.counts.bus_off_lost += 1
            return
        if d is self._rx:
            d.ready.append(msg)
            return
        try:
            self._inner.send(msg)
        except can.CanError:
            d.counts.release_errors += 1

    def _garbage(self, d: _Direction, t_s: float) -> can.Message:
        """A random standard frame: random id (off the excluded nodes), length and payload."""
        r = d.r_garbage
        node_of = self._wire.node_of
        while True:
            arb = r.randrange(0x800)
            if node_of(arb) not in self._excluded:
                break
        dlc = r.randrange(9)
        if r.random() < 0.1:
            return can.Message(timestamp=t_s, arbitration_id=arb, is_extended_id=False,
                               is_remote_frame=True, dlc=dlc)
        return can.Message(timestamp=t_s, arbitration_id=arb, is_extended_id=False,
                           data=bytes(r.randrange(256) for _ in range(dlc)))
