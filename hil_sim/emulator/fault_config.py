"""Configuration of the faults injected in a run (TOML ``[faults]``).

Faults on the bus (:class:`hil_sim.faults.FaultyBus`) and in the emulator.
Every windowed fault is ``*_start_s`` (``None``: off) and ``*_duration_s``
(``None``: until the end of the run), in seconds of the run's clock. Rates
are probabilities per frame. Random choices are drawn from generators
seeded with the run seed, one per kind of fault, so turning one fault on
does not change the draws of another.

The drive faults apply to both drive families (an ODrive's error word and
AxisState, a CiA 402 drive's EMCY and 402 state: docs/deploy.md); the
``cia402_*`` keys are faults only a CANopen node has (NMT, its own
controller's bus-off, a reboot on the master's watch).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from firmware_model.schema import Rule, Section, rule, setting

WHEELS = ("left", "right", "both")
BUS_FAULT_DIRECTIONS = ("both", "tx", "rx")


def _start(what: str) -> Any:
    return setting(None, unit="s", lo=0.0, none_means="off", doc=f"When {what} starts.")


def _duration(what: str) -> Any:
    return setting(None, unit="s", lo=0.0, lo_open=True, none_means="until the end of the run",
                   doc=f"How long {what} lasts.")


def _rate(doc: str) -> Any:
    return setting(0.0, lo=0.0, hi=1.0, doc=doc)


def _wheel(what: str) -> Any:
    return setting("left", choices=WHEELS, doc=f"Which drive {what}: `left`, `right` or `both`.")


def _nodes(default: tuple[int, ...], doc: str) -> Any:
    return setting(default, lo=0, hi=63, doc=doc)


@dataclass(frozen=True, slots=True)
class FaultConfig(Section):
    """Faults injected in one run: on the bus and in the emulator."""

    bus_directions: str = setting(
        "both", choices=BUS_FAULT_DIRECTIONS,
        doc="Which way the bus faults apply, seen from the wrapped bus's owner: `both`, `tx` (frames it sends) or "
            "`rx` (frames it receives).")
    drop_rate: float = _rate("Each frame is lost with this probability.")
    drop_burst_rate: float = _rate(
        "A frame starts a burst with this probability: it and the next `drop_burst_frames - 1` frames of that "
        "direction are lost.")
    drop_burst_frames: int = setting(10, lo=1, doc="Frames lost by one burst.")
    drop_window_start_s: float | None = _start("the window in which every frame is lost")
    drop_window_duration_s: float | None = _duration("the window in which every frame is lost")
    delay_rate: float = _rate(
        "A frame is held back with this probability for a uniform time in (0, `delay_max_s`], released once due.")
    delay_max_s: float = setting(0.0, unit="s", lo=0.0, doc="The longest delay of a delayed frame.")
    duplicate_rate: float = _rate("A frame is passed on twice with this probability.")
    reorder_rate: float = _rate(
        "A frame is held back with this probability and passed on right after the next frame of its direction "
        "(or once `reorder_hold_s` has passed, whichever first).")
    reorder_hold_s: float = setting(0.01, unit="s", lo=0.0, doc="The longest a reordered frame is held back.")
    corrupt_rate: float = _rate("One random payload bit is flipped with this probability (frames with data only).")
    bus_off_start_s: float | None = _start(
        "bus-off (`send` raises `can.CanOperationError`, nothing is received, frames arriving meanwhile are lost)")
    bus_off_duration_s: float | None = _duration("bus-off")
    # A 1 Mbit/s bus carries at most ~2 x 10^4 frames/s; more garbage than 10^5/s is no bus.
    garbage_frames_per_s: float = setting(
        0.0, unit="frames/s", lo=0.0, hi=1e5,
        doc="Random frames (random 11-bit id, length, payload) mixed into the traffic at this mean rate (Poisson), "
            "in each faulted direction.")
    garbage_exclude_nodes: tuple[int, ...] = _nodes(
        (), "Node ids garbage never uses, to keep it off the drives (not all 64): ODrive `id >> 5`; CiA 402 "
            "`id & 0x7F`, where 0 also keeps it off NMT, SYNC and TIME.")
    frozen_encoder_start_s: float | None = _start("a drive's encoder estimate freezing (sent unchanged)")
    frozen_encoder_duration_s: float | None = _duration("the frozen encoder estimate")
    frozen_encoder_wheel: str = _wheel("keeps sending its newest encoder estimate unchanged")
    heartbeat_stop_start_s: float | None = _start("a drive's silence (no heartbeat)")
    heartbeat_stop_duration_s: float | None = _duration("the missing heartbeats")
    heartbeat_stop_wheel: str = _wheel("sends no heartbeat")
    error_raise_start_s: float | None = _start(
        "a drive error (latched at the start, the drive disarms; Clear_Errors cannot clear it meanwhile)")
    error_raise_duration_s: float | None = _duration("the drive error's cause")
    error_raise_wheel: str = _wheel("latches the error")
    error_raise_bits: int = setting(
        0, lo=0, hi=2**32 - 1,
        doc="The axis error bits latched; 0: the profile's drive fault (0.6 DRV_FAULT 0x20, 0.5.6 MOTOR_FAILED "
            "0x40 with motor error DRV_FAULT). CiA 402: the EMCY error code is its low 16 bits (below 0x1000: "
            "0x2310, continuous over-current).")
    silent_idle_at_s: float | None = setting(
        None, unit="s", lo=0.0, none_means="off",
        doc="The drive falls to IDLE with error 0 at this time (ODrive #700; CiA 402: to SWITCH ON DISABLED, its "
            "enable input dropped).")
    silent_idle_wheel: str = _wheel("falls to IDLE")
    voltage_sag_start_s: float | None = _start("the battery's voltage sag")
    voltage_sag_duration_s: float | None = _duration("the voltage sag")
    voltage_sag_v: float = setting(6.0, unit="V", lo=0.0, doc="How much lower the battery's voltage is during the sag.")
    error_frames_per_s: float = setting(
        0.0, unit="frames/s", lo=0.0, hi=1e5,
        doc="CAN error frames at this mean rate (Poisson) in the receive direction, as python-can's udp_multicast "
            "reports them: the `recv` that would take one raises `can.CanOperationError`.",
        details="Due error frames are interleaved one by one with the frames waiting (at most 256 wait, as in a "
                "socket's buffer).")
    foreign_setpoints_start_s: float | None = _start(
        "a second master on the bus (Set_Input_Vel to our node ids, seen by the drives and by the bus's owner)")
    foreign_setpoints_duration_s: float | None = _duration("the second master")
    foreign_setpoints_per_s: float = setting(
        20.0, unit="frames/s", lo=0.0, hi=1e4, lo_open=True, doc="The second master's rate per node id.")
    foreign_setpoint_turns_per_s: float = setting(
        0.0, unit="turn/s", lo=-1e3, hi=1e3, doc="The second master's Set_Input_Vel value (motor turns/s).")
    foreign_setpoint_nodes: tuple[int, ...] = _nodes((0, 1), "The node ids the second master commands.")
    ghost_drive_start_s: float | None = _start(
        "a second drive answering on the same node ids (every Heartbeat and Get_Encoder_Estimates received is "
        "received again `ghost_drive_delay_s` later)")
    ghost_drive_duration_s: float | None = _duration("the ghost drive")
    ghost_drive_delay_s: float = setting(
        0.037, unit="s", lo=0.0, hi=1.0, lo_open=True,
        doc="How far behind the first drive the ghost's frames come (a drive out of phase, one step behind).")
    cia402_nmt_stop_at_s: float | None = setting(
        None, unit="s", lo=0.0, none_means="off",
        doc="CiA 402: the drive enters NMT STOPPED at this time (as if another master had stopped it): its PDOs "
            "stop; enabled, it faults (0x6007).")
    cia402_nmt_stop_wheel: str = _wheel("is stopped by NMT")
    cia402_reboot_at_s: float | None = setting(
        None, unit="s", lo=0.0, none_means="off",
        doc="CiA 402: the drive reboots at this time: off the bus for `[emulator] reboot_duration_s`, then boot-up "
            "in PRE-OPERATIONAL with its stored configuration (the master brings it up again).")
    cia402_reboot_wheel: str = _wheel("reboots")
    cia402_bus_off_start_s: float | None = _start(
        "a CiA 402 drive's own CAN controller being bus-off (it neither sends nor receives; EMCY 0x8140 when it "
        "recovers)")
    cia402_bus_off_duration_s: float | None = _duration("the drive's bus-off")
    cia402_bus_off_wheel: str = _wheel("goes bus-off")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("delay_max_s", "must be > 0 when delay_rate > 0",
             lambda c: c.delay_rate == 0.0 or c.delay_max_s > 0.0, "delay_rate"),
        rule("garbage_exclude_nodes", "must leave at least one node id",
             lambda c: len(set(c.garbage_exclude_nodes)) < 64),
    )

    @property
    def bus_faults_on(self) -> bool:
        """True when any bus fault is configured (a FaultyBus is needed)."""
        return bool(self.drop_rate or self.drop_burst_rate or self.drop_window_start_s is not None
                    or self.delay_rate or self.duplicate_rate or self.reorder_rate or self.corrupt_rate
                    or self.bus_off_start_s is not None or self.garbage_frames_per_s
                    or self.error_frames_per_s or self.foreign_setpoints_start_s is not None
                    or self.ghost_drive_start_s is not None)


def in_window(t_s: float, start_s: float | None, duration_s: float | None) -> bool:
    """True when ``t_s`` is inside ``[start_s, start_s + duration_s)`` (``None`` start = never)."""
    if start_s is None or t_s < start_s:
        return False
    return duration_s is None or t_s < start_s + duration_s
