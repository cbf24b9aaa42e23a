"""Emulated CiA 402 wheel drives over CANopen, on the emulator's family-neutral wheel physics and core.

Public API
----------
:class:`Cia402Emulator`
    Two emulated drives (left, right) and the robot on one bus: ``advance(t_s)``
    in lockstep, ``run_realtime`` on a wall clock (``[drives] protocol =
    "cia402"`` makes the bench's plants and ``difftrack emulator`` build it:
    :mod:`hil_sim.drive_families`).

Rooms: :mod:`~hil_sim.emulator.cia402.wheel` (the wheel under a 402 drive's
power stage), :mod:`~hil_sim.emulator.cia402.drive402` (the 402 state
machine), :mod:`~hil_sim.emulator.cia402.objects` and
:mod:`~hil_sim.emulator.cia402.sdo_server` (the object dictionary and its SDO
server), :mod:`~hil_sim.emulator.cia402.pdos`, :mod:`~hil_sim.emulator.cia402.node`
(one drive on the bus), :mod:`~hil_sim.emulator.cia402.emulator` (both, on
:class:`~hil_sim.emulator.core.EmulatorCore`) and
:mod:`~hil_sim.emulator.cia402.fault_schedule` (the injected faults).
"""

from hil_sim.emulator.cia402.emulator import Cia402Emulator, Cia402Stats

__all__ = ["Cia402Emulator", "Cia402Stats"]
