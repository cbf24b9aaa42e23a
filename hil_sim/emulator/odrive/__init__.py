"""The ODrive drive family of the emulator: CANSimple frames, SDO endpoints, the axis state machine.

- :mod:`~hil_sim.emulator.odrive.codes`: the numbers an ODrive axis speaks
  (axis states, control and input modes, procedure results, error bits per
  protocol profile);
- :mod:`~hil_sim.emulator.odrive.axis`: :class:`DriveAxis`, the AxisState
  machine, comms watchdog and error words, over
  :mod:`~hil_sim.emulator.odrive.inputs` (the Set_* inputs) on a
  family-neutral :class:`~hil_sim.emulator.wheel.Wheel`;
- :mod:`~hil_sim.emulator.odrive.telemetry`, :mod:`~hil_sim.emulator.odrive.endpoints`,
  :mod:`~hil_sim.emulator.odrive.commands`: the node's layers (what the
  drives send; their configuration, SDO and reboot; what they do with what
  they receive, Address and the broadcast id included), on
  :class:`~hil_sim.emulator.core.EmulatorCore`;
- :mod:`~hil_sim.emulator.odrive.endpoint_model` (the endpoints of
  ``flat_endpoints.json`` the drives act on) and
  :mod:`~hil_sim.emulator.odrive.endpoint_store` (every other one, stored
  with its type);
- :mod:`~hil_sim.emulator.odrive.node`: :class:`EmulatorNode`, the two
  drives and the robot on one bus; :mod:`~hil_sim.emulator.odrive.stats`:
  its counters.
"""

from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.node import EmulatorNode
from hil_sim.emulator.odrive.stats import EmulatorStats

__all__ = ["DriveAxis", "EmulatorNode", "EmulatorStats"]
