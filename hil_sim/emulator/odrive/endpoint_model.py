"""The endpoints an emulated ODrive acts on: which of ``flat_endpoints.json`` are modelled, and how.

:data:`MODELLED` maps an endpoint's path to how a read and a write act on
the node (:class:`~hil_sim.emulator.odrive.endpoints.ODriveEndpoints`) for
drive ``i``; :data:`FUNCTIONS` maps a function endpoint's path to what
calling it does. Every other endpoint of the table is stored
(:mod:`hil_sim.emulator.odrive.endpoint_store`). Four kinds of row:

- *settings*: the drive's own configuration the emulator puts in force
  (watchdog, node id, the cyclic message rates; :class:`DriveSettings`),
  saved by ``save_configuration``;
- *axis configuration*: what the axis runs with (velocity limit, current
  limit, control and input mode), the same values Set_Limits and
  Set_Controller_Mode change; saved by ``save_configuration`` too;
- *live inputs*: ``axis0.controller.input_vel``, ``axis0.requested_state``
  (as Set_Input_Vel and Set_Axis_State; ``requested_state`` reads 0 once
  taken, as ODrive's does);
- *measurements*: read from the model (bus voltage, errors, state,
  estimates, serial number, versions); a write is refused, as the drive
  refuses a write to a read-only property.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from link.odrive import sdo

if TYPE_CHECKING:
    from hil_sim.emulator.odrive.axis import DriveAxis
    from hil_sim.emulator.odrive.endpoints import ODriveEndpoints

__all__ = ["FUNCTIONS", "MODELLED", "Modelled"]

Read = Callable[["ODriveEndpoints", int], sdo.Value]
Write = Callable[["ODriveEndpoints", int, sdo.Value], bool]


@dataclass(frozen=True, slots=True)
class Modelled:
    """How one modelled property acts: ``write`` ``None`` for a read-only one; ``saved``: kept by
    ``save_configuration`` through the axis (settings are kept by their own copies)."""

    read: Read
    write: Write | None = None
    saved: bool = False


def _setting(path: str) -> Modelled:
    """A row of :data:`~hil_sim.emulator.odrive.endpoints.SETTINGS` (the drive's own configuration)."""
    def read(n: ODriveEndpoints, i: int) -> sdo.Value:
        value = n._live[i].get(path)  # noqa: SLF001 - the node's layers share its state
        assert value is not None
        return value

    def write(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
        return n._set_setting(i, path, value)  # noqa: SLF001

    return Modelled(read, write)


def _axis(n: ODriveEndpoints, i: int) -> DriveAxis:
    return n.drives[i]


def _now(n: ODriveEndpoints) -> int:
    return n._tick  # noqa: SLF001 - the node's layers share its clock


def _reads(attribute: str) -> Read:
    """A read of the axis's ``attribute``."""
    def read(n: ODriveEndpoints, i: int) -> sdo.Value:
        value: sdo.Value = getattr(_axis(n, i), attribute)
        return value
    return read


def _clear_errors(n: ODriveEndpoints, i: int) -> tuple[sdo.Value, ...]:
    _axis(n, i).clear_errors()
    return ()


def _watchdog_feed(n: ODriveEndpoints, i: int) -> tuple[sdo.Value, ...]:
    _axis(n, i).frame_received(_now(n), is_setpoint=True)
    return ()


def _set_vel_limit(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    d = _axis(n, i)
    return d.set_limits(float(value), d.current_limit_a)


def _set_current_limit(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    d = _axis(n, i)
    return d.set_limits(d.vel_limit_turns_per_s, float(value))


def _set_control_mode(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    d = _axis(n, i)
    if not 0 <= int(value) <= 3:
        return False
    d.set_controller_mode(int(value), d.input_mode)
    return True


def _set_input_mode(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    d = _axis(n, i)
    if not 0 <= int(value) <= 8:
        return False
    d.set_controller_mode(d.control_mode, int(value))
    return True


def _set_input_vel(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    d = _axis(n, i)
    return d.set_input_vel(float(value), d.input_torque_nm)


def _set_requested_state(n: ODriveEndpoints, i: int, value: sdo.Value) -> bool:
    _axis(n, i).request_state(int(value), _now(n))
    return True


def _version(k: int, fw: bool) -> Modelled:
    return Modelled(lambda n, i: int((n.cfg.fw_version if fw else n.cfg.hw_version)[k]))


MODELLED: dict[str, Modelled] = {
    # the drive's own configuration (DriveSettings)
    **{path: _setting(path) for path in (
        sdo.WATCHDOG_ENABLE, sdo.WATCHDOG_TIMEOUT, sdo.NODE_ID, sdo.HEARTBEAT_RATE_MS, sdo.ENCODER_RATE_MS,
        "axis0.config.can.bus_voltage_msg_rate_ms", "axis0.config.can.error_msg_rate_ms")},
    # what the axis runs with (Set_Limits, Set_Controller_Mode change the same values)
    "axis0.controller.config.vel_limit": Modelled(_reads("vel_limit_turns_per_s"),
                                                  _set_vel_limit, saved=True),
    "axis0.config.motor.current_soft_max": Modelled(_reads("current_limit_a"),
                                                    _set_current_limit, saved=True),
    "axis0.controller.config.control_mode": Modelled(_reads("control_mode"),
                                                     _set_control_mode, saved=True),
    "axis0.controller.config.input_mode": Modelled(_reads("input_mode"),
                                                   _set_input_mode, saved=True),
    # live inputs
    "axis0.controller.input_vel": Modelled(_reads("input_vel_turns_per_s"), _set_input_vel),
    "axis0.requested_state": Modelled(lambda n, i: 0, _set_requested_state),
    # measurements (read-only)
    "vbus_voltage": Modelled(lambda n, i: n.battery_voltage_v),
    "ibus": Modelled(lambda n, i: _axis(n, i).bus_current_a()),
    "serial_number": Modelled(lambda n, i: n.serial_numbers[i]),
    "axis0.current_state": Modelled(_reads("state")),
    "axis0.active_errors": Modelled(_reads("axis_error")),
    "axis0.disarm_reason": Modelled(_reads("disarm_reason")),
    "axis0.procedure_result": Modelled(_reads("procedure_result")),
    # the estimates without the encoder's noise (a read must not draw from the encoder's stream)
    "axis0.pos_estimate": Modelled(lambda n, i: _axis(n, i).pos_turns - _axis(n, i).pos_offset_turns),
    "axis0.vel_estimate": Modelled(_reads("vel_turns_per_s")),
    **{f"hw_version_{name}": _version(k, False) for k, name in enumerate(("major", "minor", "variant"))},
    **{f"fw_version_{name}": _version(k, True) for k, name in enumerate(("major", "minor", "revision"))},
    "fw_version_unreleased": Modelled(lambda n, i: 0),
}

#: Function endpoints modelled: path -> ``call(node, i)``, returning the outputs (``None``: refused).
FUNCTIONS: dict[str, Callable[[ODriveEndpoints, int], tuple[sdo.Value, ...] | None]] = {
    sdo.SAVE_CONFIGURATION: lambda n, i: n._call_reboot(i, 1),  # noqa: SLF001 - SAVE_CONFIGURATION
    "erase_configuration": lambda n, i: n._call_reboot(i, 2),  # noqa: SLF001 - ERASE_CONFIGURATION
    "reboot": lambda n, i: n._call_reboot(i, 0),  # noqa: SLF001 - REBOOT
    "clear_errors": _clear_errors,
    "axis0.watchdog_feed": _watchdog_feed,
    "enter_dfu_mode": lambda n, i: None,  # no bootloader here
    "enter_dfu_mode2": lambda n, i: None,
}
