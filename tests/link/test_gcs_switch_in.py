"""A mission or a gain change from a ground station is switched in at O(1), whatever the reference's length.

The deployed bridge with its worker beside the loop (``background_planning``,
as a wall-clock run has it), the real loop on the exact plant, stepped one
cycle at a time (``gcs_rig.Rig``). Cost is counted in function calls made in
the loop's thread (``gcs_rig.calls_in``), not timed: what the controller
derives from a whole reference (time scaling's rate caps) makes at least one
call per sample, so a cycle that derived it for a 30,000-step mission would
make over 30,000 calls; a cycle that switches it in makes what any cycle
makes (a few hundred, a few thousand with a PARAM_VALUE or a STATUSTEXT to
pack). Before: the mission's first cycle took 0.239 s, and each gain write
16-18 ms at T = 10 ms.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from gcs_rig import Rig, calls_in, upload
from pymavlink.dialects.v20 import all as M

from firmware_model.supervisor_io import State

#: Any cycle's calls stay below this; a cycle deriving the rate caps of a 30,000-step reference is above it.
CYCLE_CALLS_MAX = 10_000


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig("controller.period_s=0.01", background_planning=True)
    r.step(2)
    r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    r.step(40)
    r.command(M.MAV_CMD_DO_SET_MODE, 1, 10)  # ArduRover AUTO
    r.step(20)
    assert r.loop.supervisor.state is State.AUTO
    yield r
    r.close()


def _steps_until(rig: Rig, done: object, *, after: int = 5) -> list[int]:
    """Calls per cycle until ``done()`` holds, and ``after`` cycles more (at most 60 s)."""
    calls: list[int] = []
    t0 = time.monotonic()
    while not done():  # type: ignore[operator]
        calls.append(calls_in(lambda: rig.step(1)))
        assert time.monotonic() - t0 < 60, "never switched in"
    return calls + [calls_in(lambda: rig.step(1)) for _ in range(after)]


def _survey(rig: Rig) -> None:
    # 8 legs of 20 m at 0.3 m/s, T = 0.01 s: about 8 x 20 / 0.3 / 0.01 = 53,000 steps
    upload(rig, [(20.0 if i % 2 else -20.0, 2.0 * i) for i in range(1, 9)])


def test_a_survey_uploaded_in_auto_is_installed_and_followed_without_an_o_of_n_cycle(rig: Rig) -> None:
    _survey(rig)
    calls = _steps_until(rig, lambda: rig.loop.mission is not None and not rig.loop.mission_pending)
    assert rig.loop.mission is not None and rig.loop.mission.reference.n_steps > 3 * CYCLE_CALLS_MAX
    assert max(calls) < CYCLE_CALLS_MAX, max(calls)
    assert rig.loop.supervisor.state is State.AUTO


def test_a_gain_change_on_a_long_mission_is_switched_in_without_an_o_of_n_cycle_and_keeps_the_clock(
        rig: Rig) -> None:
    _survey(rig)
    _steps_until(rig, lambda: rig.loop.mission is not None and not rig.loop.mission_pending, after=50)
    old = rig.loop.controller
    rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_POLE_C1", 0.71, M.MAV_PARAM_TYPE_REAL32))
    calls = _steps_until(rig, lambda: rig.loop.controller is not old, after=0)
    assert max(calls) < CYCLE_CALLS_MAX, max(calls)
    # The new controller continued the old one's reference clock at its rate, as the old one left it at its
    # last cycle (the clock still ramps up towards the path's pace: how many cycles the build on the worker
    # takes moves the rate, not the continuity). A restart from rest (before) set the rate to 0.
    rate_before = old._rate  # type: ignore[attr-defined]
    assert rate_before > 0.5
    assert rig.loop.controller._rate == pytest.approx(rate_before, abs=0.05)  # type: ignore[attr-defined]
    assert [p.param_id for p in rig.gcs.of_type("PARAM_VALUE")][-1] == "CTL_POLE_C1"
