"""A ground station, the deployed bridge, the real loop and the exact plant, stepped one cycle at a time.

The deployed bridge (``link.runtime.gcs``) with the real loop and supervisor
on the exact plant (``hil_sim.plants.IdealPlant``), in the runner's order of
calls per cycle, and a loopback pymavlink ground station; shared by the
bridge's tests.
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable
from dataclasses import replace
from types import FrameType
from typing import Any

from mavproxy_util import LoopbackGcs
from pymavlink.dialects.v20 import all as M

from firmware_model.loop import LoopInputs
from hil_sim.plants import IdealPlant
from hil_sim.run_config import load_config
from link.runtime.gcs import GcsBridge
from link.runtime.parts import build_loop, load_reference, start_pose


class Rig:
    """Ground station, bridge, loop and plant, one cycle per :meth:`step` as the runner orders them."""

    def __init__(self, *overrides: str, background_planning: bool = False,
                 on_cost: Callable[[float], None] | None = None) -> None:
        self.gcs = LoopbackGcs()
        self.config = load_config(None, [f'mavlink.url="{self.gcs.url}"', *overrides])
        self.loop = build_loop(self.config, load_reference(self.config))
        # Stepped in simulated time: missions planned at once, as in lockstep (the default of a wall run
        # is a worker thread; see the test of that below).
        self.bridge = GcsBridge.open(self.config, self.loop, wall_clock=lambda: 1.7e9 + self.now_s,
                                     background_planning=background_planning, on_cost=on_cost)
        self.plant = IdealPlant(self.config.robot, start_pose(self.config, self.loop.reference))
        self.now_s = 100.0  # nothing may depend on time starting at 0
        self.volts: float | None = None

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            fb = self.plant.sense(self.now_s)
            if self.volts is not None:
                fb = (replace(fb[0], bus_voltage_v=self.volts), fb[1])
            requests = self.bridge.before_step(self.now_s)
            out = self.loop.step(LoopInputs(self.now_s, fb, 0, self.bridge.gcs_heartbeat_time_s,
                                            self.bridge.guided_time_s, requests, self.bridge.guided))
            self.bridge.after_step(out, fb)
            self.plant.act(self.now_s, out.drive_action, out.wheel_cmd_radps)
            self.now_s += self.config.controller.period_s
            self.gcs.poll()

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.gcs.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def last(self, kind: str) -> Any:
        got = self.gcs.of_type(kind)
        return got[-1] if got else None

    def close(self) -> None:
        self.bridge.close()
        self.gcs.close()


def calls_in(work: Callable[[], None]) -> int:
    """Python and C function calls ``work`` makes in this thread: a cost measure free of the clock.

    (A worker thread's calls are not seen: ``sys.setprofile`` is this thread's.)
    The garbage collector is off while ``work`` runs, after a collection:
    finalizers of earlier tests' objects are not ``work``'s calls. (This count
    once never returned in a test process that had timed a sweep run out: the
    run's deadline left CPython 3.11's pending-exception flag set, see
    :mod:`hil_sim.sweep.task`; the test in ``test_sweep_run.py`` guards it.)
    """
    count = 0

    def seen(_frame: FrameType, event: str, _arg: Any) -> None:
        nonlocal count
        if event in ("call", "c_call"):
            count += 1

    gc.collect()
    gc.disable()
    sys.setprofile(seen)
    try:
        work()
    finally:
        sys.setprofile(None)
        gc.enable()
    return count


def upload(rig: Rig, points: list[tuple[float, float]]) -> None:
    """Upload a mission of ``points`` (home at the origin first), stepping the rig until it is acknowledged."""
    origin = rig.bridge.endpoint.origin
    rig.gcs.send(M.MAVLink_mission_count_message(1, 1, len(points) + 1, 0))
    for seq, (north, east) in enumerate([(0.0, 0.0), *points]):
        for _ in range(5):
            rig.step(1)
            if rig.gcs.of_type("MISSION_REQUEST_INT") and rig.gcs.of_type("MISSION_REQUEST_INT")[-1].seq == seq:
                break
        lat, lon = origin.to_global(north, east)
        rig.gcs.send(M.MAVLink_mission_item_int_message(
            1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, int(seq == 0), 1, 0, 0, 0, 0,
            int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, 0))
    rig.step(2)
    assert rig.last("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
