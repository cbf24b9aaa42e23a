"""The emulated drive's 402 state machine over the shared wheel physics (drive402's table, row by row)."""

from __future__ import annotations

import random

import pytest

from hil_sim.emulator.cia402.drive402 import Drive402
from hil_sim.emulator.cia402.wheel import Wheel402
from hil_sim.emulator.emulator_config import EmulatorConfig
from link.cia402 import profile as p
from link.cia402.profile import State402
from link.cia402.units import DriveUnits

S = State402
ENTRY = 20  # closed_loop_entry_delay_s 0.02 s at the 1 ms sub-step


def _drive(mode: int = 3) -> Drive402:
    d = Drive402(Wheel402(EmulatorConfig(), random.Random(1)), DriveUnits(8192, 1.0, 1))
    d.mode = mode
    return d


def _enabled(d: Drive402) -> None:
    d.controlword(p.CW_SHUTDOWN, 0)
    d.controlword(p.CW_ENABLE_OPERATION, 0)  # switch on + enable (3 + 4)
    d.wheel.on_tick(ENTRY)
    d.refresh()
    assert d.state is S.OPERATION_ENABLED and d.wheel.driven


def test_power_on_is_switch_on_disabled() -> None:
    assert _drive().state is S.SWITCH_ON_DISABLED


def test_the_enabling_path_waits_for_the_motor() -> None:
    d = _drive()
    d.controlword(p.CW_SHUTDOWN, 0)
    assert d.state is S.READY_TO_SWITCH_ON
    d.controlword(p.CW_SWITCH_ON, 0)
    assert d.state is S.SWITCHED_ON
    d.controlword(p.CW_ENABLE_OPERATION, 0)
    assert d.state is S.SWITCHED_ON  # the entry delay runs
    d.wheel.on_tick(ENTRY - 1)
    d.refresh()
    assert d.state is S.SWITCHED_ON
    d.wheel.on_tick(ENTRY)
    d.refresh()
    assert d.state is S.OPERATION_ENABLED


@pytest.mark.parametrize(("cw", "to", "driven"), [
    (p.CW_SWITCH_ON, S.SWITCHED_ON, False),            # 5: disable operation
    (p.CW_SHUTDOWN, S.READY_TO_SWITCH_ON, False),      # 8
    (p.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, False),  # 9
    (p.CW_QUICK_STOP, S.QUICK_STOP_ACTIVE, True),      # 11: braked, still driven
])
def test_leaving_operation_enabled(cw: int, to: State402, driven: bool) -> None:
    d = _drive()
    _enabled(d)
    d.controlword(cw, 30)
    assert d.state is to and d.wheel.driven is driven


@pytest.mark.parametrize("cw", [p.CW_SWITCH_ON, p.CW_ENABLE_OPERATION, p.CW_FAULT_RESET])
def test_switch_on_disabled_ignores_all_but_shutdown(cw: int) -> None:
    d = _drive()
    d.controlword(cw, 0)
    assert d.state is S.SWITCH_ON_DISABLED


def test_quick_stop_option_2_ends_switch_on_disabled_once_stopped() -> None:
    d = _drive()
    _enabled(d)
    d.set_target(8192)  # 1 rev/s
    d.wheel.advance(200)
    d.controlword(p.CW_QUICK_STOP, 220)
    d.refresh()
    assert d.state is S.QUICK_STOP_ACTIVE  # still turning
    d.wheel.advance(200)  # 1 turn/s at 20 turns/s^2: stopped within 50 ms
    d.refresh()
    assert d.state is S.SWITCH_ON_DISABLED and not d.wheel.driven


def test_quick_stop_option_5_stays_and_may_be_enabled_again() -> None:
    d = _drive()
    d.quick_stop_option = 5
    _enabled(d)
    d.controlword(p.CW_QUICK_STOP, 30)
    d.wheel.advance(200)
    d.refresh()
    assert d.state is S.QUICK_STOP_ACTIVE
    d.controlword(p.CW_ENABLE_OPERATION, 230)  # 16
    assert d.state is S.OPERATION_ENABLED


def test_a_fault_and_its_reset() -> None:
    d = _drive()
    _enabled(d)
    assert d.fault(0x2310) and not d.fault(0x3210)  # the second finds it faulted already
    assert (d.state, d.error_code, d.wheel.driven) == (S.FAULT, 0x2310, False)
    d.controlword(p.CW_ENABLE_OPERATION, 40)
    assert d.state is S.FAULT  # only a fault reset leaves FAULT
    d.controlword(p.CW_FAULT_RESET, 41)
    assert (d.state, d.error_code) == (S.SWITCH_ON_DISABLED, 0)


def test_a_persistent_fault_is_not_reset() -> None:
    d = _drive()
    d.fault(0x2310, persistent=True)
    d.controlword(p.CW_FAULT_RESET, 1)
    assert d.state is S.FAULT
    d.persistent_fault = False
    d.controlword(p.CW_DISABLE_VOLTAGE, 2)
    d.controlword(p.CW_FAULT_RESET, 3)
    assert d.state is S.SWITCH_ON_DISABLED


def test_the_wheel_follows_the_target_only_enabled_in_profile_velocity() -> None:
    d = _drive(mode=0)
    _enabled(d)
    d.set_target(4096)
    assert d.wheel.input_vel_turns_per_s == 0.0  # no mode
    d.mode = 3
    d.set_target(4096)
    assert d.wheel.input_vel_turns_per_s == pytest.approx(0.5)  # 4096 / 8192 rev/s
    d.max_velocity = 1000
    d.set_target(4096)
    assert d.wheel.input_vel_turns_per_s == pytest.approx(1000 / 8192)  # 0x607F
    d.controlword(p.CW_SHUTDOWN, 30)
    assert d.wheel.input_vel_turns_per_s == 0.0


def test_statusword_bits() -> None:
    d = _drive()
    assert d.statusword() == 0x1240  # SOD 0x40 | remote 0x200 | speed 0 0x1000
    _enabled(d)
    d.set_target(0)
    assert d.statusword() == 0x1637  # OE 0x27 | voltage 0x10 | remote | target reached 0x400 | speed 0
    d.fault(0x2310)
    assert p.state_of(d.statusword()) is S.FAULT


def test_an_overspeed_of_the_physics_is_a_402_fault() -> None:
    d = _drive()
    _enabled(d)
    d.set_target(8192)  # 1 rev/s
    d.wheel.advance(200)
    # The limit lowered to 0.5 rev/s leaves |vel| = 1.0 > 1.2 (overspeed tolerance) * 0.5: the next sub-step trips.
    d.wheel.vel_limit_turns_per_s = 0.5
    d.wheel.set_velocity(d.wheel.input_vel_turns_per_s)
    d.wheel.advance(1)
    assert not d.wheel.driven
    assert d.refresh() == p.EMCY_VELOCITY_CONTROLLER and d.state is S.FAULT
