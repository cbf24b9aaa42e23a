"""What one CiA 402 drive last told the master, and how it maps onto the loop's :class:`DriveFeedback`.

:class:`DriveView` holds the newest heartbeat, statusword, error code,
EMCY and encoder readings of one drive, each stamped with its receive time
on the loop's time base and with an arrival number (two frames processed in
one poll may carry the same time; the number says which came last). A
statusword or an encoder reading older than the newest one taken (a bus that
delays or reorders frames) is dropped, counted in ``tpdos_out_of_order``; a
heartbeat delivered twice within :data:`SAME_FRAME_S` is one frame, not a
second node. It knows nothing of the bus: :class:`~link.cia402.axis.Cia402Axis`
fills it.

The mapping onto the loop's (family-neutral) feedback, so that the loop,
the supervisor and the campaign never learn which family is on the bus:

=============================  ==============================================================
DriveFeedback                  from
=============================  ==============================================================
``heartbeat_time_s``           the newest NMT heartbeat (or boot-up message)
``axis_state``                 CLOSED_LOOP_CONTROL (8): the newest statusword shows OPERATION
                               ENABLED and no later heartbeat shows a state other than
                               OPERATIONAL; IDLE (1) otherwise; UNDEFINED (0) before any
                               statusword
``axis_error``                 the newest EMCY's error code while it is newer than the newest
                               statusword or that statusword shows a fault; else, in FAULT or
                               FAULT REACTION ACTIVE, the error code 0x603F (0x1000, generic
                               error, if it reads 0); 0 otherwise
``encoder_*``, ``wheel_*``     position actual and velocity actual, converted once
                               (:class:`~link.cia402.units.DriveUnits`)
``bus_voltage_v``              0x6079 read by SDO (mV)
=============================  ==============================================================
"""

from __future__ import annotations

from collections import deque
from typing import Final

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, AXIS_STATE_UNDEFINED
from link.cia402 import profile as p
from link.cia402.profile import State402
from link.cia402.units import DriveUnits, PositionUnwrap

#: Encoder samples kept for the odometry (``DriveFeedback.encoder_samples``): 3.2 s at T = 50 ms.
ENCODER_SAMPLES_KEPT: Final = 64
#: Heartbeats of one node counted over this many periods; more than RATE_FACTOR times the
#: expected number mean two nodes with one id.
DUPLICATE_WINDOW_PERIODS: Final = 10
DUPLICATE_RATE_FACTOR: Final = 1.5
#: Two heartbeats of the same state closer than this are one frame the bus delivered twice (as the ODrive
#: family's :data:`link.odrive.client.SAME_FRAME_S`).
SAME_FRAME_S: Final = 1e-3


