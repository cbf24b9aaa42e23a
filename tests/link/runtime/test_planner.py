"""Missions planned off the cycle: the request returns at once, the plan arrives between cycles."""

from __future__ import annotations

import sys
import time

from firmware_model.switch_in import PlannedMission
from link.runtime.parts import build_loop, load_reference
from link.runtime.planner import PLANNING_SWITCH_INTERVAL_S, MissionPlanner
from link.runtime.runtime_config import load_config


def _loop():  # type: ignore[no-untyped-def]
    config = load_config(None, ["controller.period_s=0.01"])
    return build_loop(config, load_reference(config))


def _long_mission() -> tuple[tuple[float, float], ...]:
    # A zigzag of 40 legs of about 10 m: 400 m, over 100,000 steps at 0.3 m/s and T = 0.01 s.
    return tuple((2.0 * i, 10.0 if i % 2 else -10.0) for i in range(1, 41))


def test_a_long_mission_is_planned_in_the_background_and_handed_over_once() -> None:
    loop = _loop()
    planner = MissionPlanner(loop, background=True)
    before = sys.getswitchinterval()
    try:
        t0 = time.perf_counter()
        planner.request(_long_mission())
        requested_in = time.perf_counter() - t0
        assert planner.busy and planner.poll() is None
        assert abs(sys.getswitchinterval() - PLANNING_SWITCH_INTERVAL_S) < 1e-6  # stored in microseconds
        deadline = time.monotonic() + 60
        result = None
        while result is None and time.monotonic() < deadline:
            time.sleep(0.01)
            result = planner.poll()
        assert isinstance(result, PlannedMission) and result.mission.reference.n_steps > 100_000
        assert planner.poll() is None  # handed over once
        assert sys.getswitchinterval() == before
        # The request itself did no planning (a 180,000-step plan takes about a second here).
        assert requested_in < 0.1
    finally:
        planner.close()
    assert sys.getswitchinterval() == before


def test_in_lockstep_the_plan_is_ready_at_the_next_poll_and_a_bad_one_says_why() -> None:
    loop = _loop()
    planner = MissionPlanner(loop, background=False)
    planner.request(((1.0, 0.0), (1.0, 1.0)))
    assert isinstance(planner.poll(), PlannedMission)
    planner.request(((float("nan"), 0.0),))
    reason = planner.poll()
    assert isinstance(reason, str) and "finite" in reason
    planner.close()


def test_a_newer_request_supersedes_one_still_being_planned() -> None:
    loop = _loop()
    planner = MissionPlanner(loop, background=True)
    try:
        planner.request(_long_mission())
        planner.request(((1.0, 0.0),))
        deadline = time.monotonic() + 60
        result = None
        while result is None and time.monotonic() < deadline:
            time.sleep(0.01)
            result = planner.poll()
        assert isinstance(result, PlannedMission) and result.mission.waypoints == ((1.0, 0.0),)
        assert planner.superseded == 1
    finally:
        planner.close()
