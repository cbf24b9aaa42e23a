"""Supervisor: the external pose's triggers (pose_source_stale, pose_rejected), warning or hold, like the others."""

from __future__ import annotations

import dataclasses

from fm_supervisor import DT, T0, arm, armed_inp, inp, notes, transitions

from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.supervisor import Supervisor
from firmware_model.supervisor_io import DriveAction, Mode, Motion, State, SupervisorInput
from firmware_model.supervisor_triggers import failsafe_triggers, pose_warnings, prearm_failures

HOLD = FailsafeConfig(pose_action="hold")
CONTINUE = FailsafeConfig(pose_action="continue")


def _posed(base: SupervisorInput, *, pose_s: float | None, rejecting_s: float | None = None) -> SupervisorInput:
    return dataclasses.replace(base, pose_time_s=pose_s, pose_rejecting_since_s=rejecting_s)


def test_a_pose_older_than_the_timeout_is_stale_and_one_at_the_limit_is_not() -> None:
    now = T0 + 10.0
    limit = HOLD.pose_timeout_s
    assert limit is not None
    at_limit = _posed(armed_inp(now), pose_s=now - limit)
    past = _posed(armed_inp(now), pose_s=now - limit - 1e-3)
    assert failsafe_triggers(HOLD, at_limit, require_closed_loop=True) == []
    (name, detail), = failsafe_triggers(HOLD, past, require_closed_loop=True)
    assert name == "pose_source_stale" and "limit 1.0 s" in detail


def test_refused_for_longer_than_its_timeout_is_pose_rejected() -> None:
    now = T0 + 10.0
    rejecting = _posed(armed_inp(now), pose_s=now, rejecting_s=now - 2.001)   # limit 2 s
    assert [n for n, _ in failsafe_triggers(HOLD, rejecting, require_closed_loop=True)] == ["pose_rejected"]
    recent = _posed(armed_inp(now), pose_s=now, rejecting_s=now - 1.0)
    assert failsafe_triggers(HOLD, recent, require_closed_loop=True) == []


def test_without_fusion_and_switched_off_the_pose_triggers_never_fire() -> None:
    now = T0 + 100.0
    off = _posed(armed_inp(now), pose_s=None, rejecting_s=now - 50.0)   # pose_time_s None: fusion off
    assert failsafe_triggers(HOLD, off, require_closed_loop=True) == []
    disabled = FailsafeConfig(pose_action="hold", pose_timeout_s=None, pose_rejected_timeout_s=None)
    old = _posed(armed_inp(now), pose_s=now - 50.0, rejecting_s=now - 50.0)
    assert failsafe_triggers(disabled, old, require_closed_loop=True) == []


def test_hold_enters_failsafe_hold_even_when_the_failsafe_action_would_estop() -> None:
    cfg = dataclasses.replace(HOLD, failsafe_action="estop")
    sup, now = arm(cfg, Mode.AUTO)
    now += DT
    out = sup.step(_posed(armed_inp(now), pose_s=now - 1.5))
    assert transitions(out.events) == [(State.AUTO, State.FAILSAFE)]
    assert out.triggers == ("pose_source_stale",) and out.events[0].reason.endswith("(action hold)")
    assert (out.drive_action, out.motion) == (DriveAction.STREAM, Motion.DECELERATE)


def test_hold_with_a_drive_trigger_too_takes_the_configured_failsafe_action() -> None:
    cfg = dataclasses.replace(HOLD, failsafe_action="disarm")
    sup, now = arm(cfg, Mode.AUTO)
    now += DT
    both = _posed(armed_inp(now, overruns=4), pose_s=now - 1.5)
    out = sup.step(both)
    assert transitions(out.events) == [(State.AUTO, State.DISARMED)]
    assert set(out.triggers) == {"overruns", "pose_source_stale"}


def test_continue_warns_once_when_the_source_goes_and_once_when_it_comes_back_and_keeps_following() -> None:
    sup, now = arm(CONTINUE, Mode.AUTO)
    said: list[str] = []
    for k in range(1, 6):   # stale from k = 1 on
        now += DT
        out = sup.step(_posed(armed_inp(now), pose_s=now - 1.5))
        said += notes(out.events)
        assert out.state is State.AUTO and out.motion is Motion.FOLLOW and out.triggers == ()
        if k == 1:
            assert out.events[0].triggers == ("pose_source_stale",)
    now += DT
    out = sup.step(_posed(armed_inp(now), pose_s=now))
    said += notes(out.events)
    assert len(said) == 2 and "continuing on wheel odometry" in said[0] and "cleared" in said[1]
    assert out.state is State.AUTO


def test_continue_warnings_are_no_failsafe_and_no_prearm_failure_while_hold_refuses_arming() -> None:
    now = T0 + 5.0
    stale = _posed(inp(now), pose_s=now - 1.5)
    assert prearm_failures(CONTINUE, stale) == []
    assert [n for n, _ in pose_warnings(CONTINUE, stale)] == ["pose_source_stale"]
    assert pose_warnings(HOLD, stale) == []
    assert any("no external pose" in r for r in prearm_failures(HOLD, stale))
    sup = Supervisor(HOLD)
    out = sup.step(dataclasses.replace(stale, requests=dataclasses.replace(stale.requests, arm=True)))
    assert out.state is State.DISARMED and any("arming refused" in r for r in notes(out.events))