class DriveView:
    """The newest readings of one drive (see the module docstring)."""

    def __init__(self, units: DriveUnits, heartbeat_period_s: float) -> None:
        self.units = units
        self.heartbeat_period_s = heartbeat_period_s
        self._seq = 0
        self.hb_time_s: float | None = None
        self.hb_seq = 0
        self.nmt_state: int | None = None
        self.bootups = 0
        self.statusword: int | None = None
        self.sw_time_s: float | None = None
        self.sw_seq = 0
        self.state: State402 | None = None
        self.error_code = 0
        self.mode_display: int | None = None
        self.emcy_code = 0
        self.emcy_seq = 0
        self.emcy_count = 0
        self.unwrap = PositionUnwrap()
        self.enc_time_s: float | None = None
        self.enc_seq = 0
        self.tpdos_out_of_order = 0
        self.angle_rad = 0.0
        self.speed_radps = 0.0
        self.samples: deque[tuple[float, float]] = deque(maxlen=ENCODER_SAMPLES_KEPT)
        self.bus_voltage_v: float | None = None
        self.bus_time_s: float | None = None
        self.foreign_time_s: float | None = None
        self.foreign_commands = 0
        self.duplicate_time_s: float | None = None
        self.duplicate_heartbeats = 0
        self._hb_window: deque[float] = deque()
        self._hb_last: tuple[float, int] | None = None

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    # ------------------------------------------------------------------ readings
    def heartbeat(self, state: int, t_s: float) -> None:
        """A heartbeat (``state`` 0: the boot-up message) received at ``t_s``."""
        self.hb_time_s = t_s
        self.hb_seq = self._next_seq()
        self.nmt_state = state
        if state == p.NmtState.BOOTUP:
            self.bootups += 1
            self.unwrap.reset()  # a drive that booted restarts its position counter
        last, self._hb_last = self._hb_last, (t_s, state)
        if last is None or last[1] != state or abs(t_s - last[0]) >= SAME_FRAME_S:
            self._count_heartbeat(t_s)  # not one frame delivered twice by the bus

    def statusword_read(self, word: int, t_s: float) -> None:
        """A statusword from a TPDO (dropped when older than the newest one taken)."""
        if self.sw_time_s is not None and t_s < self.sw_time_s:
            self.tpdos_out_of_order += 1
            return
        self.statusword = word
        self.sw_time_s = t_s
        self.sw_seq = self._next_seq()
        self.state = p.state_of(word)

    def emcy(self, code: int, t_s: float) -> None:
        """An EMCY; code 0x00xx is the error reset (CiA 301 table 21)."""
        del t_s
        self.emcy_count += 1
        self.emcy_seq = self._next_seq()
        self.emcy_code = 0 if code & 0xFF00 == 0 else code

    def encoder(self, position: int | None, velocity: int | None, t_s: float) -> None:
        """Position actual (INTEGER32, wrapping) and velocity actual of one TPDO; a position is one
        encoder sample (either may be absent: a mapping that carries them in two TPDOs). A reading older than
        the newest one is dropped; one of the same instant (a SYNC repeated within a cycle) replaces it."""
        newest = self.enc_time_s
        if newest is not None and t_s < newest:
            self.tpdos_out_of_order += 1
            return
        if velocity is not None:
            self.speed_radps = self.units.wheel_radps(velocity)
        if position is not None:
            angle = self.units.wheel_rad(self.unwrap.update(position))
            self.enc_time_s = t_s
            self.enc_seq += 1
            self.angle_rad = angle
            if self.samples and newest == t_s:
                self.samples[-1] = (t_s, angle)
            else:
                self.samples.append((t_s, angle))

    def foreign_command(self, t_s: float) -> None:
        """An RPDO to this node that this master did not send."""
        self.foreign_commands += 1
        self.foreign_time_s = t_s

    def _count_heartbeat(self, t_s: float) -> None:
        window_s = DUPLICATE_WINDOW_PERIODS * self.heartbeat_period_s
        hb = self._hb_window
        hb.append(t_s)
        while hb and hb[0] < t_s - window_s:
            hb.popleft()
        if len(hb) > DUPLICATE_RATE_FACTOR * DUPLICATE_WINDOW_PERIODS:
            self.duplicate_heartbeats += 1
            self.duplicate_time_s = t_s

    # ------------------------------------------------------------------ the loop's view
    @property
    def enabled(self) -> bool:
        """OPERATION ENABLED, and no later heartbeat says the node left OPERATIONAL."""
        if self.state is not State402.OPERATION_ENABLED:
            return False
        return not (self.hb_seq > self.sw_seq and self.nmt_state != p.NmtState.OPERATIONAL)

    @property
    def axis_state(self) -> int:
        """The loop's axis state (see the module docstring)."""
        if self.statusword is None:
            return AXIS_STATE_UNDEFINED
        return AXIS_STATE_CLOSED_LOOP_CONTROL if self.enabled else AXIS_STATE_IDLE

    @property
    def axis_error(self) -> int:
        """The loop's error word (see the module docstring)."""
        faulted = self.state in p.FAULT_STATES
        if self.emcy_code and (self.emcy_seq > self.sw_seq or faulted):
            return self.emcy_code
        if faulted:
            return self.error_code or p.EMCY_GENERIC
        return 0

    def clear_emcy(self) -> None:
        """Forget the newest EMCY (the operator reset the fault; the statusword tells what remains)."""
        self.emcy_code = 0
