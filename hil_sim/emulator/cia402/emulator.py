"""Two emulated CiA 402 drives on one python-can bus, and the robot they move.

:class:`Cia402Emulator` puts the CiA 402 family on the family-neutral
:class:`~hil_sim.emulator.core.EmulatorCore` (the node's time in sub-step
ticks, the wheels and the robot moved in closed form between events, the
battery, the bus, lockstep :meth:`~EmulatorCore.advance` and wall-time
:meth:`~EmulatorCore.run_realtime`), as the ODrive family's
:class:`~hil_sim.emulator.odrive.node.EmulatorNode` does: the same wheel
physics and encoders (each drive's :class:`~hil_sim.emulator.cia402.wheel.Wheel402`),
the same robot, the same random streams for the same seed. What each drive
says and does is its :class:`~hil_sim.emulator.cia402.node.Cia402Node`; the
injected faults are :mod:`hil_sim.emulator.cia402.fault_schedule`'s.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator.cia402.fault_schedule import schedule
from hil_sim.emulator.cia402.node import Cia402Node, Frame
from hil_sim.emulator.cia402.wheel import Wheel402
from hil_sim.emulator.core import EmulatorCore, FrameHook, FrameStats
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig, in_window
from hil_sim.emulator.robot import RobotBody
from link.cia402 import profile as p
from link.cia402.config import Cia402Setup

__all__ = ["Cia402Emulator", "Cia402Stats"]

_TWO_PI = 2.0 * math.pi
#: COB-ID bases a node of ours sends on (a bus that loops frames back returns them: ignored).
_TX_BASES = (p.EMCY_BASE, p.TPDO1_BASE, p.TPDO2_BASE, 0x380, 0x480, p.SDO_TX_BASE)


@dataclass(slots=True)
class Cia402Stats(FrameStats):
    """The bus counters of :class:`~hil_sim.emulator.core.FrameStats`, and the injected faults.

    Attributes
    ----------
    faults_injected
        Emulator faults applied, by the ODrive family's names where they mean
        the same (``errors_raised``, ``silent_idles``, ``voltage_sag_frames``:
        DC link voltage reads answered during a sag), and CANopen's own
        (``nmt_stops``, ``node_reboots``, ``bus_offs``); the nodes count
        ``heartbeats_suppressed`` and ``frozen_encoder_frames``.
    """

    faults_injected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("errors_raised", "silent_idles", "voltage_sag_frames", "nmt_stops", "node_reboots", "bus_offs"), 0))


class Cia402Emulator(EmulatorCore[Wheel402, Cia402Stats]):
    """Two emulated CiA 402 drives (left, right) and the robot (see the module docstring).

    Parameters
    ----------
    bus
        Any python-can bus (possibly a :class:`hil_sim.faults.FaultyBus`); the caller owns it.
    emulator_cfg
        The physics, cyclic times, true geometry, battery.
    cfg
        The drives' settings: node ids, units, gear ratio, directions, the EDS.
    robot_cfg
        The nominal geometry.
    seed
        Seeds the encoder noise of each wheel and the slip (as the ODrive emulation does).
    fault_cfg
        ``[faults]``: its drive faults and its ``cia402_*`` faults (its bus faults are a
        FaultyBus's); ``None``: none.
    initial_pose
        True (x_m, y_m, theta_rad) at time 0.
    frame_hook
        Every frame sent and handled (own echoes excluded).
    timestamp_offset_s
        Added to the simulated time in the frames' ``Message.timestamp``.
    """

    def __init__(self, bus: can.BusABC, emulator_cfg: EmulatorConfig, cfg: Cia402Setup, robot_cfg: RobotConfig,
                 seed: int, *, fault_cfg: FaultConfig | None = None,
                 initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0), frame_hook: FrameHook | None = None,
                 timestamp_offset_s: float = 0.0) -> None:
        h = emulator_cfg.substep_s
        wheels = (Wheel402(emulator_cfg, random.Random(f"{seed}:encoder:left")),
                  Wheel402(emulator_cfg, random.Random(f"{seed}:encoder:right")))
        d = cfg.drives
        super().__init__(
            bus, emulator_cfg, wheels, RobotBody(robot_cfg, emulator_cfg, random.Random(f"{seed}:slip"), initial_pose),
            to_wheel=(_TWO_PI * d.direction_left / d.gear_ratio, _TWO_PI * d.direction_right / d.gear_ratio),
            faults=fault_cfg if fault_cfg is not None else FaultConfig(), stats=Cia402Stats(),
            frame_hook=frame_hook, timestamp_offset_s=timestamp_offset_s)
        self.drives_cfg = cfg
        self.node_ids = cfg.node_ids
        reboot_ticks = max(1, math.ceil(emulator_cfg.reboot_duration_s / h - 1e-9))
        self.nodes = tuple(Cia402Node(nid, wheels[i], cfg.units(i), cfg.eds, substep_s=h, reboot_ticks=reboot_ticks,
                                      bus_voltage_v=self._dc_link_v) for i, nid in enumerate(cfg.node_ids))
        self._own_tx = {base + nid for nid in cfg.node_ids for base in _TX_BASES}
        self._bus_off = [False, False]
        self._soon: deque[Callable[[Cia402Emulator], None]] = deque()
        self._sample_hook: Callable[[float], None] | None = None
        self._sample_ticks = 0
        self._next_sample = 0
        self._fault_events = schedule(self)
        self._update_due()

    # ------------------------------------------------------------------ public state
    def summary(self) -> dict[str, object]:
        """Plain-data counters for the run report (the ODrive emulation's keys where they mean the same)."""
        s, nodes = self.stats, self.nodes
        injected = {**s.faults_injected, **{k: sum(n.counts[k] for n in nodes)
                                            for k in ("heartbeats_suppressed", "frozen_encoder_frames")}}
        return {
            "frames_rx": s.frames_rx, "frames_tx": s.frames_tx,
            "frames_rejected": s.frames_rejected + sum(n.counts["frames_rejected"] for n in nodes),
            "frames_ignored": s.frames_ignored, "tx_errors": s.tx_errors, "rx_errors": s.rx_errors,
            "watchdog_trips": [n.counts["deadline_trips"] for n in nodes],
            "reboots": [n.counts["reboots"] for n in nodes], "faults_injected": injected,
            "sdo": {"requests": [n.sdo.requests for n in nodes], "aborts_sent": [n.sdo.aborts_sent for n in nodes]},
            "cia402": [{"node_id": n.node_id, "nmt": p.nmt_state_name(n.nmt), "state": n.drive.state.value,
                        "error_code": n.drive.error_code, **n.counts} for n in nodes],
        }

    def _dc_link_v(self) -> float:
        """0x6079 as a drive reads it: the battery at the drives (its sag counted)."""
        f = self.faults
        if in_window(self.time_s, f.voltage_sag_start_s, f.voltage_sag_duration_s):
            self.count("voltage_sag_frames")
        return self.battery_voltage_v

    def sample_every(self, period_s: float, hook: Callable[[float], None]) -> None:
        """Call ``hook(t_s)`` every ``period_s`` from now, whatever the bus carries (the bench's truth).

        A CiA 402 drive sends its position and velocity only when the master's SYNC asks; a bench that
        records where the robot really is cannot wait for those (a fault may silence them).
        """
        self._sample_hook = hook
        self._sample_ticks = max(1, round(period_s / self._h))
        self._next_sample = self._tick
        self._update_due()

    # ------------------------------------------------------------------ faults on request
    def call_soon(self, action: Callable[[Cia402Emulator], None]) -> None:
        """Run ``action(self)`` on the emulator's own thread at its next event (safe from any thread):
        how a test or a tool injects a fault into a running emulator (:meth:`raise_fault`, :meth:`reboot`...)."""
        self._soon.append(action)

    def raise_fault(self, wheel: int, code: int, *, persistent: bool = False) -> None:
        """Fault drive ``wheel`` now with error code ``code`` (EMCY sent)."""
        self.count("errors_raised")
        self.send_frames(wheel, self.nodes[wheel].raise_fault(code, persistent=persistent))

    def reboot(self, wheel: int) -> None:
        """Reboot drive ``wheel`` now."""
        self.count("node_reboots")
        self.nodes[wheel].reboot(self._tick)
        self._update_due()

    def count(self, key: str) -> None:
        """One more injected fault of kind ``key``."""
        injected = self.stats.faults_injected
        injected[key] = injected.get(key, 0) + 1

    def set_bus_off(self, wheel: int, off: bool) -> None:
        """Drive ``wheel``'s own CAN controller bus-off (it neither sends nor receives) or back on the bus."""
        self._bus_off[wheel] = off

    @property
    def tick(self) -> int:
        """The node's time in sub-step ticks."""
        return self._tick

    def tick_of(self, t_s: float) -> int:
        """``t_s`` on the tick grid."""
        return self._tick_of(t_s)

    # ------------------------------------------------------------------ the core's protocol part
    def _protocol_events(self, tick: int) -> None:
        while self._soon:
            self._soon.popleft()(self)
        for i, node in enumerate(self.nodes):
            self.send_frames(i, node.events(tick))
        if self._sample_hook is not None and tick >= self._next_sample:
            self._next_sample = tick + self._sample_ticks
            self._sample_hook(self.time_s)
        self._update_due()

    def _update_due(self) -> None:
        """The earliest tick a node has something due (heartbeat, deadline, boot), or the bench its sample:
        the core's next event."""
        due = [t for t in (n.next_event_tick() for n in self.nodes) if t is not None]
        if self._sample_hook is not None:
            due.append(self._next_sample)
        self._frames_due = min(due) if due else 2**62

    def send_frames(self, wheel: int, frames: list[Frame]) -> None:
        """Send what drive ``wheel`` answered (nothing while its controller is bus-off)."""
        if self._bus_off[wheel]:
            return
        for cob, data, remote in frames:
            self._send(can.Message(arbitration_id=cob, is_extended_id=False, is_remote_frame=remote,
                                   data=None if remote else data, dlc=0 if remote else len(data)))

    def _handle(self, msg: can.Message) -> None:
        if not self.reports_received(msg):
            self.stats.frames_ignored += 1  # not for a drive: our own echoes, heartbeats, extended ids
            return
        self.stats.frames_rx += 1
        self._hook_rx(msg)
        cob = msg.arbitration_id
        data = b"" if msg.is_remote_frame else bytes(msg.data)
        for i, node in enumerate(self.nodes):
            if not self._bus_off[i]:
                self.send_frames(i, node.handle(cob, data, msg.is_remote_frame, self._tick))
        self._update_due()

    def reports_received(self, msg: can.Message) -> bool:
        """Whether a received frame is handed to the drives (and the frame hook): not an error frame, an
        extended id, another node's heartbeat, nor one of our own frames looped back."""
        cob = msg.arbitration_id
        heartbeat = (cob & 0x780) == p.HEARTBEAT_BASE and not msg.is_remote_frame
        return not (msg.is_error_frame or msg.is_extended_id or cob in self._own_tx or heartbeat)
