"""The two wheels' CiA 402 drives on one python-can bus, through canopen, driven by the loop.

:class:`Cia402Pair` puts a :class:`LoopNetwork` (canopen's
:class:`canopen.Network` on the runtime's own bus object, never a second
bus) under the two :class:`~link.cia402.axis.Cia402Axis`. canopen's
``Network.connect`` would start a :class:`can.Notifier` thread that reads the
bus and calls back whenever a frame arrives; the loop needs the opposite,
every frame taken at a time it chooses, so the network is never connected:
:meth:`Cia402Pair.poll` drains the bus without blocking and hands each frame
to ``Network.notify`` (canopen's documented entry point for a custom
interface) with its receive time on the loop's time base, and
:class:`LoopNetwork` sends what canopen sends through the pair (counted,
logged, echo-tracked). No thread, no timer: one SYNC per cycle is sent by
:meth:`Cia402Pair.sync` when the loop calls it, so a lockstep run is
bit-for-bit repeatable.

Typical cycle (inputs first, outputs last)::

    pair.poll(now_s)        # TPDOs, heartbeats, EMCY, SDO answers
    pair.service(now_s)     # bring-up steps, SDO time-outs, restarts
    pair.sync(now_s)        # SYNC: the drives sample and answer with their TPDOs
    ...                     # control law
    pair.command(wheel_cmd, now_s)   # RPDO1 per drive: controlword + target velocity

Nothing here raises into the loop: a frame canopen cannot digest is counted
(``frames_rejected``) and dropped, a ``recv`` that raises is counted
(``rx_errors``), a send that fails is counted (``send_errors``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path

import can
import canopen
from canopen.network import PeriodicMessageTask

from firmware_model.feedback import DriveFeedback
from link.busload import BusTraffic
from link.canlog import CanLogger
from link.cia402 import profile as p
from link.cia402.axis import Cia402Axis, Cia402Fault
from link.cia402.config import Cia402Setup
from link.cia402.pdo import configured_maps, project_maps
from link.cia402.units import UnitError
from link.errors import LinkError
from link.receive import drain_bus

_ECHO_MEMORY = 128
#: Frames older than this (by their receive stamp) are logged but not used.
MAX_RX_AGE_S = 0.5


_NMT_STATES = frozenset(int(s) for s in p.NmtState)


def _heartbeat_ok(msg: can.Message) -> bool:
    """Not a heartbeat, or one of one byte holding an NMT state (the toggle bit aside)."""
    if msg.arbitration_id & 0x780 != p.HEARTBEAT_BASE:
        return True
    return len(msg.data) == 1 and (msg.data[0] & 0x7F) in _NMT_STATES


class LoopNetwork(canopen.Network):
    """canopen's network with every frame it sends handed to ``sink`` (no Notifier, no periodic task)."""

    def __init__(self, bus: can.BusABC, sink: Callable[[can.Message], None]) -> None:
        super().__init__(bus)
        self._sink = sink

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Hand one frame canopen built to the pair (never raises: the pair counts failures)."""
        self._sink(can.Message(arbitration_id=can_id, is_extended_id=can_id > 0x7FF, data=data,
                               is_remote_frame=remote))

    def send_periodic(self, can_id: int, data: bytes, period: float, remote: bool = False) -> PeriodicMessageTask:
        """Refused: the loop sends every frame itself (one SYNC per cycle), so nothing runs on a timer."""
        raise LinkError("the CiA 402 loop network sends nothing periodically (it is driven by the loop)")


class Cia402Pair:
    """The (left, right) CiA 402 drives on ``bus`` (see the module docstring).

    Parameters
    ----------
    bus
        Any python-can bus; the caller owns it.
    cfg
        The family's settings.
    logger
        Where every frame both ways is written (``can.log``), or ``None``.
    rx_clock
        The clock the bus stamps received frames with (wall time), for honest
        receive times; ``None``: frames stamped with the poll's ``now_s``.
    log_clock
        The clock log records are stamped with; ``None``: the loop's ``now_s``.
    bus_echoes
        The bus loops our own frames back (``udp``): recognise and drop them.
    max_frames_per_poll
        Frames one :meth:`poll` takes at most.

    Raises
    ------
    MappingError
        ``pdo_mapping = "configured"`` and the EDS lacks an object the loop needs.
    OSError, ValueError
        The EDS cannot be read.
    """

    def __init__(self, bus: can.BusABC, cfg: Cia402Setup, *, logger: CanLogger | None = None,
                 rx_clock: Callable[[], float] | None = None, log_clock: Callable[[], float] | None = None,
                 bus_echoes: bool = False, max_frames_per_poll: int = 256) -> None:
        self.bus = bus
        self.cfg = cfg
        self.logger = logger
        self.rx_clock = rx_clock
        self.log_clock = log_clock
        self.bus_echoes = bus_echoes
        self.max_frames_per_poll = max_frames_per_poll
        self.traffic = BusTraffic()
        self.network = LoopNetwork(bus, self._send_now)
        self._now_s = 0.0
        eds = cfg.eds
        if not Path(eds).is_file():
            raise OSError(f"no EDS at {eds!r} (cia402.eds_path)")
        axes = []
        for wheel, node_id in enumerate(cfg.node_ids):
            node = canopen.RemoteNode(node_id, canopen.import_od(eds, node_id))
            self.network.add_node(node)
            maps = project_maps(node) if cfg.cia402.pdo_mapping == "sdo" else configured_maps(node)
            axes.append(Cia402Axis(node, maps, cfg, wheel))
        self.left, self.right = axes
        self.axes: tuple[Cia402Axis, Cia402Axis] = (self.left, self.right)
        self._rpdo_owner = {a.maps.rpdo.cob_id: a for a in self.axes}
        self._sent: deque[tuple[int, bool, bytes]] = deque(maxlen=_ECHO_MEMORY)
        self.frames_tx = self.frames_rx = self.frames_rejected = self.frames_echo = 0
        self.frames_stale = self.error_frames = self.rx_errors = self.send_errors = self.frames_unknown = 0
        self.setpoints_invalid = self.syncs = self.foreign_syncs = self.foreign_nmt = 0

    # ------------------------------------------------------------------ rx
    def poll(self, now_s: float) -> int:
        """Drain up to ``max_frames_per_poll`` frames without blocking; the number taken from the bus."""
        taken, errors = drain_bus(self.bus, self.max_frames_per_poll, self._receive, now_s,
                                  self.rx_clock() if self.rx_clock is not None else None)
        self.rx_errors += errors
        return taken

    @staticmethod
    def _key(msg: can.Message) -> tuple[int, bool, bytes]:
        return (msg.arbitration_id, msg.is_remote_frame, b"" if msg.is_remote_frame else bytes(msg.data))

    def _rx_time(self, msg: can.Message, now_s: float, wall: float | None) -> float | None:
        """The frame's receive time on the loop's time base; ``None``: too old to use."""
        ts = msg.timestamp
        if wall is None or not isinstance(ts, (int, float)):
            return now_s
        age = wall - ts
        if not math.isfinite(age) or age > MAX_RX_AGE_S:
            return None
        return now_s - age if age > 0.0 else now_s

    def _receive(self, msg: can.Message, now_s: float, wall: float | None) -> None:
        if self.bus_echoes:
            key = self._key(msg)
            if key in self._sent:
                self._sent.remove(key)
                self.frames_echo += 1
                return
        self.frames_rx += 1
        self.traffic.received(msg, now_s)
        if self.logger is not None:
            self.logger.write(msg, now_s if self.log_clock is None else self.log_clock(), is_rx=True)
        if msg.is_error_frame:
            self.error_frames += 1
            return
        t = self._rx_time(msg, now_s, wall)
        if t is None:
            self.frames_stale += 1
            return
        if self._foreign(msg, t):
            return
        if msg.is_remote_frame:
            return  # an RTR (node guarding by another master): nothing for us
        self._now_s = t
        if msg.arbitration_id not in self.network.subscribers:
            self.frames_unknown += 1  # no node of ours listens to it (another node's PDO, LSS ...)
            return
        if not _heartbeat_ok(msg):
            self.frames_rejected += 1  # canopen would keep a state no NMT state has (and fail on it later)
            return
        try:
            self.network.notify(msg.arbitration_id, bytearray(msg.data), t)
        except Exception:  # noqa: BLE001 - a frame canopen cannot digest must never reach the loop
            self.frames_rejected += 1

    def _foreign(self, msg: can.Message, t_s: float) -> bool:
        """Another master's frame (not our echo): an RPDO to our drives, a SYNC, an NMT command."""
        cob = msg.arbitration_id
        axis = self._rpdo_owner.get(cob)
        if axis is not None:
            axis.view.foreign_command(t_s)
            return True
        if cob == p.SYNC_COB_ID:
            self.foreign_syncs += 1
            return True
        if cob == p.NMT_COB_ID:
            self.foreign_nmt += 1
            return True
        return False

    # ------------------------------------------------------------------ tx
    def _send_now(self, msg: can.Message) -> None:
        self._send(msg, self._now_s)

    def _send(self, msg: can.Message, now_s: float) -> bool:
        try:
            self.bus.send(msg, timeout=0.0)
        except (can.CanError, OSError):
            self.send_errors += 1
            return False
        self.frames_tx += 1
        self.traffic.sent(msg, now_s)
        if self.bus_echoes:
            self._sent.append(self._key(msg))
        if self.logger is not None:
            self.logger.write(msg, now_s if self.log_clock is None else self.log_clock(), is_rx=False)
        return True

    def service(self, now_s: float) -> None:
        """Bring-up, SDO time-outs and restarts of both drives (once per cycle, or per poll before the loop)."""
        self._now_s = now_s
        for axis in self.axes:
            axis.service(now_s)

    def sync(self, now_s: float) -> None:
        """One SYNC (no counter): the drives sample and send their synchronous TPDOs."""
        self._now_s = now_s
        self.network.sync.transmit()
        self.syncs += 1

    def command(self, wheel_cmd: tuple[float, float] | None, now_s: float) -> None:
        """RPDO1 to each drive brought up: this cycle's controlword and target velocity."""
        self._now_s = now_s
        for i, axis in enumerate(self.axes):
            if not axis.operational:
                continue
            try:
                target = axis.target_velocity(None if wheel_cmd is None else wheel_cmd[i])
            except UnitError:
                self.setpoints_invalid += 1
                target = 0
            axis.set_rpdo(axis.controlword(), target)
            axis.maps.rpdo.transmit()

    # ------------------------------------------------------------------ actions
    def arm(self, now_s: float) -> None:
        """Arming requested: both drives towards OPERATION ENABLED (confirmed by a later statusword)."""
        for axis in self.axes:
            axis.arm(now_s)

    def disarm(self) -> None:
        """Both drives to READY TO SWITCH ON (shutdown)."""
        for axis in self.axes:
            axis.disarm()

    def estop(self) -> None:
        """Quick stop on both drives."""
        for axis in self.axes:
            axis.estop()

    def clear_errors(self) -> None:
        """Fault reset on both drives."""
        for axis in self.axes:
            axis.clear_errors()

    # ------------------------------------------------------------------ views
    def snapshot(self) -> tuple[DriveFeedback, DriveFeedback]:
        """(left, right) newest feedback."""
        return (self.left.feedback(), self.right.feedback())

    def faults(self, now_s: float) -> tuple[Cia402Fault, Cia402Fault]:
        """(left, right) faults at ``now_s``."""
        return (self.left.fault(now_s), self.right.fault(now_s))

    @property
    def ready(self) -> bool:
        """Both drives brought up (NMT start sent) and a heartbeat since showing OPERATIONAL."""
        return all(a.operational and a.view.nmt_state == p.NmtState.OPERATIONAL and a.view.hb_time_s is not None
                   and a.bringup.done_s is not None and a.view.hb_time_s >= a.bringup.done_s for a in self.axes)

    def counters(self) -> dict[str, int]:
        """The run report's ``can`` section (the ODrive family's keys where they mean the same)."""
        axes: Sequence[Cia402Axis] = self.axes
        rejected = self.frames_rejected + sum(a.tpdo_rejected for a in axes)
        return {
            "frames_tx": self.frames_tx, "frames_rx": self.frames_rx, "frames_rejected": rejected,
            "frames_unknown": self.frames_unknown, "frames_echo": self.frames_echo,
            "send_errors": self.send_errors, "setpoints_invalid": self.setpoints_invalid,
            "rx_errors": self.rx_errors, "error_frames": self.error_frames, "frames_stale": self.frames_stale,
            "foreign_commands": sum(a.view.foreign_commands for a in axes),
            "duplicate_heartbeats": sum(a.view.duplicate_heartbeats for a in axes),
            "tpdos_out_of_order": sum(a.view.tpdos_out_of_order for a in axes),
        }

    def cia402_section(self) -> dict[str, object]:
        """The run report's ``cia402`` section: per drive bring-up, NMT and 402 state, EMCY and restarts."""
        def one(a: Cia402Axis) -> dict[str, object]:
            v = a.view
            return {"node_id": a.node_id, "bringup": a.bringup.describe(), "bringup_runs": a.bringup.runs,
                    "restarts": a.restarts, "nmt_state": None if v.nmt_state is None else p.nmt_state_name(v.nmt_state),
                    "state": None if v.state is None else v.state.value, "bootups": v.bootups,
                    "emcy_received": v.emcy_count, "sdo_failures": list(a.sdo_failures)}

        return {"syncs": self.syncs, "foreign_syncs": self.foreign_syncs, "foreign_nmt": self.foreign_nmt,
                "left": one(self.left), "right": one(self.right)}
