"""The drive families the bench emulates: for each, its emulated drives and what the harness reads of them.

``[drives] protocol`` picks the robot's drive port
(:func:`link.runtime.drive_port.open_drive_port`) and, here, the drives the
bench puts on the other end of the bus: :func:`family` returns the
:class:`DriveFamily` of a configuration, whose parts the plants
(:mod:`hil_sim.plants`), the emulator process (:mod:`hil_sim.emulator_process`)
and the campaign's witnessed plant use, so none of them names a family. Each
family's emulator module is imported only when that family is asked for.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import can

from hil_sim.emulator import EmulatorNode
from hil_sim.emulator.core import FrameHook
from hil_sim.faults import ODRIVE_WIRE, WireFamily
from link.errors import DecodeError
from link.runtime.drive_port import FamilyUnavailable

if TYPE_CHECKING:
    from hil_sim.emulator.cia402.emulator import Cia402Emulator
    from hil_sim.run_config import RunConfig

__all__ = ["FAMILIES", "DriveFamily", "EmulatedDrives", "family"]

Pose = tuple[float, float, float]


class EmulatedDrives(Protocol):
    """What the bench needs of two emulated drives and the robot they move, whatever their family."""

    frame_hook: FrameHook | None

    @property
    def time_s(self) -> float:
        """The emulator's time."""

    @property
    def pose(self) -> Pose:
        """The robot's true pose now."""

    @property
    def wheel_speeds_radps(self) -> tuple[float, float]:
        """The true (left, right) wheel speeds now."""

    def advance(self, t_s: float) -> None:
        """Lockstep: handle what waits on the bus, then simulate up to ``t_s``."""

    def run_realtime(self, stop_event: threading.Event, clock: Callable[[], float] = ..., *,
                     duration_s: float | None = None, max_wait_s: float = ...) -> None:
        """Wall time: run on ``clock`` until stopped."""

    def summary(self) -> dict[str, object]:
        """The counters for the run report."""


@dataclass(frozen=True, slots=True)
class DriveFamily:
    """One drive family as the bench emulates it.

    Attributes
    ----------
    name
        ``[drives] protocol``.
    make
        Builds the emulated drives on a bus: ``make(bus, config, start_pose, frame_hook)``.
    settles
        The robot's port needs the emulator advanced within its cycle (the port's
        ``settle`` hook, lockstep): the drives answer the master's SYNC and SDO.
    sample_truth
        ``(emulator, record)``: have ``record(t_s)`` called regularly (about every 10 ms), for the bench's
        truth (where the robot really was): at each encoder frame an ODrive streams; on a clock of the
        emulator's for CiA 402 drives, which send theirs only when the master asks.
    reports_received
        ``(emulator, msg)``: a received frame the emulator handles and reports to its frame hook.
    command_intervals
        The intervals between setpoints as each drive received them (left, right), where the emulator
        measures them.
    watchdog_trips
        The drives' comms watchdog expiries (ODrive watchdog, CiA 402 RPDO deadline).
    wire
        Its frames, for the fault injection that imitates other nodes (:class:`hil_sim.faults.WireFamily`).
    describe
        The line ``difftrack emulator`` says once the drives are on the bus.
    measures_delay
        The sample-to-actuation delay can be measured from the two logs (:mod:`hil_sim.latency_probe`).
    """

    name: str
    make: Callable[[can.BusABC, RunConfig, Pose, FrameHook | None], EmulatedDrives]
    settles: bool
    sample_truth: Callable[[EmulatedDrives, Callable[[float], None]], None]
    reports_received: Callable[[EmulatedDrives, can.Message], bool]
    command_intervals: Callable[[EmulatedDrives], list[list[float]] | None]
    watchdog_trips: Callable[[EmulatedDrives], int]
    wire: Callable[[RunConfig], WireFamily]
    describe: Callable[[RunConfig], str]
    measures_delay: bool


# ---------------------------------------------------------------------- ODrive CANSimple

def _odrive_make(bus: can.BusABC, config: RunConfig, start: Pose, hook: FrameHook | None) -> EmulatedDrives:
    return EmulatorNode(bus, config.emulator, config.drives, config.robot, config.seed, fault_cfg=config.faults,
                        initial_pose=start, frame_hook=hook)


def _odrive(emulator: EmulatedDrives) -> EmulatorNode:
    assert isinstance(emulator, EmulatorNode)
    return emulator


