"""The CiA 402 state machine of an emulated drive (CiA 402-2 figure 6.3), over its wheel.

:class:`Drive402` takes the controlword (:meth:`Drive402.controlword`), the
target velocity and the mode, and drives its
:class:`~hil_sim.emulator.cia402.wheel.Wheel402`. The transitions, by
command (:func:`link.cia402.profile.command_of`):

=======================  ==================================================================
from                     command -> to (transition number)
=======================  ==================================================================
SWITCH ON DISABLED       shutdown -> READY TO SWITCH ON (2)
READY TO SWITCH ON       switch on -> SWITCHED ON (3); enable operation -> SWITCHED ON, then
                         OPERATION ENABLED (3 + 4); disable voltage, quick stop -> SWITCH ON
                         DISABLED (7)
SWITCHED ON              enable operation -> OPERATION ENABLED (4) once the motor is driven
                         (the emulator's entry delay); shutdown -> READY TO SWITCH ON (6);
                         disable voltage, quick stop -> SWITCH ON DISABLED (10)
OPERATION ENABLED        switch on (disable operation) -> SWITCHED ON (5); shutdown -> READY TO
                         SWITCH ON (8); disable voltage -> SWITCH ON DISABLED (9); quick stop ->
                         QUICK STOP ACTIVE (11)
QUICK STOP ACTIVE        the wheel is braked to 0 under its acceleration limit; quick stop
                         option code 1 or 2: then SWITCH ON DISABLED by itself (12); 5 or 6:
                         it stays, enable operation -> OPERATION ENABLED (16); disable
                         voltage -> SWITCH ON DISABLED (12)
FAULT                    fault reset (bit 7 rising) -> SWITCH ON DISABLED (15), unless the
                         cause persists (an injected fault still active)
any                      a fault -> FAULT REACTION ACTIVE -> FAULT (13, 14: the reaction is
                         instantaneous here: the motor stops being driven and coasts)
=======================  ==================================================================

The wheel follows the target velocity only in OPERATION ENABLED with mode 3
(profile velocity); in any other mode it is held at 0. Faults carry a CiA
402 error code (0x603F); the node sends the EMCY.
"""

from __future__ import annotations

from hil_sim.emulator.cia402.wheel import Wheel402
from link.cia402 import profile as p
from link.cia402.profile import Command, State402
from link.cia402.units import DriveUnits

S = State402
#: Below this speed (turns/s) the wheel counts as stopped (statusword "speed = 0", quick stop done).
SPEED_ZERO_TURNS_PER_S = 1e-3
#: Profile velocity's "target reached" window, in the velocity unit's share of one revolution per second.
TARGET_WINDOW_TURNS_PER_S = 0.01
_OFF_STATES = frozenset({S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON})


