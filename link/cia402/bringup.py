"""Bringing one CiA 402 drive up: NMT pre-operational, its configuration by SDO, NMT start.

:func:`bringup_steps` is the plan for one node (the table below);
:class:`BringUp` walks it one step at a time without blocking: the caller
(:class:`~link.cia402.axis.Cia402Axis`) asks :meth:`BringUp.next_step`
whenever its SDO channel is free, sends what it gets, and reports each SDO
outcome with :meth:`BringUp.outcome`. The same walk runs before the loop in
wall time (``wait_ready``) and inside the first cycles in lockstep.

=====================================  ===========================================================
step                                   why
=====================================  ===========================================================
NMT enter pre-operational              SDO configuration with the PDOs stopped
0x6060 = 3                             profile velocity mode
0x1017 = heartbeat period (ms)         the heartbeat the loop watches
RPDO1, TPDO1, TPDO2 mapping            ``pdo_mapping = "sdo"`` only (:mod:`link.cia402.pdo`)
0x1400 sub 5 = RPDO deadline (ms)      the drive's comms watchdog, when ``rpdo_deadline_s`` is set
0x607F = max profile velocity          when ``max_profile_velocity_radps`` is set
NMT start                              PDOs on; the heartbeat then shows OPERATIONAL
=====================================  ===========================================================
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from link.cia402 import profile as p
from link.cia402.config import Cia402Setup
from link.cia402.pdo import LAYOUTS, mapping_writes
from link.cia402.sdo_channel import SdoOutcome, SdoRequest
from link.cia402.units import UnitError


@dataclass(frozen=True, slots=True)
class Step:
    """One step: an NMT command (sent, not awaited) or an SDO write (awaited)."""

    nmt: p.NmtCommand | None = None
    sdo: SdoRequest | None = None


def bringup_steps(cfg: Cia402Setup, wheel: int) -> tuple[Step, ...]:
    """The bring-up plan of drive ``wheel`` (0 left, 1 right); see the module docstring."""
    node_id = cfg.node_ids[wheel]
    steps = [Step(nmt=p.NmtCommand.ENTER_PRE_OPERATIONAL),
             Step(sdo=SdoRequest(p.MODES_OF_OPERATION, 0, struct.pack("<b", p.MODE_PROFILE_VELOCITY),
                                 "modes of operation = 3, profile velocity")),
             Step(sdo=SdoRequest(p.PRODUCER_HEARTBEAT_TIME, 0, struct.pack("<H", cfg.heartbeat_period_ms),
                                 f"producer heartbeat time = {cfg.heartbeat_period_ms} ms"))]
    if cfg.cia402.pdo_mapping == "sdo":
        steps += [Step(sdo=req) for layout in LAYOUTS for req in mapping_writes(layout, node_id)]
    if cfg.cia402.rpdo_deadline_s is not None:
        ms = max(1, round(cfg.cia402.rpdo_deadline_s * 1000.0))
        steps.append(Step(sdo=SdoRequest(p.RPDO1_COMM, 5, struct.pack("<H", ms), f"RPDO1 deadline = {ms} ms")))
    if cfg.cia402.max_profile_velocity_radps is not None:
        try:
            limit = abs(cfg.units(wheel).target_velocity(cfg.cia402.max_profile_velocity_radps))
        except UnitError:
            limit = 2**31 - 1
        steps.append(Step(sdo=SdoRequest(p.MAX_PROFILE_VELOCITY, 0, struct.pack("<L", limit),
                                         f"max profile velocity = {limit}")))
    steps.append(Step(nmt=p.NmtCommand.START))
    return tuple(steps)


class BringUp:
    """Where one node's bring-up stands (see the module docstring).

    Attributes
    ----------
    state
        ``"idle"`` (not started), ``"running"``, ``"done"`` (NMT start sent)
        or ``"failed"`` (an SDO write failed: ``error`` says which and why).
    runs
        Times the bring-up was started (a node brought up again after a
        reboot counts twice).
    """

    def __init__(self, steps: tuple[Step, ...]) -> None:
        self.steps = steps
        self.state = "idle"
        self.error = ""
        self.runs = 0
        self.started_s: float | None = None
        self.done_s: float | None = None
        self._i = 0
        self._waiting = False

    def begin(self, now_s: float) -> None:
        """Start (again) from the first step."""
        self.state = "running"
        self.error = ""
        self.runs += 1
        self.started_s = now_s
        self.done_s = None
        self._i = 0
        self._waiting = False

    def next_step(self, now_s: float) -> Step | None:
        """The next step to carry out, or ``None`` (waiting for an SDO outcome, or not running)."""
        if self.state != "running" or self._waiting:
            return None
        step = self.steps[self._i]
        self._i += 1
        if step.sdo is not None:
            self._waiting = True
        elif self._i == len(self.steps):
            self.state = "done"
            self.done_s = now_s
        return step

    def outcome(self, out: SdoOutcome) -> None:
        """The SDO write in flight ended."""
        if self.state != "running" or not self._waiting:
            return
        self._waiting = False
        if not out.ok:
            self.state = "failed"
            self.error = f"{out.request.describe()}: {out.detail}"

    def describe(self) -> str:
        """``"done"``, ``"running (step 4 of 27)"``, ``"failed: 0x6060:00 (...): aborted with 0x06090030"``."""
        if self.state == "running":
            return f"running (step {self._i} of {len(self.steps)})"
        if self.state == "failed":
            return f"failed: {self.error}"
        return self.state