def _odrive_sample_truth(emulator: EmulatedDrives, record: Callable[[float], None]) -> None:
    """At every Get_Encoder_Estimates the drives send (10 ms by default), after the frame hook already set."""
    before = emulator.frame_hook

    def hook(t_s: float, msg: can.Message, sent: bool) -> None:
        if before is not None:
            before(t_s, msg, sent)
        if sent and (msg.arbitration_id & 0x1F) == 0x09:
            record(t_s)

    emulator.frame_hook = hook


def _odrive_reports(emulator: EmulatedDrives, msg: can.Message) -> bool:
    """Frames for its node ids except drive->host frames (its own kind: an echo or a clashing node)."""
    emulator = _odrive(emulator)
    if msg.is_extended_id or (msg.arbitration_id >> 5) not in emulator.node_ids:
        return False
    try:
        dec = emulator.codec.decode(msg)
    except DecodeError:
        return True
    return dec is None or dec.is_request or emulator.codec.is_host_to_drive(dec.cmd)


def _odrive_intervals(emulator: EmulatedDrives) -> list[list[float]]:
    return [list(series) for series in _odrive(emulator).stats.command_intervals_s]


def _odrive_trips(emulator: EmulatedDrives) -> int:
    return sum(d.watchdog_trips for d in _odrive(emulator).drives)


def _odrive_describe(config: RunConfig) -> str:
    d = config.drives
    return f"two emulated ODrive drives ({d.profile}), nodes {d.node_id_left} (left) and {d.node_id_right} (right)"


ODRIVE = DriveFamily(
    "odrive", _odrive_make, settles=False, sample_truth=_odrive_sample_truth, reports_received=_odrive_reports,
    command_intervals=_odrive_intervals, watchdog_trips=_odrive_trips,
    wire=lambda _config: ODRIVE_WIRE, describe=_odrive_describe, measures_delay=True)


# ---------------------------------------------------------------------- CiA 402 over CANopen

def _cia402_make(bus: can.BusABC, config: RunConfig, start: Pose, hook: FrameHook | None) -> EmulatedDrives:
    from link.cia402.config import Cia402Setup

    try:
        from hil_sim.emulator.cia402.emulator import Cia402Emulator
    except ModuleNotFoundError as exc:  # the emulated object dictionary is canopen's
        raise FamilyUnavailable(f"emulated CiA 402 drives need {exc.name}: pip install 'difftrack[cia402]'") from exc

    return Cia402Emulator(bus, config.emulator, Cia402Setup(config.drives, config.cia402), config.robot,
                          config.seed, fault_cfg=config.faults, initial_pose=start, frame_hook=hook)


def _cia402(emulator: EmulatedDrives) -> Cia402Emulator:
    from hil_sim.emulator.cia402.emulator import Cia402Emulator as Emulator

    assert isinstance(emulator, Emulator)
    return emulator


#: How often the bench samples the truth of emulated CiA 402 drives (as often as an ODrive streams).
CIA402_TRUTH_PERIOD_S = 0.01


def _cia402_sample_truth(emulator: EmulatedDrives, record: Callable[[float], None]) -> None:
    _cia402(emulator).sample_every(CIA402_TRUTH_PERIOD_S, record)


def _cia402_reports(emulator: EmulatedDrives, msg: can.Message) -> bool:
    return _cia402(emulator).reports_received(msg)


def _cia402_trips(emulator: EmulatedDrives) -> int:
    return sum(n.counts["deadline_trips"] for n in _cia402(emulator).nodes)


def _cia402_wire(config: RunConfig) -> WireFamily:
    from link.cia402 import frames
    from link.cia402.config import Cia402Setup

    units = Cia402Setup(config.drives, config.cia402).units(0)
    return WireFamily("cia402", lambda node, v: frames.rpdo1_setpoint(units, node, v), frames.is_drive_stream,
                      frames.node_of)


def _cia402_describe(config: RunConfig) -> str:
    c = config.cia402
    return f"two emulated CiA 402 drives (CANopen), nodes {c.node_id_left} (left) and {c.node_id_right} (right)"


CIA402 = DriveFamily(
    "cia402", _cia402_make, settles=True, sample_truth=_cia402_sample_truth, reports_received=_cia402_reports,
    command_intervals=lambda _emu: None, watchdog_trips=_cia402_trips, wire=_cia402_wire,
    describe=_cia402_describe, measures_delay=False)

#: ``[drives] protocol`` -> its family.
FAMILIES: dict[str, DriveFamily] = {f.name: f for f in (ODRIVE, CIA402)}


def family(config: RunConfig) -> DriveFamily:
    """The drive family of ``config`` (``[drives] protocol``)."""
    return FAMILIES[config.drives.protocol]

