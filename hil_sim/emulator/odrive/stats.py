"""What the emulated ODrive drives saw and did, measured on their side of the bus."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from hil_sim.emulator.core import FrameStats

__all__ = ["COMMAND_INTERVALS_KEPT", "EmulatorStats"]

#: Set_Input_Vel intervals kept per drive (the newest; about 17 minutes at 100 Hz).
COMMAND_INTERVALS_KEPT = 100_000


@dataclass(slots=True)
class EmulatorStats(FrameStats):
    """The bus counters of :class:`~hil_sim.emulator.core.FrameStats`, and the ODrive drives' own.

    Attributes
    ----------
    requests_answered
        RTR (or empty data frame) requests answered.
    command_intervals_s
        (left, right): time between consecutive Set_Input_Vel frames of each
        drive, one sample per frame after the first; the newest
        :data:`COMMAND_INTERVALS_KEPT` of each (memory stays bounded on a
        long run).
    set_input_vel_frames
        (left, right): Set_Input_Vel frames accepted, the whole run.
    faults_injected
        Emulator faults applied: ``frozen_encoder_frames``,
        ``heartbeats_suppressed``, ``errors_raised``, ``silent_idles``,
        ``voltage_sag_frames`` (bus voltage frames sent during a sag).
    reboots
        (left, right): restarts (Reboot, ``save_configuration``, erase).
    sdo_reads, sdo_writes, sdo_unknown, sdo_refused
        RxSdo reads answered, writes and calls applied, RxSdo frames for an
        endpoint id the drive's table does not have (or with no table for
        the emulated firmware): ignored; and RxSdo frames refused (a write
        to a read-only endpoint, a value its type does not take, a read of a
        function, a function that cannot run here).
    """

    requests_answered: int = 0
    command_intervals_s: tuple[deque[float], deque[float]] = field(
        default_factory=lambda: (deque(maxlen=COMMAND_INTERVALS_KEPT), deque(maxlen=COMMAND_INTERVALS_KEPT)))
    set_input_vel_frames: list[int] = field(default_factory=lambda: [0, 0])
    faults_injected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("frozen_encoder_frames", "heartbeats_suppressed", "errors_raised", "silent_idles",
         "voltage_sag_frames"), 0))
    reboots: list[int] = field(default_factory=lambda: [0, 0])
    sdo_reads: int = 0
    sdo_writes: int = 0
    sdo_unknown: int = 0
    sdo_refused: int = 0
