"""Supervisor: every failsafe trigger fires alone, can be switched off, is strict at its limit (docs/supervisor.md)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from fm_supervisor import DT, T0, arm, armed_inp, closed, inp, transitions
from fm_supervisor import bad_input as _bad

from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.supervisor import Supervisor
from firmware_model.supervisor_io import DriveAction, Mode, Motion, State
from firmware_model.supervisor_triggers import BUS_CHECKS, DRIVE_CHECKS, ROBOT_CHECKS, SWITCHES, active_checks

ALL_ON = FailsafeConfig(encoder_timeout_s=0.05, heartbeat_timeout_s=0.35, drive_fault_check=True,
                        max_consecutive_overruns=3, battery_low_v=20.0, gcs_required=True,
                        gcs_timeout_s=3.0)
TRIGGERS = [f"{t}_{s}" for t in ("encoder_stale", "encoder_invalid", "heartbeat_lost", "drive_error",
                                 "drive_not_closed_loop") for s in ("left", "right")]
TRIGGERS += ["overruns", "battery_low", "gcs_lost"]
DISABLED = {
    "encoder_stale": {"encoder_timeout_s": None},
    "heartbeat_lost": {"heartbeat_timeout_s": None},
    "drive_error": {"drive_fault_check": False},
    "drive_not_closed_loop": {"drive_fault_check": False},
    "overruns": {"max_consecutive_overruns": None},
    "battery_low": {"battery_low_v": None},
    "gcs_lost": {"gcs_required": False},
}


def _arm_all_on(mode: Mode, config: FailsafeConfig = ALL_ON) -> tuple[Supervisor, float]:
    sup = Supervisor(config)
    sup.step(inp(T0, arm=True, mode=mode, gcs=T0))
    now = T0 + DT
    out = sup.step(armed_inp(now, gcs=now, guided=now))
    assert out.state is mode.state
    return sup, now


@pytest.mark.parametrize("name", TRIGGERS)
@pytest.mark.parametrize("mode", [Mode.HOLD, Mode.AUTO, Mode.GUIDED])
def test_armed_trigger_enters_failsafe_hold(name, mode):
    sup, now = _arm_all_on(mode)
    out = sup.step(_bad(name, now + DT))
    assert transitions(out.events) == [(mode.state, State.FAILSAFE)]
    assert out.triggers == (name,) and out.events[0].triggers == (name,)
    assert out.events[0].reason.endswith("(action hold)")
    assert (out.drive_action, out.motion) == (DriveAction.STREAM, Motion.DECELERATE)


@pytest.mark.parametrize("name", TRIGGERS)
def test_healthy_input_raises_no_trigger_and_bad_input_raises_only_its_own(name):
    sup, now = _arm_all_on(Mode.AUTO)
    assert sup.step(armed_inp(now + DT, gcs=now, guided=now)).triggers == ()
    assert sup.step(_bad(name, now + 2 * DT)).triggers == (name,)


@pytest.mark.parametrize("name", [n for n in TRIGGERS if not n.startswith("encoder_invalid")])
def test_disabled_trigger_does_not_fire(name):
    off = DISABLED[name.removesuffix("_left").removesuffix("_right")]
    cfg = dataclasses.replace(ALL_ON, **off)
    sup, now = _arm_all_on(Mode.AUTO, cfg)
    out = sup.step(_bad(name, now + DT))
    assert out.state is State.AUTO and out.triggers == ()


def test_trigger_limits_are_strict_at_boundary():
    # Ages exactly equal to the timeouts and overruns equal to the max are still healthy. Limits
    # and times are exact binary floats (128 - 0.0625 etc.), so each age is exactly its limit.
    cfg = dataclasses.replace(ALL_ON, encoder_timeout_s=0.0625, heartbeat_timeout_s=0.375, gcs_timeout_s=3.0)
    sup = Supervisor(cfg)
    sup.step(inp(127.5, arm=True, gcs=127.5))
    assert sup.step(inp(127.75, (closed(127.75, 127.5), closed(127.75, 127.5)), gcs=127.75)).state is State.HOLD
    t = 128.0
    fb = dataclasses.replace(closed(t, 127.5), encoder_time_s=t - 0.0625, heartbeat_time_s=t - 0.375,
                             bus_voltage_v=20.0)
    out = sup.step(inp(t, (fb, fb), overruns=3, gcs=t - 3.0))
    assert out.state is State.HOLD and out.triggers == ()


@pytest.mark.parametrize(("action", "state", "drive_action"), [
    ("disarm", State.DISARMED, DriveAction.DISARM),
    ("estop", State.ESTOP, DriveAction.ESTOP),
])
def test_failsafe_action_other_than_hold(action, state, drive_action):
    sup, now = arm(FailsafeConfig(failsafe_action=action), mode=Mode.AUTO)
    out = sup.step(_bad("heartbeat_lost_left", now + DT))
    assert transitions(out.events) == [(State.AUTO, state)]
    assert (out.drive_action, out.motion) == (drive_action, Motion.NONE)
    assert out.events[0].reason.endswith(f"(action {action})")


def test_now_nan_while_armed_reads_as_stale_and_fails_safe():
    sup, now = arm(mode=Mode.AUTO)
    fb = closed(now, T0)
    out = sup.step(inp(math.nan, (fb, fb)))
    assert out.state is State.FAILSAFE
    assert {"heartbeat_lost_left", "encoder_stale_right"} <= set(out.triggers)


def test_heartbeat_time_nan_reads_as_lost():
    sup, now = arm(mode=Mode.AUTO)
    t = now + DT
    bad = dataclasses.replace(closed(t, T0), heartbeat_time_s=math.nan)
    assert "heartbeat_lost_left" in sup.step(inp(t, (bad, closed(t, T0)))).triggers


def test_battery_voltage_nan_reads_as_low():
    sup, now = arm(FailsafeConfig(battery_low_v=20.0), mode=Mode.AUTO)
    t = now + DT
    bad = dataclasses.replace(closed(t, T0), bus_voltage_v=math.nan)
    assert sup.step(inp(t, (bad, closed(t, T0)))).triggers == ("battery_low",)


def test_a_figure_over_its_limit_is_printed_with_the_digits_that_show_it_over() -> None:
    from firmware_model.supervisor_triggers import beyond

    assert beyond(0.3504, 0.35) == "0.3504"  # "0.350" would read as the limit itself
    assert beyond(0.400, 0.35) == "0.400"  # three decimals at least
    assert beyond(0.5, 0.5 - 1e-9, equal_counts=True) == "0.500"  # a >= check: reaching it is enough
    assert beyond(19.996, 20.0, below=True, decimals=2) == "19.996"  # "20.00" would not read as under 20
    assert beyond(float("nan"), 0.1) == "nan"


def test_switches_name_only_rows_of_the_trigger_tables():
    # A misspelt name in SWITCHES would leave its check always on: every name must be a table row.
    rows = {name for name, _ in (*DRIVE_CHECKS, *BUS_CHECKS, *ROBOT_CHECKS)}
    assert set(SWITCHES) <= rows


@pytest.mark.parametrize("name", sorted(DISABLED))
def test_active_checks_leave_out_exactly_what_a_setting_switches_off(name):
    cfg = dataclasses.replace(ALL_ON, **DISABLED[name])
    off = {n for n, switch in SWITCHES.items() if not switch(cfg)}
    active = active_checks(cfg)
    kept = {n for n, _ in (*active.drive, *active.bus, *active.robot)}
    every = {n for n, _ in (*DRIVE_CHECKS, *BUS_CHECKS, *ROBOT_CHECKS)}
    assert name in off and kept == every - off


def test_reconfigure_switches_a_trigger_off_and_back_on():
    sup, now = _arm_all_on(Mode.AUTO)
    sup.reconfigure(dataclasses.replace(ALL_ON, battery_low_v=None))
    assert sup.step(_bad("battery_low", now + DT)).triggers == ()
    sup.reconfigure(ALL_ON)
    assert sup.step(_bad("battery_low", now + 2 * DT)).triggers == ("battery_low",)
