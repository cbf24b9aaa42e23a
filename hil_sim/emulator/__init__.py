"""The robot emulator: two emulated drives on a CAN bus and the robot they move.

The family-neutral part is the wheel physics and encoder
(:mod:`~hil_sim.emulator.wheel`, :mod:`~hil_sim.emulator.wheel_stepped`,
:mod:`~hil_sim.emulator.wheel_motion`, :mod:`~hil_sim.emulator.thermal`),
the robot (:mod:`~hil_sim.emulator.robot`, :mod:`~hil_sim.emulator.path`),
the node's time, physics and bus (:mod:`~hil_sim.emulator.core`) and the
in-process bus (:mod:`~hil_sim.emulator.lockstep_bus`); a drive family puts
its protocol on it: ODrive CANSimple in :mod:`hil_sim.emulator.odrive`, CiA
402 over CANopen in :mod:`hil_sim.emulator.cia402` (imported on its own: it
needs ``canopen``; :mod:`hil_sim.drive_families` picks one by ``[drives]
protocol``).

Public API
----------
:class:`EmulatorNode`
    The ODrive drives on the bus; ``advance(t_s)`` in lockstep,
    ``run_realtime`` on a wall clock.
:class:`EmulatorConfig`, :class:`FaultConfig`
    The ``[emulator]`` and ``[faults]`` configuration sections.
:class:`DriveAxis`, :class:`RobotBody`
    One ODrive axis, and the true robot pose, for direct use in tests.
"""

from hil_sim.emulator.core import FrameHook
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig
from hil_sim.emulator.odrive import DriveAxis, EmulatorNode, EmulatorStats
from hil_sim.emulator.robot import RobotBody

__all__ = ["DriveAxis", "EmulatorConfig", "EmulatorNode", "EmulatorStats", "FaultConfig", "FrameHook",
           "RobotBody"]
