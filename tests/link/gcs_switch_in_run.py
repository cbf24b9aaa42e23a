"""The switch-in scenarios of ``test_gcs_switch_in.py``, run in a process of their own.

``python gcs_switch_in_run.py`` prints one JSON object: for the survey and
for the gain change made on it after, the function calls of each cycle in the
loop's thread until the mission (the new controller) was switched in, and
what the tests check besides. Its
own process: the count is made with ``sys.setprofile`` in a rig whose
worker thread plans beside the loop, which nothing else in the process
may share (in the suite's process, after the bench's tests, one such
cycle once never returned).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from gcs_rig import Rig, calls_in, upload
from pymavlink.dialects.v20 import all as M

from firmware_model.supervisor_io import State


def _rig() -> Rig:
    r = Rig("controller.period_s=0.01", background_planning=True)
    r.step(2)
    r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    r.step(40)
    r.command(M.MAV_CMD_DO_SET_MODE, 1, 10)  # ArduRover AUTO
    r.step(20)
    assert r.loop.supervisor.state is State.AUTO
    return r


def _steps_until(rig: Rig, done: Any, *, after: int = 5) -> list[int]:
    """Calls per cycle until ``done()`` holds, and ``after`` cycles more (at most 60 s)."""
    calls: list[int] = []
    t0 = time.monotonic()
    while not done():
        calls.append(calls_in(lambda: rig.step(1)))
        if time.monotonic() - t0 > 60:
            raise SystemExit("never switched in")
        # Paced at the period (not counted), as a wall-clock loop sleeps between its cycles: stepped back
        # to back, the loop thread held the interpreter against the worker planning beside it.
        time.sleep(0.01)
    return calls + [calls_in(lambda: rig.step(1)) for _ in range(after)]


def _survey(rig: Rig) -> None:
    # 8 legs of 20 m at 0.3 m/s, T = 0.01 s: about 8 x 20 / 0.3 / 0.01 = 53,000 steps
    upload(rig, [(20.0 if i % 2 else -20.0, 2.0 * i) for i in range(1, 9)])


def survey_then_gains() -> dict[str, Any]:
    """The survey switched in (``survey``), then a gain change on it (``gains``): one rig, one planning.

    The gain change needs the long mission in AUTO, which is the survey's
    scenario to its end: both are read from the one run.
    """
    rig = _rig()
    try:
        _survey(rig)
        calls = _steps_until(rig, lambda: rig.loop.mission is not None and not rig.loop.mission_pending, after=50)
        mission = rig.loop.mission
        survey = {"calls": calls, "n_steps": mission.reference.n_steps if mission is not None else 0,
                  "state": rig.loop.supervisor.state.value}
        old = rig.loop.controller
        rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_POLE_C1", 0.71, M.MAV_PARAM_TYPE_REAL32))
        calls = _steps_until(rig, lambda: rig.loop.controller is not old, after=0)
        # The old controller's clock rate as it left it at its last cycle, and the new one's.
        gains = {"calls": calls, "rate_old": old._rate, "rate_new": rig.loop.controller._rate,  # type: ignore[attr-defined]
                 "last_param": [p.param_id for p in rig.gcs.of_type("PARAM_VALUE")][-1]}
        return {"survey": survey, "gains": gains}
    finally:
        rig.close()


if __name__ == "__main__":
    sys.stdout.write(json.dumps(survey_then_gains()) + "\n")
