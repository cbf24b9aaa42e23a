"""One wheel's CiA 402 drive as the master sees it: its canopen node, bring-up, commands and feedback.

:class:`Cia402Axis` owns a :class:`canopen.RemoteNode` (built from the EDS)
on the pair's network: canopen's NMT master sends the NMT commands and
consumes the heartbeat, its EMCY consumer takes the emergencies, its PDO maps
decode the TPDOs and encode RPDO1. Around them: the bring-up
(:mod:`link.cia402.bringup`) on a non-blocking SDO channel
(:mod:`link.cia402.sdo_channel`), the readings (:class:`~link.cia402.feedback.DriveView`),
and the controlword the axis sends each cycle (:meth:`Cia402Axis.controlword`):

==========================================  ======================================================
the axis is                                 controlword
==========================================  ======================================================
asked for a fault reset (clear-errors)      0x0080 for one cycle (bit 7's rising edge)
e-stopped                                   0x0002 quick stop, held
disarmed                                    0x0006 shutdown: READY TO SWITCH ON, power off
arming, not yet confirmed                   0x0006 from SWITCH ON DISABLED, 0x000F (switch on +
                                            enable operation) from READY TO SWITCH ON or later
armed and confirmed                         0x000F while OPERATION ENABLED; 0x0006 once the drive
                                            left it: a drive that dropped out is never re-enabled
                                            without a new arming request
QUICK STOP ACTIVE, not e-stopped            0x0000 disable voltage (to SWITCH ON DISABLED)
==========================================  ======================================================

Target velocity is 0 unless armed, confirmed and enabled. Nothing here raises
into the loop: a TPDO too short for its map is counted and dropped.
"""

from __future__ import annotations

import enum
import struct
from collections import deque
from collections.abc import Callable

from canopen import RemoteNode
from canopen.emcy import EmcyError
from canopen.pdo import PdoMap

from firmware_model.feedback import DriveFeedback
from link.cia402 import profile as p
from link.cia402.bringup import BringUp, bringup_steps
from link.cia402.config import Cia402Setup
from link.cia402.feedback import DriveView
from link.cia402.pdo import NodeMaps
from link.cia402.profile import State402
from link.cia402.sdo_channel import SdoChannel, SdoOutcome, SdoRequest
from link.cia402.units import UnitError

SdoCallback = Callable[[SdoOutcome], None]
#: EMCY records canopen's consumer keeps per drive (its own lists are otherwise unbounded).
_EMCY_KEPT = 16


class Cia402Fault(enum.IntFlag):
    """Why a drive cannot be trusted right now (0 = no fault); the CiA 402 twin of the ODrive family's."""

    NONE = 0
    DRIVE_ERROR = 1   # an EMCY, or the statusword's fault bit
    NOT_ENABLED = 2   # armed and confirmed, but the drive left OPERATION ENABLED
    ARM_TIMEOUT = 4   # armed, no statusword showing OPERATION ENABLED within arm_timeout_s