class Drive402:
    """One emulated drive's 402 state machine (see the module docstring).

    Parameters
    ----------
    wheel
        The wheel it drives.
    units
        The drive's units (increments per revolution, velocity unit).
    """

    def __init__(self, wheel: Wheel402, units: DriveUnits) -> None:
        self.wheel = wheel
        self.units = units
        self.state = S.SWITCH_ON_DISABLED  # NOT READY TO SWITCH ON passes at power-on (transitions 0, 1)
        self.error_code = 0
        self.mode = 0
        self.target = 0
        self.max_velocity = 2**31 - 1
        self.quick_stop_option = 2
        self.persistent_fault = False
        self._prev_cw = 0
        self._enable_pending = False
        self.transitions = 0

    # ------------------------------------------------------------------ commands
    def controlword(self, cw: int, tick: int) -> None:
        """A controlword arrived (RPDO or SDO) at ``tick``."""
        cmd = p.command_of(cw, self._prev_cw)
        self._prev_cw = cw
        handler = _HANDLERS.get(self.state)
        if handler is not None:
            handler(self, cmd, tick)
        self._apply_target()

    def _go(self, state: State402) -> None:
        if state is not self.state:
            self.transitions += 1
        self.state = state
        if state in _OFF_STATES or state is S.FAULT:
            self._enable_pending = False
            if self.wheel.driven or self.wheel.enabling:
                self.wheel.disable()

    def _enable(self, tick: int) -> None:
        self._go(S.SWITCHED_ON)
        self._enable_pending = True
        self.wheel.enable(tick)
        self.refresh()

    def _on_sod(self, cmd: Command, tick: int) -> None:
        if cmd is Command.SHUTDOWN:
            self._go(S.READY_TO_SWITCH_ON)

    def _on_rtso(self, cmd: Command, tick: int) -> None:
        if cmd is Command.SWITCH_ON:
            self._go(S.SWITCHED_ON)
        elif cmd is Command.ENABLE_OPERATION:
            self._enable(tick)
        elif cmd in (Command.DISABLE_VOLTAGE, Command.QUICK_STOP):
            self._go(S.SWITCH_ON_DISABLED)

    def _on_so(self, cmd: Command, tick: int) -> None:
        if cmd is Command.ENABLE_OPERATION:
            if not self._enable_pending:
                self._enable(tick)
        elif cmd is Command.SHUTDOWN:
            self._go(S.READY_TO_SWITCH_ON)
        elif cmd is Command.SWITCH_ON:
            if self._enable_pending:
                self._go(S.SWITCHED_ON)
                self._enable_pending = False
                self.wheel.disable()
        elif cmd in (Command.DISABLE_VOLTAGE, Command.QUICK_STOP):
            self._go(S.SWITCH_ON_DISABLED)

    def _on_oe(self, cmd: Command, tick: int) -> None:
        if cmd is Command.SWITCH_ON:
            self._go(S.SWITCHED_ON)
        elif cmd is Command.SHUTDOWN:
            self._go(S.READY_TO_SWITCH_ON)
        elif cmd is Command.DISABLE_VOLTAGE:
            self._go(S.SWITCH_ON_DISABLED)
        elif cmd is Command.QUICK_STOP:
            self._go(S.QUICK_STOP_ACTIVE)

    def _on_qsa(self, cmd: Command, tick: int) -> None:
        if cmd is Command.DISABLE_VOLTAGE:
            self._go(S.SWITCH_ON_DISABLED)
        elif cmd is Command.ENABLE_OPERATION and self.quick_stop_option in (5, 6, 7, 8):
            self._go(S.OPERATION_ENABLED)

    def _on_fault(self, cmd: Command, tick: int) -> None:
        if cmd is Command.FAULT_RESET and not self.persistent_fault:
            self.error_code = 0
            self._go(S.SWITCH_ON_DISABLED)

    # ------------------------------------------------------------------ the drive's own events
    def fault(self, code: int, *, persistent: bool = False) -> bool:
        """A fault with error code ``code``: FAULT, the motor no longer driven. False if already faulted."""
        self.persistent_fault = self.persistent_fault or persistent
        if self.state is S.FAULT:
            return False
        self.error_code = code
        self._go(S.FAULT)
        self._apply_target()
        return True

    def drop_out(self) -> None:
        """Leave any enabled state for SWITCH ON DISABLED with no error (the enable input dropped)."""
        self._go(S.SWITCH_ON_DISABLED)
        self._apply_target()

    def refresh(self) -> int | None:
        """Bring the state up to the wheel's (enable done, quick stop done, an overspeed); a new fault's code."""
        if self.wheel.take_trip() and self.state in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE, S.SWITCHED_ON):
            if self.fault(p.EMCY_VELOCITY_CONTROLLER):
                return p.EMCY_VELOCITY_CONTROLLER
        if self._enable_pending and self.state is S.SWITCHED_ON and self.wheel.driven:
            self._enable_pending = False
            self._go(S.OPERATION_ENABLED)
            self._apply_target()
        if (self.state is S.QUICK_STOP_ACTIVE and self.quick_stop_option in (1, 2)
                and abs(self.wheel.vel_turns_per_s) < SPEED_ZERO_TURNS_PER_S):
            self._go(S.SWITCH_ON_DISABLED)
        return None

    def set_target(self, target: int) -> None:
        """Target velocity 0x60FF (the drive's unit)."""
        self.target = target
        self._apply_target()

    def _apply_target(self) -> None:
        follow = self.state is S.OPERATION_ENABLED and self.mode == p.MODE_PROFILE_VELOCITY
        lim = self.max_velocity
        target = max(-lim, min(lim, self.target)) if follow else 0
        self.wheel.set_velocity(self.units.motor_turns_per_s(target))

    def reboot(self) -> None:
        """Power cycle: SWITCH ON DISABLED, no error, mode and target back to 0."""
        self.state = S.SWITCH_ON_DISABLED
        self.error_code = 0
        self.mode = self.target = 0
        self.persistent_fault = False
        self._prev_cw = 0
        self._enable_pending = False

    # ------------------------------------------------------------------ what it reports
    def statusword(self) -> int:
        """The statusword now (table 30 pattern, remote, voltage, target reached, speed 0)."""
        speed = self.wheel.vel_turns_per_s
        still = abs(speed) < SPEED_ZERO_TURNS_PER_S
        reached = self.state is S.OPERATION_ENABLED and abs(
            speed - self.units.motor_turns_per_s(self.target)) < TARGET_WINDOW_TURNS_PER_S
        voltage = self.state not in (S.SWITCH_ON_DISABLED, S.FAULT)
        return p.statusword_of(self.state, voltage_enabled=voltage, target_reached=reached, speed_zero=still)


_HANDLERS = {
    S.SWITCH_ON_DISABLED: Drive402._on_sod,
    S.READY_TO_SWITCH_ON: Drive402._on_rtso,
    S.SWITCHED_ON: Drive402._on_so,
    S.OPERATION_ENABLED: Drive402._on_oe,
    S.QUICK_STOP_ACTIVE: Drive402._on_qsa,
    S.FAULT: Drive402._on_fault,
}
