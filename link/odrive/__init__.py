"""ODrive drives over CAN (CANSimple): one drive family, every room of it here.

The rooms, from the wire up (each imports only those above it in this list):

:mod:`link.odrive.protocol`
    The vocabulary: profiles, command names and ids, enumerations, :class:`Decoded`.
:mod:`link.odrive.messages`
    The project's DBCs compiled into one spec per frame id (layouts, legal values).
:mod:`link.odrive.codec`
    :class:`Codec`: frames to values and back, for the host and the emulator.
:mod:`link.odrive.client`
    :class:`DriveClient`: one wheel's axis, its feedback and faults (no I/O).
:mod:`link.odrive.requests`
    Periodic RTR requests of what a drive does not stream.
:mod:`link.odrive.receiver`
    The receive path: drain the bus, sort every frame, hand feedback to its client.
:mod:`link.odrive.pair`
    :class:`DrivePair`: both wheels on one python-can bus, the loop's only drive object.
:mod:`link.odrive.sdo`
    Parameter access by endpoint id (RxSdo / TxSdo), for tools and the pre-flight.
:mod:`link.odrive.preflight`
    The checks before arming on a real bus.

What is not ODrive's lives beside this package: opening a bus
(:mod:`link.bus`), the frame log (:mod:`link.canlog`), the bus load
(:mod:`link.busload`), echoes and receive times (:mod:`link.receive`). The
robot's drive port on top of this family belongs to the runtime (its
``bus_drives.BusDrives``); nothing here imports the runtime.

The names below are the family's public face (``from link.odrive import
DrivePair, get_codec``); the rooms import each other by their own module
names, never through this package.
"""

from link.errors import DecodeError
from link.odrive.client import (
    DUPLICATE_WINDOW_PERIODS,
    DriveClient,
    DriveFault,
    motor_to_wheel_radps,
    wheel_to_motor_turns_per_s,
)
from link.odrive.codec import Codec, EncodeError, get_codec
from link.odrive.messages import dbc_path
from link.odrive.pair import DrivePair
from link.odrive.preflight import run_preflight
from link.odrive.protocol import (
    CMD_IDS,
    DEFAULT_PROFILE,
    MAX_NODE_ID,
    MOTION_COMMANDS,
    PROFILES,
    AxisError056,
    AxisState,
    Cmd,
    ControlMode,
    Decoded,
    InputMode,
    ODriveError06,
    ProcedureResult,
)
from link.preflight_result import PreflightError, PreflightResult
from link.receive import MAX_CONSECUTIVE_RX_ERRORS

__all__ = [
    "CMD_IDS",
    "DEFAULT_PROFILE",
    "DUPLICATE_WINDOW_PERIODS",
    "MAX_CONSECUTIVE_RX_ERRORS",
    "MAX_NODE_ID",
    "MOTION_COMMANDS",
    "PROFILES",
    "AxisError056",
    "AxisState",
    "Cmd",
    "Codec",
    "ControlMode",
    "DecodeError",
    "Decoded",
    "DriveClient",
    "DriveFault",
    "DrivePair",
    "EncodeError",
    "InputMode",
    "ODriveError06",
    "PreflightError",
    "PreflightResult",
    "ProcedureResult",
    "dbc_path",
    "get_codec",
    "motor_to_wheel_radps",
    "run_preflight",
    "wheel_to_motor_turns_per_s",
]
