"""Supervisor: ``pose_source_stale`` (``[failsafe] pose_timeout_s``), the external pose sources' failsafe."""

from __future__ import annotations

import dataclasses

from fm_supervisor import DT, T0, arm, armed_inp, transitions

from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.supervisor_io import Mode, State
from firmware_model.supervisor_triggers import failsafe_triggers

POSE_1S = FailsafeConfig(pose_timeout_s=1.0)


def test_a_pose_older_than_the_timeout_triggers_pose_source_stale_and_one_at_the_limit_does_not() -> None:
    now = T0 + 10.0
    at_limit = dataclasses.replace(armed_inp(now), pose_time_s=now - 1.0)       # 1.0 s old: not beyond 1.0 s
    beyond = dataclasses.replace(armed_inp(now), pose_time_s=now - 1.0 - DT)    # one period more
    assert [n for n, _ in failsafe_triggers(POSE_1S, at_limit, require_closed_loop=True)] == []
    ((name, detail),) = failsafe_triggers(POSE_1S, beyond, require_closed_loop=True)
    assert name == "pose_source_stale" and "over the 1 s limit" in detail


def test_pose_source_stale_waits_for_the_first_pose_and_is_off_by_default() -> None:
    now = T0 + 10.0
    never = armed_inp(now)                                                      # pose_time_s None: none yet
    old = dataclasses.replace(armed_inp(now), pose_time_s=T0)
    assert failsafe_triggers(POSE_1S, never, require_closed_loop=True) == []
    assert failsafe_triggers(FailsafeConfig(), old, require_closed_loop=True) == []


def test_armed_in_auto_a_source_gone_quiet_enters_failsafe_named_pose_source_stale() -> None:
    sup, now = arm(POSE_1S, Mode.AUTO)
    assert sup.step(dataclasses.replace(armed_inp(now + DT), pose_time_s=now)).state is State.AUTO
    out = sup.step(dataclasses.replace(armed_inp(now + 2.0), pose_time_s=now))  # 2 s since the last pose
    assert transitions(out.events) == [(State.AUTO, State.FAILSAFE)]
    assert out.triggers == ("pose_source_stale",)
