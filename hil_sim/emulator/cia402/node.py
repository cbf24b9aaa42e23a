"""One emulated CiA 402 drive on the bus: NMT, heartbeat, EMCY, SDO, PDOs, its 402 state machine.

:class:`Cia402Node` answers frames (:meth:`Cia402Node.handle`) and does what
is due at a tick (:meth:`Cia402Node.events`): it returns the frames to send
and never touches a bus or a clock itself (the emulator,
:mod:`hil_sim.emulator.cia402.emulator`, owns both). What it does:

- NMT (CiA 301 7.3.2): boot-up message at power-on and after a reboot, then
  PRE-OPERATIONAL; start, stop, enter pre-operational, reset node (a reboot),
  reset communication (the 0x1000..0x1FFF objects back to their stored
  values). SDO in PRE-OPERATIONAL and OPERATIONAL, PDOs in OPERATIONAL only.
  Leaving OPERATIONAL while enabled is a communication abort: the reaction
  of 0x6007 (1, the default: fault 0x8100; 2: disable voltage; 3: quick stop).
- Heartbeat producer at 0x1017 (0: none); node guarding answered (an RTR on
  0x700 + id gets the state with the toggle bit).
- SYNC: every valid synchronous TPDO (transmission type 0..240, every n-th
  SYNC) sampled and sent.
- RPDO: decoded into the mapped objects and applied (controlword, target
  velocity); one shorter than its mapping is dropped with EMCY 0x8210; its
  event timer (0x1400 sub 5) is deadline monitoring: no RPDO within it while
  enabled faults the drive (EMCY 0x8250).
- EMCY on every fault (the error code, the error register), and the error
  reset EMCY (code 0) once a fault reset cleared it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

from canopen.sdo.constants import ABORT_INVALID_VALUE, ABORT_STORE_APPLICATION

from hil_sim.emulator.cia402.drive402 import Drive402
from hil_sim.emulator.cia402.objects import ObjectStore, Value
from hil_sim.emulator.cia402.pdos import RPDO_COMM, TPDO_COMM, Pdo, check_pdo_write, pdos, rpdo_values, tpdo_payload
from hil_sim.emulator.cia402.sdo_server import SdoServer
from hil_sim.emulator.cia402.wheel import Wheel402
from link.cia402 import profile as p
from link.cia402.profile import NmtCommand, NmtState, State402
from link.cia402.units import DriveUnits

#: A frame to send: (COB-ID, payload, remote).
Frame = tuple[int, bytes, bool]
EMCY_STRUCT = struct.Struct("<HB5s")


class Cia402Node:
    """One emulated drive (see the module docstring).

    Parameters
    ----------
    node_id
        Its CANopen node id.
    wheel, units
        The wheel it drives and the drive's units.
    eds_path
        The EDS its object dictionary is built from.
    substep_s
        The emulator's tick (heartbeat and deadline times are rounded to it).
    reboot_ticks
        How long a reboot keeps it off the bus.
    bus_voltage_v
        The DC link voltage now (0x6079).
    """

    def __init__(self, node_id: int, wheel: Wheel402, units: DriveUnits, eds_path: str, *, substep_s: float,
                 reboot_ticks: int, bus_voltage_v: Callable[[], float]) -> None:
        self.node_id = node_id
        self.wheel = wheel
        self.units = units
        self.store = ObjectStore(eds_path, node_id)
        self.sdo = SdoServer(self.store)
        self.drive = Drive402(wheel, units)
        self._h = substep_s
        self._reboot_ticks = reboot_ticks
        self._bus_voltage_v = bus_voltage_v
        self.nmt = NmtState.BOOTUP
        self.hb_next: int | None = None
        self.deadline: int | None = None
        self.offline_until: int | None = None
        self.powered = False
        self.heartbeat_muted = False
        self.frozen: tuple[float, float] | None = None
        self._guard_toggle = 0
        self._sync_counts: dict[int, int] = {}
        self._emcy_active = False
        self._tick = 0
        self._last_rpdo: int | None = None
        self.counts = {"frames_handled": 0, "frames_rejected": 0, "tpdos": 0, "rpdos": 0, "syncs": 0, "emcy": 0,
                       "deadline_trips": 0, "reboots": 0, "nmt_commands": 0, "heartbeats_suppressed": 0,
                       "frozen_encoder_frames": 0}
        self._install()

    def _install(self) -> None:
        s, d = self.store, self.drive
        s.live.update({(p.STATUSWORD, 0): d.statusword, (p.ERROR_CODE, 0): lambda: d.error_code,
                       (p.MODES_DISPLAY, 0): lambda: d.mode, (p.POSITION_ACTUAL, 0): self._position,
                       (p.VELOCITY_ACTUAL, 0): self._velocity, (p.DC_LINK_VOLTAGE, 0): self._millivolts,
                       (p.ERROR_REGISTER, 0): self._error_register})
        s.validate = self._validate
        s.on_write = self._written
        s.set(p.POSITION_ENCODER_RESOLUTION, 1, self.units.counts_per_rev)  # the encoder it has
        s.set(p.POSITION_ENCODER_RESOLUTION, 2, 1)
        s.snapshot()
        self._load_settings()

    def _load_settings(self) -> None:
        s, d = self.store, self.drive
        d.mode = s.get(p.MODES_OF_OPERATION)
        d.quick_stop_option = s.get(p.QUICK_STOP_OPTION)
        d.max_velocity = min(s.get(p.MAX_PROFILE_VELOCITY), 2**31 - 1)

    # ------------------------------------------------------------------ live objects
    def _position(self) -> int:
        if self.frozen is not None:
            self.counts["frozen_encoder_frames"] += 1  # each position actual read frozen (TPDO2, SDO)
        pos = self.frozen[0] if self.frozen is not None else self.wheel.encoder_estimates()[0]
        return self.units.counts_of_turns(pos)

    def _velocity(self) -> int:
        vel = self.frozen[1] if self.frozen is not None else self.wheel.encoder_estimates()[1]
        return self.units.velocity_of_turns_per_s(vel)

    def _millivolts(self) -> int:
        v = self._bus_voltage_v()
        return max(0, round(v * 1000.0)) if math.isfinite(v) else 0

    def _error_register(self) -> int:
        if self.drive.state in p.FAULT_STATES:
            return p.ERROR_REGISTER_GENERIC
        return 0

    # ------------------------------------------------------------------ object writes
    def _validate(self, index: int, sub: int, value: Value) -> int | None:
        if index == p.MODES_OF_OPERATION and value not in (0, p.MODE_PROFILE_VELOCITY):
            return ABORT_INVALID_VALUE  # only profile velocity is modelled (0x6502)
        if index == p.STORE_PARAMETERS and sub == 1 and value != p.SAVE_SIGNATURE:
            return ABORT_STORE_APPLICATION
        return check_pdo_write(self.store, index, sub, value)

    def _written(self, index: int, sub: int) -> None:
        """An SDO write was stored: act on it (the tick is not known here: commands act at once)."""
        s, d = self.store, self.drive
        if index == p.CONTROLWORD:
            d.controlword(s.get(p.CONTROLWORD), self._tick)
        elif index == p.TARGET_VELOCITY:
            d.set_target(s.get(p.TARGET_VELOCITY))
        elif index == p.PRODUCER_HEARTBEAT_TIME:
            self._schedule_heartbeat(self._tick)
        elif index == p.STORE_PARAMETERS:
            s.snapshot()
        elif index == p.RPDO1_COMM and sub == 5:
            self._arm_deadline()
        self._load_settings()
        d.set_target(d.target)

    # ------------------------------------------------------------------ time
    def ticks(self, seconds: float) -> int:
        """``seconds`` on the tick grid (at least 1)."""
        return max(1, math.ceil(seconds / self._h - 1e-9))

    def _schedule_heartbeat(self, tick: int) -> None:
        ms = self.store.get(p.PRODUCER_HEARTBEAT_TIME)
        self.hb_next = tick + self.ticks(ms / 1000.0) if ms > 0 and self.nmt != NmtState.BOOTUP else None

    def next_event_tick(self) -> int | None:
        """The next tick :meth:`events` has something to do at (the wheel's own are the emulator core's)."""
        cands = [t for t in (self.hb_next, self.deadline, self.offline_until) if t is not None]
        if not self.powered:
            cands.append(0)
        return min(cands) if cands else None

    @property
    def on_bus(self) -> bool:
        """Powered and not rebooting."""
        return self.powered and self.offline_until is None

    def events(self, tick: int) -> list[Frame]:
        """What is due at ``tick``: power-on or the end of a reboot, heartbeat, deadline, the drive's own events."""
        self._tick = tick
        out: list[Frame] = []
        if not self.powered or (self.offline_until is not None and tick >= self.offline_until):
            self.powered = True
            self.offline_until = None
            out += self._boot(tick)
        if not self.on_bus:
            return out
        out += self._refresh()
        if self.deadline is not None and tick >= self.deadline:
            self.deadline = None
            if self.drive.state in (State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE):
                self.counts["deadline_trips"] += 1
                out += self.raise_fault(p.EMCY_RPDO_TIMEOUT)
        if self.hb_next is not None and tick >= self.hb_next:
            self._schedule_heartbeat(tick)
            if not self.heartbeat_muted:
                out.append((p.HEARTBEAT_BASE + self.node_id, bytes([self.nmt]), False))
            else:
                self.counts["heartbeats_suppressed"] += 1
        return out

    def _boot(self, tick: int) -> list[Frame]:
        self.nmt = NmtState.PRE_OPERATIONAL
        self._schedule_heartbeat(tick)
        return [(p.HEARTBEAT_BASE + self.node_id, b"\x00", False)]  # the boot-up message

    def _refresh(self) -> list[Frame]:
        code = self.drive.refresh()
        return self._emcy(code, p.ERROR_REGISTER_GENERIC) if code is not None else []

    # ------------------------------------------------------------------ faults and EMCY
    def _emcy(self, code: int, register: int) -> list[Frame]:
        if self.nmt not in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            return []
        self.counts["emcy"] += 1
        self._emcy_active = code != 0
        return [(p.EMCY_BASE + self.node_id, EMCY_STRUCT.pack(code, register, b"\x00" * 5), False)]

    def raise_fault(self, code: int, *, persistent: bool = False) -> list[Frame]:
        """Fault the drive with ``code`` (and send the EMCY); nothing if it is faulted already."""
        if not self.drive.fault(code, persistent=persistent):
            return []
        return self._emcy(code, p.ERROR_REGISTER_GENERIC)

    def _comms_abort(self) -> list[Frame]:
        """The reaction of 0x6007 to a communication abort while enabled."""
        if self.drive.state not in (State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE):
            return []
        option = self.store.get(p.ABORT_CONNECTION_OPTION)
        if option == 1:
            return self.raise_fault(p.EMCY_COMMUNICATION)
        if option in (2, 3):
            self.drive.controlword(p.CW_DISABLE_VOLTAGE if option == 2 else p.CW_QUICK_STOP, self._tick)
        return []

    def comms_lost(self) -> None:
        """The node's CAN controller went bus-off: the 0x6007 reaction (the EMCY cannot be sent)."""
        self._comms_abort()
        self.deadline = self._last_rpdo = None

    def bus_off_recovered(self) -> list[Frame]:
        """Back on the bus after a bus-off: EMCY 0x8140 (recovered from bus off)."""
        return self._emcy(p.EMCY_RECOVERED_FROM_BUS_OFF, p.ERROR_REGISTER_COMMUNICATION | self._error_register())

    # ------------------------------------------------------------------ frames
    def handle(self, cob_id: int, data: bytes, remote: bool, tick: int) -> list[Frame]:
        """One received frame at ``tick``; the frames to answer with (see the module docstring)."""
        self._tick = tick
        if not self.on_bus:
            return []
        self.counts["frames_handled"] += 1
        if cob_id == p.NMT_COB_ID:
            return self._nmt(data, tick)
        if cob_id == p.HEARTBEAT_BASE + self.node_id and remote:
            return self._guard()
        if remote:
            return []
        if cob_id == p.SYNC_COB_ID:
            return self._sync()
        if cob_id == p.SDO_RX_BASE + self.node_id:
            if len(data) != 8 or self.nmt == NmtState.STOPPED:
                self.counts["frames_rejected"] += len(data) != 8
                return []
            was_faulted = self.drive.state is State402.FAULT
            answer = self.sdo.handle(data)  # a controlword written by SDO acts at once
            out = [] if answer is None else [(p.SDO_TX_BASE + self.node_id, answer, False)]
            return out + self._reset_emcy(was_faulted)
        if self.nmt == NmtState.OPERATIONAL:
            for one in pdos(self.store, RPDO_COMM):
                if one.valid and one.cob_id == cob_id:
                    return self._rpdo(one, data, tick)
        return []

    def _nmt(self, data: bytes, tick: int) -> list[Frame]:
        if len(data) != 2 or data[1] not in (0, self.node_id):
            self.counts["frames_rejected"] += len(data) != 2
            return []
        self.counts["nmt_commands"] += 1
        cmd = data[0]
        was = self.nmt
        out: list[Frame] = []
        if cmd == NmtCommand.RESET_NODE:
            self.reboot(tick)
            return []
        if cmd == NmtCommand.START:
            self.nmt = NmtState.OPERATIONAL
        elif cmd == NmtCommand.STOP:
            self.nmt = NmtState.STOPPED
        elif cmd == NmtCommand.ENTER_PRE_OPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        elif cmd == NmtCommand.RESET_COMMUNICATION:
            out += self._comms_abort()
            self.store.restore()
            self._load_settings()
            self.sdo.reset()
            return out + self._boot(tick)
        if was == NmtState.OPERATIONAL and self.nmt != NmtState.OPERATIONAL:
            out += self._comms_abort()
            self.deadline = self._last_rpdo = None
        return out

    def _guard(self) -> list[Frame]:
        word = self.nmt | self._guard_toggle
        self._guard_toggle ^= 0x80
        return [(p.HEARTBEAT_BASE + self.node_id, bytes([word]), False)]

    def _sync(self) -> list[Frame]:
        if self.nmt != NmtState.OPERATIONAL:
            return []
        self.counts["syncs"] += 1
        out: list[Frame] = self._refresh()
        for one in pdos(self.store, TPDO_COMM):
            if not one.valid or one.trans_type > 240:
                continue
            n = self._sync_counts.get(one.comm_index, 0) + 1
            if n >= max(1, one.trans_type):
                n = 0
                out.append((one.cob_id, tpdo_payload(self.store, one), False))
                self.counts["tpdos"] += 1
            self._sync_counts[one.comm_index] = n
        return out

    def _reset_emcy(self, was_faulted: bool) -> list[Frame]:
        """The error reset EMCY once a fault reset took the drive out of FAULT."""
        if was_faulted and self.drive.state is not State402.FAULT:
            return self._emcy(p.EMCY_NO_ERROR, 0)
        return []

    def _rpdo(self, the: Pdo, data: bytes, tick: int) -> list[Frame]:
        values = rpdo_values(self.store, the, data)
        if values is None:
            self.counts["frames_rejected"] += 1
            return self._emcy(p.EMCY_PDO_LENGTH, p.ERROR_REGISTER_COMMUNICATION)
        self.counts["rpdos"] += 1
        out: list[Frame] = []
        if self._emcy_active and self.drive.state not in p.FAULT_STATES:
            out += self._emcy(p.EMCY_NO_ERROR, 0)  # the length error is gone
        cw: int | None = None
        for index, sub, value in values:
            self.store.set(index, sub, value)
            if index == p.CONTROLWORD and isinstance(value, int):
                cw = value
        self.drive.set_target(self.store.get(p.TARGET_VELOCITY))
        was_faulted = self.drive.state is State402.FAULT
        if cw is not None:
            self.drive.controlword(cw, tick)
        out += self._reset_emcy(was_faulted)
        self._last_rpdo = tick
        self._arm_deadline()
        return out

    def _arm_deadline(self) -> None:
        """RPDO1's deadline: its event timer after the newest RPDO (none before the first, or at 0 ms)."""
        ms = self.store.get(p.RPDO1_COMM, 5) if (p.RPDO1_COMM, 5) in self.store.vars else 0
        last = self._last_rpdo
        self.deadline = last + self.ticks(ms / 1000.0) if ms > 0 and last is not None else None

    # ------------------------------------------------------------------ reboot
    def reboot(self, tick: int) -> None:
        """Restart: off the bus for the reboot time, then boot-up with the stored configuration."""
        self.counts["reboots"] += 1
        self.offline_until = tick + self._reboot_ticks
        self.nmt = NmtState.BOOTUP
        self.hb_next = self.deadline = self._last_rpdo = None
        self.store.restore()
        self.sdo.reset()
        self.drive.reboot()
        self.wheel.reboot()
        self._sync_counts.clear()
        self._emcy_active = False
        self._load_settings()
