"""A ground station's parameter changes: the new parts built off the cycle, switched in between cycles.

The endpoint validates each PARAM_SET against its section and stores it
(:class:`~link.mavlink.SectionStore`) as it is handled; what the loop makes of
the new sections (a controller built from the new gains, what it derives from
the whole reference: time scaling's rate caps, 16-18 ms at T = 10 ms on a
20 s figure-eight, which once made every gain write an overrun) is built on
the :class:`~link.runtime.offcycle.OffCycle` worker
(:meth:`firmware_model.loop.FirmwareLoop.reconfiguration_job`) and switched
in between two cycles at O(1) (:meth:`~firmware_model.loop.FirmwareLoop.switch_in`).
In lockstep it is built at once and switched in before the next step, as a
change always was.

At most one build runs; changes that come meanwhile are built next, from the
newest sections, so a flood of writes costs one build at a time and every
build finished is switched in (a flood never starves the loop of its newest
gains). Beside the loop, the next build starts no sooner than
:data:`BUILD_GAP_S` after the last one was switched in: built back to back, a
PARAM_SET flood at 500/s made 407 builds in 10 s, a worker busy the whole
flood beside the loop's thread. A build made for a reference the loop no
longer follows (a mission was installed meanwhile) is made again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from firmware_model.loop import FirmwareLoop
from firmware_model.switch_in import Reconfiguration
from link.runtime.offcycle import OffCycle, Ticket

#: Beside the loop: the least time from one build's switch-in to the next build's start (s).
BUILD_GAP_S = 0.25


class ParameterSwitch:
    """Builds the loop's parts for new configuration sections off the cycle; switches them in.

    Parameters
    ----------
    loop
        The firmware loop.
    offcycle
        The worker the parts are built on.
    """

    def __init__(self, loop: FirmwareLoop, offcycle: OffCycle, *, gap_s: float = BUILD_GAP_S) -> None:
        self.loop = loop
        self._off = offcycle
        self._gap_s = gap_s if offcycle.background else 0.0
        self._next_start_s = -math.inf
        self._ticket: Ticket[Reconfiguration] | None = None
        self._building: tuple[int, Mapping[str, Any]] | None = None
        self._wanted: tuple[int, Mapping[str, Any]] | None = None
        #: Builds started, switched in, made again (a mission came meanwhile), failed.
        self.builds = 0
        self.switched_in = 0
        self.rebuilt = 0
        self.failed = 0

    @property
    def pending(self) -> bool:
        """A build runs or waits."""
        return self._ticket is not None or self._wanted is not None

    def request(self, sections: Mapping[str, Any], generation: int, now_s: float) -> None:
        """New ``sections`` (the store's ``generation``) to build and switch in (call between cycles)."""
        self._wanted = (generation, sections)
        self._next(now_s)

    def _start(self) -> None:
        assert self._wanted is not None
        self._building, self._wanted = self._wanted, None
        self.builds += 1
        self._ticket = self._off.submit(self.loop.reconfiguration_job(self._building[1]))

    def poll(self, now_s: float) -> tuple[int, Reconfiguration | str] | None:
        """Between two cycles: switch in a finished build; ``(generation, what was switched in)``, or
        ``(generation, why it failed)``, or ``None`` when nothing finished (a build waiting for its gap
        may start)."""
        ticket = self._ticket
        if ticket is None:
            self._next(now_s)
            return None
        if not ticket.done():
            return None
        assert self._building is not None
        generation, sections = self._building
        self._ticket = None
        built = ticket.result()
        self._next_start_s = now_s + self._gap_s
        if isinstance(built, str):
            self.failed += 1
            self._next(now_s)
            return generation, built
        if not self.loop.switch_in(built):
            self.rebuilt += 1  # built for the reference followed before a mission came: again, newest first
            if self._wanted is None:
                self._wanted = (generation, sections)
            self._start()
            return None
        self.switched_in += 1
        self._next(now_s)
        return generation, built

    def _next(self, now_s: float) -> None:
        if self._wanted is not None and self._ticket is None and now_s >= self._next_start_s:
            self._start()
