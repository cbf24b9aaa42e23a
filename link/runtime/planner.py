"""Missions planned off the cycle and switched in between two cycles.

Building a mission's reference costs time that grows with the mission (a
long path at period T is many samples), and so does what the controller
derives from it before its first step on it (time scaling's rate caps:
0.24 s for a 160,000-step survey, once a 239 ms cycle with four skipped slots
and both drives' watchdogs tripped): never inside a cycle of a loop with a
deadline. :class:`MissionPlanner` takes the robot's position between two
cycles, plans *and prepares* on the :class:`~link.runtime.offcycle.OffCycle`
worker, and hands the finished :class:`~firmware_model.switch_in.PlannedMission`
over at the first cycle after it is ready, to be installed at O(1); the loop
keeps following what it had meanwhile. In simulated time (lockstep) it plans
at once, so a run stays bit-for-bit repeatable.
"""

from __future__ import annotations

from collections.abc import Callable

from firmware_model.loop import FirmwareLoop
from firmware_model.missions import Mission
from firmware_model.switch_in import PlannedMission
from link.runtime.offcycle import WORKING_SWITCH_INTERVAL_S, OffCycle, Ticket

Planned = PlannedMission | str
"""A finished plan: the mission prepared for the loop's controller, or why it could not be built."""

#: The interpreter's thread switch interval while a plan is being made (s): the worker's.
PLANNING_SWITCH_INTERVAL_S = WORKING_SWITCH_INTERVAL_S


class MissionPlanner:
    """Plans the missions of ``loop`` off its cycle.

    Parameters
    ----------
    loop
        The firmware loop (its pose is read, and its planner called, by this object).
    background
        Plan in a worker thread (wall time); False: plan at once (lockstep).
        Ignored when ``offcycle`` is given.
    offcycle
        The worker to plan on (shared with the parameter changes); default: one of its own.
    """

    def __init__(self, loop: FirmwareLoop, *, background: bool, offcycle: OffCycle | None = None) -> None:
        self.loop = loop
        self._own = offcycle is None
        self._off = offcycle if offcycle is not None else OffCycle(background=background)
        self._ticket: Ticket[Planned] | None = None
        self.requests = 0
        self.superseded = 0

    @property
    def busy(self) -> bool:
        """A plan is being made."""
        return self._ticket is not None and not self._ticket.done()

    def request(self, waypoints: tuple[tuple[float, float], ...]) -> None:
        """Plan a mission through ``waypoints`` from where the robot is now (call between cycles).

        A newer request supersedes one still being planned (its result is dropped).
        """
        self.requests += 1
        self._submit(self.loop.mission_job(waypoints))

    def prepare_again(self, mission: Mission) -> None:
        """Prepare a planned mission for the loop's controller again (it was replaced while it was planned)."""
        self._submit(self.loop.preparation_job(mission))

    def _submit(self, job: Callable[[], Planned]) -> None:
        if self._ticket is not None and not self._ticket.done():
            self.superseded += 1
            self._ticket.cancel()
        self._ticket = self._off.submit(job)

    def poll(self) -> Planned | None:
        """The plan finished since the last call (call between cycles), or ``None``."""
        ticket = self._ticket
        if ticket is None or not ticket.done():
            return None
        self._ticket = None
        return ticket.result()

    def close(self) -> None:
        """Stop its own worker (a plan in progress is abandoned)."""
        if self._own:
            self._off.close()
