"""The ground station's mission, from upload to the loop: planned off the cycle, installed between cycles.

An uploaded mission (or a start from another item of it) is handed to the
:class:`~link.runtime.planner.MissionPlanner`; AUTO holds the robot still
until the plan is installed, between two cycles (in lockstep at once, so a
run stays repeatable). A plan the loop cannot follow is announced and the
robot held (HOLD), never sent off along what it followed before. Mission
indices the ground station sees count from the uploaded mission's item 1,
however far into it the run started.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from firmware_model.loop import FirmwareLoop
from link.mavlink import Severity, StatusEvent
from link.runtime.offcycle import OffCycle
from link.runtime.planner import MissionPlanner

Waypoints = tuple[tuple[float, float], ...]


class GcsMission:
    """The uploaded mission and the part of it the loop runs.

    Parameters
    ----------
    loop
        The firmware loop; its reference is replaced by the planned missions.
    announce
        Queues STATUSTEXTs (the endpoint's ``announce``).
    background_planning
        Plan in a thread (wall clock) or at once (lockstep); ignored when ``offcycle`` is given.
    offcycle
        The worker to plan on (the bridge's, shared with parameter changes).
    """

    def __init__(self, loop: FirmwareLoop, announce: Callable[[Iterable[StatusEvent]], None], *,
                 background_planning: bool, offcycle: OffCycle | None = None) -> None:
        self.loop = loop
        self._announce = announce
        self.planner = MissionPlanner(loop, background=background_planning, offcycle=offcycle)
        self._planning: Waypoints | None = None
        self._planning_offset = 0
        self._hold_next = False
        self._waypoints: Waypoints = ()
        #: Index, in the uploaded mission, of the loop's mission's first waypoint.
        self.offset = 0

    def uploaded(self, waypoints: Waypoints) -> None:
        """A new mission came (empty: cleared); it is planned from its first waypoint."""
        self._waypoints, self.offset = waypoints, 0
        self._plan(waypoints, 0)

    def run_from(self, first_index: int, last_index: int | None) -> str | None:
        """Make waypoint ``first_index`` (to ``last_index``) of the uploaded mission the one to run.

        The loop follows its mission as one smooth path from where the robot
        is, so the bridge hands it the rest of the uploaded waypoints and
        counts its indices from ``first_index`` on. In AUTO the new path
        starts at once; otherwise it is what AUTO runs. Returns why not, or
        ``None``.
        """
        loop = self.loop
        waypoints = self._waypoints or (loop.mission.waypoints if loop.mission is not None else ())
        if not waypoints or not 0 <= first_index < len(waypoints):
            return "no mission uploaded" if not waypoints else "no such mission item"
        end = len(waypoints) if last_index is None else last_index + 1
        self._waypoints = tuple(waypoints)
        self._plan(tuple(waypoints[first_index:end]), first_index)
        return None

    def poll(self) -> None:
        """Between two cycles: install a plan that has finished since the last cycle."""
        if self._planning is not None:
            self._install_planned()

    def take_hold(self) -> bool:
        """A refused plan asks for HOLD, once."""
        hold, self._hold_next = self._hold_next, False
        return hold

    def indices(self) -> tuple[int | None, int | None]:
        """(current, reached) waypoint indices of the uploaded mission, counting from its item 1."""
        loop, offset = self.loop, self.offset
        if not loop.has_mission:
            return None, None
        current, reached = loop.mission_index, loop.mission_reached_index
        if current is None:
            return (offset if offset else None), None
        return current + offset, (reached + offset if reached is not None else None)

    def close(self) -> None:
        """Stop the planner."""
        self.planner.close()

    def _plan(self, waypoints: Waypoints, offset: int) -> None:
        """Plan a mission off the cycle; AUTO holds the robot still until it is installed."""
        if not waypoints:
            self.loop.install_mission(None)
            return
        self._planning, self._planning_offset = waypoints, offset
        self.loop.expect_mission()
        self.planner.request(waypoints)
        self._install_planned()  # in lockstep the plan is ready at once

    def _install_planned(self) -> None:
        """Install the mission the planner finished (at O(1)), or say why it was refused."""
        planned = self.planner.poll()
        if planned is None:
            return
        if not isinstance(planned, str) and not self.loop.fits(planned):
            # New gains or limits were switched in while it was planned: what the controller derives
            # from it is made again beside the loop, never in a cycle (AUTO holds still meanwhile).
            self.planner.prepare_again(planned.mission)
            return
        self._planning = None
        if isinstance(planned, str):
            # The robot held still while it was planned; it goes on holding (HOLD), never off along
            # whatever it followed before.
            self.loop.mission_refused()
            self._hold_next = True
            self._announce((StatusEvent(f"Mission not usable: {planned}", Severity.WARNING),))
            return
        self.loop.install_mission(planned)
        self.offset = self._planning_offset