class Cia402Axis:
    """One drive (see the module docstring).

    Parameters
    ----------
    node
        The canopen node, already added to the pair's network.
    maps
        Its PDO maps (:func:`~link.cia402.pdo.project_maps` or
        :func:`~link.cia402.pdo.configured_maps`).
    cfg, wheel
        The family's settings and which wheel this is (0 left, 1 right).
    """

    def __init__(self, node: RemoteNode, maps: NodeMaps, cfg: Cia402Setup, wheel: int) -> None:
        self.node = node
        self.node_id = int(node.id or 0)
        self.maps = maps
        self.cfg = cfg
        self.units = cfg.units(wheel)
        self.view = DriveView(self.units, cfg.drives.heartbeat_period_s)
        self.sdo = SdoChannel(timeout_s=cfg.cia402.sdo_timeout_s, retries=cfg.cia402.sdo_retries)
        self.bringup = BringUp(bringup_steps(cfg, wheel))
        self._sdo_queue: deque[tuple[SdoRequest, SdoCallback]] = deque()
        self._sdo_owner: SdoCallback | None = None
        self.armed = False
        self.confirmed = False
        self.arm_time_s: float | None = None
        self.quick_stop = False
        self._reset_pending = False
        self.restarts = 0
        self.tpdo_rejected = 0
        self.sdo_failures: deque[str] = deque(maxlen=8)
        self._voltage_asked_s: float | None = None
        self._voltage_supported = True
        net = node.network
        net.unsubscribe(p.SDO_TX_BASE + self.node_id, node.sdo.on_response)  # canopen's blocking client: unused
        net.subscribe(p.SDO_TX_BASE + self.node_id, self._on_sdo)
        for tpdo in maps.tpdos:
            tpdo.subscribe()
            tpdo.add_callback(self._on_tpdo)
        for rpdo in node.rpdo.map.values() if node.rpdo.map else ():
            if rpdo.on_message in net.subscribers.get(rpdo.cob_id or -1, []):
                net.unsubscribe(rpdo.cob_id, rpdo.on_message)  # RPDOs are ours to send, never decoded back
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)

    # ------------------------------------------------------------------ received (canopen callbacks)
    def _on_heartbeat(self, state: int) -> None:
        t = self.node.nmt.timestamp
        self.view.heartbeat(state, 0.0 if t is None else float(t))

    def _on_emcy(self, entry: EmcyError) -> None:
        self.view.emcy(int(entry.code), float(entry.timestamp))
        emcy = self.node.emcy
        del emcy.log[:-_EMCY_KEPT]  # canopen keeps every EMCY: bounded here, a long run must not grow
        del emcy.active[:-_EMCY_KEPT]

    def _on_tpdo(self, pdo_map: PdoMap) -> None:
        t = float(pdo_map.timestamp or 0.0)
        if len(pdo_map.data) * 8 < pdo_map.length:
            self.tpdo_rejected += 1  # too short for its map: dropped
            return
        values = {var.index: int(var.raw) for var in pdo_map if var.length}
        view = self.view
        if p.ERROR_CODE in values:
            view.error_code = values[p.ERROR_CODE]
        if p.MODES_DISPLAY in values:
            view.mode_display = values[p.MODES_DISPLAY]
        if p.STATUSWORD in values:
            view.statusword_read(values[p.STATUSWORD], t)
            if (self.armed and not self.confirmed and self.arm_time_s is not None and t > self.arm_time_s
                    and view.state is State402.OPERATION_ENABLED):
                self.confirmed = True
        if p.POSITION_ACTUAL in values or p.VELOCITY_ACTUAL in values:
            view.encoder(values.get(p.POSITION_ACTUAL), values.get(p.VELOCITY_ACTUAL), t)

    def _on_sdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        frame, out = self.sdo.on_response(bytes(data), float(timestamp))
        if frame is not None:
            self._send_sdo(frame)
        if out is not None:
            self._sdo_done(out)

    # ------------------------------------------------------------------ SDO and bring-up (each cycle)
    def _send_sdo(self, payload: bytes) -> None:
        self.node.network.send_message(p.SDO_RX_BASE + self.node_id, payload)

    def _sdo_done(self, out: SdoOutcome) -> None:
        owner, self._sdo_owner = self._sdo_owner, None
        if not out.ok:
            self.sdo_failures.append(f"{out.request.describe()}: {out.detail}")
        if owner is not None:
            owner(out)

    def read(self, req: SdoRequest, callback: SdoCallback) -> None:
        """Queue an SDO transfer (tools, pre-flight); ``callback`` gets its outcome in a later :meth:`service`."""
        self._sdo_queue.append((req, callback))

    def service(self, now_s: float) -> None:
        """Once per cycle (and per poll in ``wait_ready``): restarts, time-outs, the next SDO or NMT step."""
        self._check_restart(now_s)
        frame, out = self.sdo.check_timeout(now_s)
        if frame is not None:
            self._send_sdo(frame)
        if out is not None:
            self._sdo_done(out)
        bu = self.bringup
        if bu.state == "idle" or (bu.state == "failed" and bu.started_s is not None
                                  and now_s - bu.started_s >= self.cfg.cia402.restart_holdoff_s):
            bu.begin(now_s)
        while not self.sdo.busy:
            step = bu.next_step(now_s)
            if step is None:
                break
            if step.nmt is not None:
                self.node.nmt.send_command(int(step.nmt))
            elif step.sdo is not None:
                self._sdo_owner = bu.outcome
                self._send_sdo(self.sdo.start(step.sdo, now_s))
        if self.sdo.busy or bu.state == "running":
            return
        if self._sdo_queue:
            req, callback = self._sdo_queue.popleft()
            self._sdo_owner = callback
            self._send_sdo(self.sdo.start(req, now_s))
        elif bu.state == "done":
            self._ask_voltage(now_s)

    def _check_restart(self, now_s: float) -> None:
        """A node seen out of OPERATIONAL after its bring-up is brought up again (see :class:`Cia402Setup`)."""
        bu, view = self.bringup, self.view
        if bu.state != "done" or bu.done_s is None or view.hb_time_s is None or view.hb_time_s <= bu.done_s:
            return
        if view.nmt_state == p.NmtState.OPERATIONAL:
            return
        booted = view.nmt_state == p.NmtState.BOOTUP
        late = view.hb_time_s - bu.done_s > self.cfg.drives.heartbeat_period_s
        held_off = bu.started_s is not None and now_s - bu.started_s < self.cfg.cia402.restart_holdoff_s
        if booted or (late and not held_off):
            self.restarts += 1
            self.sdo.cancel()
            self._sdo_owner = None
            bu.begin(now_s)

    def _ask_voltage(self, now_s: float) -> None:
        period = self.cfg.drives.bus_voltage_request_period_s
        if period is None or not self._voltage_supported:
            return
        if self._voltage_asked_s is not None and now_s - self._voltage_asked_s < period:
            return
        self._voltage_asked_s = now_s

        def got(out: SdoOutcome) -> None:
            if out.ok and len(out.value) >= 4:
                self.view.bus_voltage_v = struct.unpack_from("<L", out.value)[0] / 1000.0
                self.view.bus_time_s = now_s
            elif out.abort_code is not None:
                self._voltage_supported = False  # the drive has no 0x6079: do not ask again

        self._sdo_owner = got
        self._send_sdo(self.sdo.start(SdoRequest(p.DC_LINK_VOLTAGE, 0, None, "DC link voltage"), now_s))

    # ------------------------------------------------------------------ commands
    def arm(self, now_s: float) -> None:
        """Arming requested at ``now_s``: drive towards OPERATION ENABLED."""
        self.armed = True
        self.confirmed = False
        self.arm_time_s = now_s
        self.quick_stop = False

    def disarm(self) -> None:
        """Disarmed: shutdown (READY TO SWITCH ON)."""
        self.armed = False
        self.confirmed = False

    def estop(self) -> None:
        """E-stop: quick stop, held until a fault reset."""
        self.disarm()
        self.quick_stop = True

    def clear_errors(self) -> None:
        """Fault reset (the operator's clear-errors): one cycle of bit 7, then the disarmed hold."""
        self._reset_pending = True
        self.quick_stop = False
        self.view.clear_emcy()

    def controlword(self) -> int:
        """This cycle's controlword (see the module docstring)."""
        if self._reset_pending:
            self._reset_pending = False
            return p.CW_FAULT_RESET
        if self.quick_stop:
            return p.CW_QUICK_STOP
        st = self.view.state
        if st is State402.QUICK_STOP_ACTIVE:
            return p.CW_DISABLE_VOLTAGE
        if not self.armed:
            return p.CW_SHUTDOWN
        if not self.confirmed:
            ready = st in (State402.READY_TO_SWITCH_ON, State402.SWITCHED_ON, State402.OPERATION_ENABLED)
            return p.CW_ENABLE_OPERATION if ready else p.CW_SHUTDOWN
        return p.CW_ENABLE_OPERATION if st is State402.OPERATION_ENABLED else p.CW_SHUTDOWN

    def target_velocity(self, wheel_radps: float | None) -> int:
        """This cycle's target velocity in drive units; 0 unless armed, confirmed and enabled.

        Raises
        ------
        UnitError
            Non-finite or INTEGER32-overflowing speed (the caller sends 0 and counts it).
        """
        if wheel_radps is None or not (self.armed and self.confirmed and self.view.enabled):
            return 0
        return self.units.target_velocity(wheel_radps)

    def set_rpdo(self, controlword: int, target: int) -> None:
        """Put this cycle's values into RPDO1 (canopen's map encodes them)."""
        self.maps.controlword.raw = controlword
        self.maps.target_velocity.raw = target

    # ------------------------------------------------------------------ the loop's view
    @property
    def operational(self) -> bool:
        """The bring-up sent NMT start (RPDOs may go out)."""
        return self.bringup.state == "done"

    def feedback(self) -> DriveFeedback:
        """Frozen snapshot for the loop (the mapping of :mod:`link.cia402.feedback`)."""
        v = self.view
        return DriveFeedback(
            heartbeat_time_s=v.hb_time_s, axis_state=v.axis_state, axis_error=v.axis_error,
            closed_loop_confirmed=self.confirmed, arm_request_time_s=self.arm_time_s,
            encoder_time_s=v.enc_time_s, wheel_angle_rad=v.angle_rad, wheel_speed_radps=v.speed_radps,
            bus_time_s=v.bus_time_s, bus_voltage_v=v.bus_voltage_v, bus_current_a=None,
            foreign_command_time_s=v.foreign_time_s, duplicate_node_time_s=v.duplicate_time_s,
            encoder_samples=tuple(v.samples))

    def fault(self, now_s: float) -> Cia402Fault:
        """Faults at ``now_s`` (staleness is the supervisor's, which has the times)."""
        f = Cia402Fault.NONE
        if self.view.axis_error:
            f |= Cia402Fault.DRIVE_ERROR
        if self.armed and self.confirmed and not self.view.enabled:
            f |= Cia402Fault.NOT_ENABLED
        if (self.armed and not self.confirmed and self.arm_time_s is not None
                and now_s - self.arm_time_s > self.cfg.drives.arm_timeout_s):
            f |= Cia402Fault.ARM_TIMEOUT
        return f


__all__ = ["Cia402Axis", "Cia402Fault", "UnitError"]
