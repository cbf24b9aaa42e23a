"""The wheel under an emulated CiA 402 drive: the family-neutral wheel, with a 402 drive's power stage.

:class:`Wheel402` is :class:`hil_sim.emulator.wheel.Wheel` (the shaft's
motion, its encoder and motor model, the same as under an ODrive) with what a
CiA 402 drive's power stage adds: enabling takes the emulator's entry delay
(``[emulator] closed_loop_entry_delay_s``, as an ODrive's entry into closed
loop does), an overspeed stops driving and is reported to the state machine
(:meth:`Wheel402.take_trip`), and a reboot restarts the position counter at 0.
Profile velocity is velocity control with the input passed through (the
wheel's own default). It knows nothing of CANopen; the 402 state machine
(:mod:`hil_sim.emulator.cia402.drive402`) drives it.
"""

from __future__ import annotations

import math
import random

from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.wheel import Wheel

__all__ = ["Wheel402"]


class Wheel402(Wheel):
    """One wheel's motor and encoder under a CiA 402 drive (see the module docstring).

    Parameters
    ----------
    cfg
        The emulator's physics (limits, lag, coasting, encoder, entry delay).
    rng
        The wheel's own generator (encoder noise).
    """

    __slots__ = ("_entry_ticks", "_enable_tick", "_tripped")

    def __init__(self, cfg: EmulatorConfig, rng: random.Random) -> None:
        super().__init__(cfg, rng)
        self._entry_ticks = max(0, math.ceil(cfg.closed_loop_entry_delay_s / self._h - 1e-9))
        self._enable_tick: int | None = None
        self._tripped = False

    @property
    def enabling(self) -> bool:
        """An enable was asked and the motor is not driven yet (the entry delay)."""
        return self._enable_tick is not None

    def enable(self, tick: int) -> None:
        """Drive the motor from ``tick`` plus the entry delay (at once without one)."""
        if self.driven or self._enable_tick is not None:
            return
        self._enable_tick = tick + self._entry_ticks
        if self._entry_ticks == 0:
            self.on_tick(tick)

    def disable(self) -> None:
        """Stop driving (or cancel an enable): the wheel coasts down at the idle deceleration."""
        self._enable_tick = None
        if self.driven:
            self.driven = False

    def next_event_tick(self) -> int | None:
        """The tick an enable completes at, if one is pending."""
        return self._enable_tick

    def on_tick(self, tick: int) -> None:
        """Complete a due enable: the velocity loop starts from the shaft's speed."""
        if self._enable_tick is not None and tick >= self._enable_tick:
            self._enable_tick = None
            self.driven = True
            self.vel_setpoint_turns_per_s = self.vel_turns_per_s

    def _overspeed_fault(self) -> None:
        """An overspeed: stop driving; the state machine takes it as a fault (:meth:`take_trip`)."""
        self._enable_tick = None
        self.driven = False
        self._tripped = True

    def take_trip(self) -> bool:
        """The wheel stopped itself on an overspeed since the last call."""
        tripped, self._tripped = self._tripped, False
        return tripped

    def set_velocity(self, turns_per_s: float) -> None:
        """The velocity input, motor turns/s (clamped to the velocity limit by the wheel)."""
        self.input_vel_turns_per_s = turns_per_s
        self._update_target()

    def reboot(self) -> None:
        """What a restart does: not driven, input zero, the limit back to its start, the position counter at 0."""
        self.disable()
        self._tripped = False
        self.input_vel_turns_per_s = 0.0
        self.vel_limit_turns_per_s = self.cfg.vel_limit_turns_per_s
        self.pos_offset_turns = self.pos_turns
        self._update_target()
