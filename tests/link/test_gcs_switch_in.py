"""A mission or a gain change from a ground station is switched in at O(1), whatever the reference's length.

The deployed bridge with its worker beside the loop (``background_planning``,
as a wall-clock run has it), the real loop on the exact plant, stepped one
cycle at a time (``gcs_rig.Rig``), in a process of its own
(``gcs_switch_in_run.py``, once for both tests). Cost is counted in function calls made in the
loop's thread (``gcs_rig.calls_in``), not timed: what the controller
derives from a whole reference (time scaling's rate caps) makes at least one
call per sample, so a cycle that derived it for a 30,000-step mission would
make over 30,000 calls; a cycle that switches it in makes what any cycle
makes (a few hundred, a few thousand with a PARAM_VALUE or a STATUSTEXT to
pack). Before: the mission's first cycle took 0.239 s, and each gain write
16-18 ms at T = 10 ms.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_gcs_switch_in")

#: Any cycle's calls stay below this; a cycle deriving the rate caps of a 30,000-step reference is above it.
CYCLE_CALLS_MAX = 10_000
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def scenarios() -> dict[str, dict[str, Any]]:
    """Both scenarios, from one run of the script: the gain change is made on the survey once it is in AUTO.

    (Run once for both tests: each took a process planning the same 70,000-step survey.)
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(HERE / "gcs_switch_in_run.py")], capture_output=True,
                          text=True, timeout=240, env=env, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, dict[str, Any]] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def test_a_survey_uploaded_in_auto_is_installed_and_followed_without_an_o_of_n_cycle(
        scenarios: dict[str, dict[str, Any]]) -> None:
    got = scenarios["survey"]
    assert got["n_steps"] > 3 * CYCLE_CALLS_MAX
    assert max(got["calls"]) < CYCLE_CALLS_MAX, max(got["calls"])
    assert got["state"] == "AUTO"


def test_a_gain_change_on_a_long_mission_is_switched_in_without_an_o_of_n_cycle_and_keeps_the_clock(
        scenarios: dict[str, dict[str, Any]]) -> None:
    got = scenarios["gains"]
    assert max(got["calls"]) < CYCLE_CALLS_MAX, max(got["calls"])
    # The new controller continued the old one's reference clock at its rate, as the old one left it at its
    # last cycle (the clock still ramps up towards the path's pace: how many cycles the build on the worker
    # takes moves the rate, not the continuity; the new gains' first cycle moves it by a few hundredths,
    # measured up to 0.053). A restart from rest (before) set the rate to 0.
    assert got["rate_old"] > 0.5
    assert got["rate_new"] == pytest.approx(got["rate_old"], abs=0.15)
    assert got["last_param"] == "CTL_POLE_C1"
