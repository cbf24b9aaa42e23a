"""ODrive CANSimple codec for both sides of the wire (host and drive emulator).

The project's own DBCs (``link/dbc/odrive-0.6.dbc``, ``link/dbc/odrive-0.5.6.dbc``,
rendered by :mod:`link.dbcgen`) are loaded with cantools once per profile; the
DBC is the source of truth for layouts, DLCs and the legal values of every
enumeration. Frames are python-can :class:`can.Message` objects with standard
11-bit ids ``node_id << 5 | cmd_id``, little-endian, float32 in turns and
turns/s.

API summary
-----------
``get_codec(profile="odrive-0.6") -> Codec``
    Cached: one compiled database per profile and process.
``Codec.decode(msg) -> Decoded | None``
    ``None`` for an id that is not a CANSimple message of this profile (and for
    29-bit ids). :class:`~link.errors.DecodeError` for a malformed frame: wrong
    DLC, NaN/inf float, value outside the protocol's range (enumerations,
    limits >= 0), RTR where a data frame is expected, error or CAN FD frame.
    An RTR frame (any DLC) or an empty data frame on a requestable drive->host
    id (the Get_ messages, not Heartbeat nor TxSdo) decodes as a request:
    ``Decoded(is_request=True, values={})``. RxSdo and TxSdo may be 4 to 8
    bytes long (the unused tail of the value field left out, as ODrive's own
    examples send them): they are zero-padded.
``Decoded(node_id, cmd, values, is_request)``
    Frozen. ``cmd`` is a :class:`Cmd` (a ``str``: ``"Set_Input_Vel"``...),
    ``values`` a read-only mapping of snake_case signal names to numbers:
    ints for integer fields, floats for float32 fields (in turns, turns/s,
    Nm, A, V as the protocol defines them).
``Codec.encode(node_id, cmd, values) -> can.Message``
    Generic, through cantools; ``values`` must name every signal of ``cmd``
    (snake_case, as ``decode`` returns them). :class:`EncodeError` on a bad
    node id, unknown command, missing/extra key or illegal value.
Typed encoders (struct-packed, checked against cantools in the tests)
    host->drive: ``set_axis_state(node_id, state)``,
    ``set_controller_mode(node_id, control_mode, input_mode)``,
    ``set_input_vel(node_id, vel_turns_per_s, torque_ff_nm=0.0)`` (the hot path),
    ``set_limits(node_id, vel_limit_turns_per_s, current_limit_a)``,
    ``clear_errors(node_id, *, identify=False)`` (0.6: 1-byte payload; 0.5.6: none),
    ``estop(node_id)``, ``request(node_id, cmd)`` (RTR, DLC = reply length),
    ``set_input_pos(node_id, pos_turns, vel_ff_turns_per_s=0.0, torque_ff_nm=0.0)``,
    ``reboot(node_id, action=0)`` (0.6: the action byte; 0.5.6: no payload, action 0 only);
    RxSdo/TxSdo frames are built by :mod:`link.sdo`;
    drive->host: ``heartbeat(node_id, axis_error, axis_state, *, ...)``,
    ``encoder_estimates(node_id, pos_turns, vel_turns_per_s)`` (hot path),
    ``bus_voltage_current(node_id, bus_voltage_v, bus_current_a)``.
Introspection
    ``Codec.profile``, ``Codec.database`` (the cantools database),
    ``Codec.commands`` / ``Codec.host_commands`` (frozensets of :class:`Cmd`),
    ``is_host_to_drive(cmd)``, ``frame_id(node_id, cmd)``, ``dlc(cmd)``,
    ``fields(cmd)``; ``dbc_path(profile)`` for ``cantools decode`` & co.
Enumerations
    :class:`AxisState`, :class:`ControlMode`, :class:`InputMode`,
    :class:`ProcedureResult` (IntEnum); error bits :class:`AxisError056`,
    :class:`ODriveError06` (IntFlag).
Field names per message (snake_case)
    Heartbeat 0.6: axis_error, axis_state, procedure_result, trajectory_done_flag;
    Heartbeat 0.5.6: axis_error, axis_state, motor_error_flag, encoder_error_flag,
    controller_error_flag, trajectory_done_flag; Get_Encoder_Estimates:
    pos_estimate, vel_estimate; Get_Bus_Voltage_Current: bus_voltage,
    bus_current; Get_Error (0.6): active_errors, disarm_reason; Get_Motor_Error
    (0.5.6): motor_error (64 bit); Get_Encoder_Error / Get_Controller_Error
    (0.5.6): encoder_error / controller_error; Get_Iq: iq_setpoint,
    iq_measured; Get_Temperature (0.6): fet_temperature, motor_temperature;
    Get_Torques (0.6): torque_target, torque_estimate; Get_Powers (0.6):
    electrical_power, mechanical_power; RxSdo (0.6): opcode, endpoint_id,
    reserved, value (the endpoint's bytes as a u32); TxSdo (0.6): reserved0,
    endpoint_id, reserved1, value; Set_Input_Pos: input_pos, vel_ff,
    torque_ff (the feed-forwards in steps of 0.001); Set_Input_Torque:
    input_torque; Set_Traj_Vel_Limit: traj_vel_limit; Set_Traj_Accel_Limits:
    traj_accel_limit, traj_decel_limit; Set_Traj_Inertia: traj_inertia;
    Set_Pos_Gain: pos_gain; Set_Vel_Gains: vel_gain, vel_integrator_gain;
    Set_Absolute_Position (0.6): position (turns); Set_Linear_Count (0.5.6):
    position (counts); Reboot (0.6): action; Get_Version (0.6): protocol_version,
    hw_version_major/_minor/_variant, fw_version_major/_minor/_revision,
    fw_version_unreleased; Set_Axis_State: axis_requested_state;
    Set_Controller_Mode: control_mode, input_mode; Set_Input_Vel: input_vel,
    input_torque_ff; Set_Limits: velocity_limit, current_limit; Clear_Errors
    (0.6): identify; Estop: none.

Notes
-----
cantools has no notion of RTR, so requests are built by hand as
``can.Message(is_remote_frame=True, dlc=<reply length>)`` (the collision-safe
choice, reference section 1.6). Both firmware lines also answer an empty data
frame; :meth:`Codec.decode` reports that as a request too, so an emulator can
answer it.
"""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum
from pathlib import Path
from types import MappingProxyType
from typing import Final, cast

import can
import cantools
from cantools.database.can import Database as CanDatabase
from cantools.database.can import Message as DbcMessage

from link.errors import DecodeError, LinkError

PROFILES: Final = ("odrive-0.6", "odrive-0.5.6")
DEFAULT_PROFILE: Final = "odrive-0.6"
MAX_NODE_ID: Final = 63


class EncodeError(LinkError, ValueError):
    """A frame could not be encoded (bad node id, command or value)."""


class Cmd(StrEnum):
    """CANSimple command names (the DBC message names without ``AxisN_``)."""

    GET_VERSION = "Get_Version"                    # 0x00, 0.6 only
    HEARTBEAT = "Heartbeat"                        # 0x01
    ESTOP = "Estop"                                # 0x02
    GET_ERROR = "Get_Error"                        # 0x03, 0.6
    GET_MOTOR_ERROR = "Get_Motor_Error"            # 0x03, 0.5.6
    RX_SDO = "RxSdo"                               # 0x04, 0.6
    GET_ENCODER_ERROR = "Get_Encoder_Error"        # 0x04, 0.5.6
    TX_SDO = "TxSdo"                               # 0x05, 0.6
    SET_AXIS_STATE = "Set_Axis_State"              # 0x07
    GET_ENCODER_ESTIMATES = "Get_Encoder_Estimates"  # 0x09
    SET_CONTROLLER_MODE = "Set_Controller_Mode"    # 0x0B
    SET_INPUT_POS = "Set_Input_Pos"                # 0x0C
    SET_INPUT_VEL = "Set_Input_Vel"                # 0x0D
    SET_INPUT_TORQUE = "Set_Input_Torque"          # 0x0E
    SET_LIMITS = "Set_Limits"                      # 0x0F
    SET_TRAJ_VEL_LIMIT = "Set_Traj_Vel_Limit"      # 0x11
    SET_TRAJ_ACCEL_LIMITS = "Set_Traj_Accel_Limits"  # 0x12
    SET_TRAJ_INERTIA = "Set_Traj_Inertia"          # 0x13
    GET_IQ = "Get_Iq"                              # 0x14
    GET_TEMPERATURE = "Get_Temperature"            # 0x15, 0.6
    REBOOT = "Reboot"                              # 0x16 (0.6: action byte; 0.5.6: no payload)
    GET_BUS_VOLTAGE_CURRENT = "Get_Bus_Voltage_Current"  # 0x17
    CLEAR_ERRORS = "Clear_Errors"                  # 0x18
    SET_ABSOLUTE_POSITION = "Set_Absolute_Position"  # 0x19, 0.6
    SET_LINEAR_COUNT = "Set_Linear_Count"          # 0x19, 0.5.6
    SET_POS_GAIN = "Set_Pos_Gain"                  # 0x1A
    SET_VEL_GAINS = "Set_Vel_Gains"                # 0x1B
    GET_TORQUES = "Get_Torques"                    # 0x1C, 0.6
    GET_POWERS = "Get_Powers"                      # 0x1D, 0.6
    GET_CONTROLLER_ERROR = "Get_Controller_Error"  # 0x1D, 0.5.6


CMD_IDS: Final[Mapping[Cmd, int]] = MappingProxyType({
    Cmd.GET_VERSION: 0x00, Cmd.HEARTBEAT: 0x01, Cmd.ESTOP: 0x02, Cmd.GET_ERROR: 0x03,
    Cmd.GET_MOTOR_ERROR: 0x03, Cmd.RX_SDO: 0x04, Cmd.GET_ENCODER_ERROR: 0x04, Cmd.TX_SDO: 0x05,
    Cmd.SET_AXIS_STATE: 0x07, Cmd.GET_ENCODER_ESTIMATES: 0x09, Cmd.SET_CONTROLLER_MODE: 0x0B,
    Cmd.SET_INPUT_POS: 0x0C, Cmd.SET_INPUT_VEL: 0x0D, Cmd.SET_INPUT_TORQUE: 0x0E, Cmd.SET_LIMITS: 0x0F,
    Cmd.SET_TRAJ_VEL_LIMIT: 0x11, Cmd.SET_TRAJ_ACCEL_LIMITS: 0x12, Cmd.SET_TRAJ_INERTIA: 0x13,
    Cmd.GET_IQ: 0x14, Cmd.GET_TEMPERATURE: 0x15, Cmd.REBOOT: 0x16, Cmd.GET_BUS_VOLTAGE_CURRENT: 0x17,
    Cmd.CLEAR_ERRORS: 0x18, Cmd.SET_ABSOLUTE_POSITION: 0x19, Cmd.SET_LINEAR_COUNT: 0x19,
    Cmd.SET_POS_GAIN: 0x1A, Cmd.SET_VEL_GAINS: 0x1B, Cmd.GET_TORQUES: 0x1C, Cmd.GET_POWERS: 0x1D,
    Cmd.GET_CONTROLLER_ERROR: 0x1D,
})

#: Host commands that move a wheel or change how it is driven: received from another host
#: on our node ids, they mean a second master on the bus (see :mod:`link.drives`).
MOTION_COMMANDS: Final = frozenset({
    Cmd.SET_AXIS_STATE, Cmd.SET_CONTROLLER_MODE, Cmd.SET_INPUT_POS, Cmd.SET_INPUT_VEL,
    Cmd.SET_INPUT_TORQUE, Cmd.SET_LIMITS, Cmd.SET_ABSOLUTE_POSITION, Cmd.SET_LINEAR_COUNT,
})


class AxisState(IntEnum):
    """AxisState (u32 in Set_Axis_State, u8 in Heartbeat); see the DBC for each profile's set."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    SENSORLESS_CONTROL = 5  # 0.6 only
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13
    ANTICOGGING_CALIBRATION = 14  # 0.6 only
    HARMONIC_CALIBRATION = 15  # 0.6 only
    HARMONIC_CALIBRATION_COMMUTATION = 16  # 0.6 only


class ControlMode(IntEnum):
    """Controller control mode (Set_Controller_Mode bytes 0..3)."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """Controller input mode (Set_Controller_Mode bytes 4..7)."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class ProcedureResult(IntEnum):
    """0.6 Heartbeat byte 5."""

    SUCCESS = 0
    BUSY = 1
    CANCELLED = 2
    DISARMED = 3
    NO_RESPONSE = 4
    POLE_PAIR_CPR_MISMATCH = 5
    PHASE_RESISTANCE_OUT_OF_RANGE = 6
    PHASE_INDUCTANCE_OUT_OF_RANGE = 7
    UNBALANCED_PHASES = 8
    INVALID_MOTOR_TYPE = 9
    ILLEGAL_HALL_STATE = 10
    TIMEOUT = 11
    HOMING_WITHOUT_ENDSTOP = 12
    INVALID_STATE = 13
    NOT_CALIBRATED = 14
    NOT_CONVERGING = 15


class AxisError056(IntFlag):
    """0.5.6 axis error word (Heartbeat bytes 0..3)."""

    INVALID_STATE = 0x1
    MOTOR_FAILED = 0x40
    SENSORLESS_ESTIMATOR_FAILED = 0x80
    ENCODER_FAILED = 0x100
    CONTROLLER_FAILED = 0x200
    WATCHDOG_TIMER_EXPIRED = 0x800
    MIN_ENDSTOP_PRESSED = 0x1000
    MAX_ENDSTOP_PRESSED = 0x2000
    ESTOP_REQUESTED = 0x4000
    HOMING_WITHOUT_ENDSTOP = 0x20000
    OVER_TEMP = 0x40000
    UNKNOWN_POSITION = 0x80000


class ODriveError06(IntFlag):
    """0.6 ODriveError word (Heartbeat bytes 0..3, both Get_Error words)."""

    INITIALIZING = 0x1
    SYSTEM_LEVEL = 0x2
    TIMING_ERROR = 0x4
    MISSING_ESTIMATE = 0x8
    BAD_CONFIG = 0x10
    DRV_FAULT = 0x20
    MISSING_INPUT = 0x40
    DC_BUS_OVER_VOLTAGE = 0x100
    DC_BUS_UNDER_VOLTAGE = 0x200
    DC_BUS_OVER_CURRENT = 0x400
    DC_BUS_OVER_REGEN_CURRENT = 0x800
    CURRENT_LIMIT_VIOLATION = 0x1000
    MOTOR_OVER_TEMP = 0x2000
    INVERTER_OVER_TEMP = 0x4000
    VELOCITY_LIMIT_VIOLATION = 0x8000
    POSITION_LIMIT_VIOLATION = 0x10000
    WATCHDOG_TIMER_EXPIRED = 0x01000000
    ESTOP_REQUESTED = 0x02000000
    SPINOUT_DETECTED = 0x04000000
    BRAKE_RESISTOR_DISARMED = 0x08000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


#: Drive->host messages that do not answer an RTR request (the heartbeat is cyclic only;
#: TxSdo answers an RxSdo).
_NOT_REQUESTABLE: Final = frozenset({Cmd.HEARTBEAT, Cmd.TX_SDO})

#: Messages whose senders may omit the unused tail of the value field: ODrive's own SDO
#: examples send a read as 4 bytes and a bool write as 5. Such a frame is zero-padded.
_SHORT_OK: Final = frozenset({Cmd.RX_SDO, Cmd.TX_SDO})
_SHORT_MIN_DLC: Final = 4

_EMPTY: Final[Mapping[str, int | float]] = MappingProxyType({})

#: Frames decoded through cantools kept for reuse (see :meth:`Codec.decode`).
_DECODED_KEPT = 1024

_F32X2 = struct.Struct("<ff")
_U32X2 = struct.Struct("<II")
_U32_PAD = struct.Struct("<I4x")


@dataclass(frozen=True, slots=True)
class Decoded:
    """One decoded CANSimple frame.

    Attributes
    ----------
    node_id
        0..63 (upper 6 bits of the id).
    cmd
        The command (a :class:`Cmd`, which is also a ``str``).
    values
        Read-only mapping of snake_case signal name to value; empty for
        requests and payload-less commands.
    is_request
        An RTR (or empty data) frame asking the drive for this message.
    """

    node_id: int
    cmd: Cmd
    values: Mapping[str, int | float]
    is_request: bool = False


def dbc_path(profile: str = DEFAULT_PROFILE) -> Path:
    """Path of the project's DBC for ``profile`` (for cantools decode, plotting...)."""
    if profile not in PROFILES:
        raise LinkError(f"unknown CANSimple profile {profile!r} (known: {', '.join(PROFILES)})")
    return Path(__file__).resolve().parent / "dbc" / f"{profile}.dbc"


@dataclass(frozen=True, slots=True)
class _Entry:
    """Everything the codec needs about one frame id, derived from the DBC."""

    node_id: int
    cmd: Cmd
    dlc: int
    host_to_drive: bool
    requestable: bool
    message: DbcMessage
    names: tuple[tuple[str, str], ...]  # (dbc name, snake name)
    floats: frozenset[str]  # snake names of real-valued signals (float32, scaled integers)
    choices: Mapping[str, frozenset[int]]  # enumerations: legal set
    ranges: Mapping[str, tuple[float, float]]  # enforced [min, max]
    fast: struct.Struct | None = None  # whole-payload layout when every signal is byte-aligned
    snakes: tuple[str, ...] = ()  # the snake names alone, in DBC order
    # The checks of _check_values for the keys that have any, in DBC order (decode's fast path):
    # (snake name, real-valued, legal set or None, [min, max] or None).
    checks: tuple[tuple[str, bool, frozenset[int] | None, tuple[float, float] | None], ...] = ()


def _build_entry(msg: DbcMessage) -> _Entry:
    prefix, _, name = msg.name.partition("_")
    node_id = int(prefix.removeprefix("Axis"))
    cmd = Cmd(name)
    if msg.frame_id != (node_id << 5 | CMD_IDS[cmd]):  # the DBC must follow the id rule
        raise LinkError(f"DBC message {msg.name} has id {msg.frame_id:#x}, expected "
                        f"{node_id << 5 | CMD_IDS[cmd]:#x}")
    host_to_drive = list(msg.senders) == ["Master"]
    names = tuple((s.name, s.name.lower()) for s in msg.signals)
    # Real-valued fields: float32, and scaled integers (Set_Input_Pos's feed-forwards in 0.001).
    floats = frozenset(s.name.lower() for s in msg.signals if s.is_float or s.scale != 1)
    choices: dict[str, frozenset[int]] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for s in msg.signals:
        if s.choices:
            choices[s.name.lower()] = frozenset(int(k) for k in s.choices)
        elif s.minimum is not None and s.maximum is not None:
            ranges[s.name.lower()] = (float(s.minimum), float(s.maximum))
    snakes = tuple(snake for _, snake in names)
    checks = tuple((k, k in floats, choices.get(k), ranges.get(k)) for k in snakes
                   if k in floats or k in choices or k in ranges)
    return _Entry(node_id, cmd, msg.length, host_to_drive,
                  not host_to_drive and cmd not in _NOT_REQUESTABLE, msg, names, floats,
                  MappingProxyType(choices), MappingProxyType(ranges), _fast_layout(msg), snakes, checks)


_INT_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
              (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}
_FLOAT_CODES = {32: "f", 64: "d"}


def _fast_layout(msg: DbcMessage) -> struct.Struct | None:
    """A ``struct`` layout decoding the whole payload to the signals in DBC order.

    Only when every signal is little-endian, byte-aligned, 8/16/32/64 bits,
    unscaled (scale 1, offset 0) and the signals do not overlap; then
    ``unpack`` gives exactly what cantools' ``decode(scaling=True,
    decode_choices=False)`` gives (the same integers, the same IEEE floats),
    compiled once instead of per frame. Otherwise (bit fields such as the
    heartbeat's flag) ``None``: cantools decodes.
    """
    sigs = list(msg.signals)
    if not sigs:
        return None
    order = sorted(range(len(sigs)), key=lambda i: sigs[i].start)
    if order != list(range(len(sigs))):
        return None  # values must come out in DBC order
    fmt, pos = "<", 0
    for sig in sigs:
        if (sig.byte_order != "little_endian" or sig.start % 8 or sig.start < pos
                or sig.scale != 1 or sig.offset != 0 or sig.is_multiplexer or sig.multiplexer_ids):
            return None
        code = (_FLOAT_CODES.get(sig.length) if sig.is_float
                else _INT_CODES.get((sig.length, bool(sig.is_signed))))
        if code is None:
            return None
        fmt += "x" * ((sig.start - pos) // 8) + code
        pos = sig.start + sig.length
    if pos > 8 * msg.length:
        return None
    fmt += "x" * ((8 * msg.length - pos) // 8)
    layout = struct.Struct(fmt)
    return layout if layout.size == msg.length else None


def _check_values(entry: _Entry, values: Mapping[str, int | float]) -> str | None:
    """Return why ``values`` are illegal for ``entry``, or None if they are fine."""
    for key, val in values.items():
        why = _violation(entry.cmd, key, val, key in entry.floats, entry.choices.get(key), entry.ranges.get(key))
        if why is not None:
            return why
    return None


def _violation(cmd: Cmd, key: str, val: int | float, real: bool, allowed: frozenset[int] | None,
               rng: tuple[float, float] | None) -> str | None:
    """Why one value is illegal (not finite, not a legal value, out of range), or None."""
    if real and not math.isfinite(val):
        return f"{cmd}.{key} is not finite ({val!r})"
    if allowed is not None and val not in allowed:
        return f"{cmd}.{key} = {val!r} is not a legal value"
    if rng is not None and not rng[0] <= val <= rng[1]:
        return f"{cmd}.{key} = {val!r} outside [{rng[0]:g}, {rng[1]:g}]"
    return None


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class Codec:
    """CANSimple encoder/decoder for one protocol profile. Get one with :func:`get_codec`."""

    def __init__(self, profile: str = DEFAULT_PROFILE) -> None:
        self.profile: str = profile
        db = cantools.database.load_file(str(dbc_path(profile)), strict=True)
        if not isinstance(db, CanDatabase):
            raise LinkError(f"{dbc_path(profile)} is not a CAN database")
        self.database: CanDatabase = db
        self._by_id: dict[int, _Entry] = {}
        for msg in self.database.messages:
            entry = _build_entry(msg)
            self._by_id[msg.frame_id] = entry
        self.commands: frozenset[Cmd] = frozenset(e.cmd for e in self._by_id.values())
        self.host_commands: frozenset[Cmd] = frozenset(
            e.cmd for e in self._by_id.values() if e.host_to_drive)
        self._clear_errors_dlc = self._by_id[CMD_IDS[Cmd.CLEAR_ERRORS]].dlc
        self._decoded: dict[tuple[int, bytes], Decoded] = {}

    # ------------------------------------------------------------------ lookup
    def _entry(self, node_id: int, cmd: Cmd | str) -> _Entry:
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 0 <= node_id <= MAX_NODE_ID:
            raise EncodeError(f"node_id must be an int in 0..{MAX_NODE_ID}, got {node_id!r}")
        try:
            c = Cmd(cmd)
        except ValueError:
            raise EncodeError(f"unknown command {cmd!r}") from None
        entry = self._by_id.get(node_id << 5 | CMD_IDS[c])
        if entry is None or entry.cmd != c:
            raise EncodeError(f"{c} is not a message of profile {self.profile}")
        return entry

    def frame_id(self, node_id: int, cmd: Cmd | str) -> int:
        """The 11-bit id of ``cmd`` for ``node_id`` (checked against this profile)."""
        return self._entry(node_id, cmd).message.frame_id

    def dlc(self, cmd: Cmd | str) -> int:
        """Data length of ``cmd`` in this profile."""
        return self._entry(0, cmd).dlc

    def fields(self, cmd: Cmd | str) -> tuple[str, ...]:
        """snake_case signal names of ``cmd`` (the keys of ``encode``/``decode``)."""
        return tuple(snake for _, snake in self._entry(0, cmd).names)

    # ------------------------------------------------------------------ decode
    def decode(self, msg: can.Message) -> Decoded | None:
        """Decode one frame; see the module docstring for the rules.

        Raises
        ------
        DecodeError
            Malformed frame of a known id (never for an unknown id).
        """
        if msg.is_error_frame:
            raise DecodeError("error frame")
        if msg.is_extended_id:
            return None
        entry = self._by_id.get(msg.arbitration_id)
        if entry is None:
            return None
        if msg.is_fd:
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): CAN FD frame")
        if msg.is_remote_frame:
            if entry.requestable:
                return Decoded(entry.node_id, entry.cmd, _EMPTY, True)
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): remote frame where "
                              f"a data frame is expected")
        data = bytes(msg.data)
        if len(data) != entry.dlc:
            if not data and entry.requestable:
                return Decoded(entry.node_id, entry.cmd, _EMPTY, True)
            if entry.cmd in _SHORT_OK and _SHORT_MIN_DLC <= len(data) < entry.dlc:
                return self._decode_data(entry, data.ljust(entry.dlc, b"\0"))
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): DLC {len(data)}, "
                              f"expected {entry.dlc}")
        if entry.fast is None and entry.names:
            # Bit fields (the heartbeat) go through cantools, ~10x the cost of a struct layout;
            # a drive repeats the same few payloads, and a Decoded is immutable: decode each once.
            key = (msg.arbitration_id, data)
            hit = self._decoded.get(key)
            if hit is None:
                hit = self._decode_data(entry, data)
                if len(self._decoded) >= _DECODED_KEPT:
                    self._decoded.clear()
                self._decoded[key] = hit
            return hit
        return self._decode_data(entry, data)

    @staticmethod
    def _decode_data(entry: _Entry, data: bytes) -> Decoded:
        """Decode a data frame of the right length (the rules of :meth:`decode`)."""
        if not entry.names:
            return Decoded(entry.node_id, entry.cmd, _EMPTY, False)
        fast = entry.fast
        if fast is not None:
            values = dict(zip(entry.snakes, fast.unpack(data), strict=True))
            # _check_values over the keys that have a check only: the same order, the same answer.
            for key, real, allowed, rng in entry.checks:
                why = _violation(entry.cmd, key, values[key], real, allowed, rng)
                if why is not None:
                    raise DecodeError(why)
            return Decoded(entry.node_id, entry.cmd, MappingProxyType(values), False)
        else:
            raw = entry.message.decode(data, decode_choices=False, scaling=True)
            assert isinstance(raw, Mapping)  # not a container message (none in our DBCs)
            numbers = cast(Mapping[str, int | float], raw)  # decode_choices=False: numbers only
            values = {snake: numbers[dbc] for dbc, snake in entry.names}
        why = _check_values(entry, values)
        if why is not None:
            raise DecodeError(why)
        return Decoded(entry.node_id, entry.cmd, MappingProxyType(values), False)

    def is_host_to_drive(self, cmd: Cmd | str) -> bool:
        """True for commands the host sends (Set_*, Estop, Clear_Errors)."""
        return self._entry(0, cmd).host_to_drive

    # ------------------------------------------------------------------ encode
    def encode(self, node_id: int, cmd: Cmd | str,
               values: Mapping[str, int | float] | None = None) -> can.Message:
        """Encode a data frame through cantools (all signals of ``cmd`` required).

        Raises
        ------
        EncodeError
            Bad node id, unknown command, missing or extra key, illegal value.
        """
        entry = self._entry(node_id, cmd)
        vals = dict(values or {})
        expected = {snake for _, snake in entry.names}
        if set(vals) != expected:
            raise EncodeError(f"{entry.cmd} needs exactly {sorted(expected)}, got {sorted(vals)}")
        for key, val in vals.items():
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise EncodeError(f"{entry.cmd}.{key} must be a number, got {val!r}")
            if key not in entry.floats and not float(val).is_integer():
                raise EncodeError(f"{entry.cmd}.{key} must be an integer, got {val!r}")
        why = _check_values(entry, vals)
        if why is not None:
            raise EncodeError(why)
        try:
            data = entry.message.encode({dbc: vals[snake] for dbc, snake in entry.names},
                                        scaling=True, strict=True) if entry.names else b""
        except (cantools.database.EncodeError, OverflowError, ValueError) as exc:
            raise EncodeError(f"{entry.cmd}: {exc}") from exc
        return can.Message(arbitration_id=entry.message.frame_id, data=data,
                           is_extended_id=False)

    def request(self, node_id: int, cmd: Cmd | str) -> can.Message:
        """RTR request for a Get_ message, DLC = the reply's length."""
        entry = self._entry(node_id, cmd)
        if not entry.requestable:
            raise EncodeError(f"{entry.cmd} cannot be requested")
        return can.Message(arbitration_id=entry.message.frame_id, is_remote_frame=True,
                           dlc=entry.dlc, is_extended_id=False)

    # ---------------------------------------------------- typed, host -> drive
    @staticmethod
    def _node(node_id: int) -> int:
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 0 <= node_id <= MAX_NODE_ID:
            raise EncodeError(f"node_id must be an int in 0..{MAX_NODE_ID}, got {node_id!r}")
        return node_id << 5

    def set_input_vel(self, node_id: int, vel_turns_per_s: float,
                      torque_ff_nm: float = 0.0) -> can.Message:
        """Set_Input_Vel (0x0D): velocity setpoint and torque feed-forward."""
        return self._f32_pair(node_id, 0x0D, "Set_Input_Vel", vel_turns_per_s, torque_ff_nm)

    def _f32_pair(self, node_id: int, cmd_id: int, name: str, a: float, b: float) -> can.Message:
        """A frame of two little-endian float32 (the hot-path encoders, struct-packed)."""
        if not (math.isfinite(a) and math.isfinite(b)):
            raise EncodeError(f"{name} values must be finite, got {a!r}, {b!r}")
        try:
            data = _F32X2.pack(a, b)
        except (OverflowError, struct.error) as exc:
            raise EncodeError(f"{name}: {exc}") from exc
        return can.Message(arbitration_id=self._node(node_id) | cmd_id, data=data,
                           is_extended_id=False)

    def set_axis_state(self, node_id: int, state: int) -> can.Message:
        """Set_Axis_State (0x07): requested AxisState."""
        entry = self._entry(node_id, Cmd.SET_AXIS_STATE)
        if state not in entry.choices["axis_requested_state"] or isinstance(state, bool):
            raise EncodeError(f"Set_Axis_State: {state!r} is not an AxisState of {self.profile}")
        return can.Message(arbitration_id=entry.message.frame_id, data=_U32_PAD.pack(state),
                           is_extended_id=False)

    def set_controller_mode(self, node_id: int, control_mode: int,
                            input_mode: int) -> can.Message:
        """Set_Controller_Mode (0x0B)."""
        entry = self._entry(node_id, Cmd.SET_CONTROLLER_MODE)
        if control_mode not in entry.choices["control_mode"] or \
                input_mode not in entry.choices["input_mode"]:
            raise EncodeError(f"Set_Controller_Mode: illegal modes {control_mode!r}, {input_mode!r}")
        return can.Message(arbitration_id=entry.message.frame_id,
                           data=_U32X2.pack(control_mode, input_mode), is_extended_id=False)

    def set_limits(self, node_id: int, vel_limit_turns_per_s: float,
                   current_limit_a: float) -> can.Message:
        """Set_Limits (0x0F): velocity limit and current limit, both >= 0."""
        if not (_finite(vel_limit_turns_per_s, current_limit_a)
                and vel_limit_turns_per_s >= 0.0 and current_limit_a >= 0.0):
            raise EncodeError(f"Set_Limits values must be finite and >= 0, got "
                              f"{vel_limit_turns_per_s!r}, {current_limit_a!r}")
        try:
            data = _F32X2.pack(vel_limit_turns_per_s, current_limit_a)
        except (OverflowError, struct.error) as exc:
            raise EncodeError(f"Set_Limits: {exc}") from exc
        return can.Message(arbitration_id=self._node(node_id) | 0x0F, data=data,
                           is_extended_id=False)

    def clear_errors(self, node_id: int, *, identify: bool = False) -> can.Message:
        """Clear_Errors (0x18): 0.6 carries the identify byte, 0.5.6 no payload."""
        if self._clear_errors_dlc == 0:
            if identify:
                raise EncodeError(f"Clear_Errors has no identify flag in {self.profile}")
            data = b""
        else:
            data = b"\x01" if identify else b"\x00"
        return can.Message(arbitration_id=self._node(node_id) | 0x18, data=data,
                           is_extended_id=False)

    def estop(self, node_id: int) -> can.Message:
        """Estop (0x02), no payload."""
        return can.Message(arbitration_id=self._node(node_id) | 0x02, data=b"",
                           is_extended_id=False)

    def set_input_pos(self, node_id: int, pos_turns: float, vel_ff_turns_per_s: float = 0.0,
                      torque_ff_nm: float = 0.0) -> can.Message:
        """Set_Input_Pos (0x0C): position setpoint, feed-forwards in steps of 0.001."""
        return self.encode(node_id, Cmd.SET_INPUT_POS, {
            "input_pos": pos_turns, "vel_ff": vel_ff_turns_per_s, "torque_ff": torque_ff_nm})

    def reboot(self, node_id: int, action: int = 0) -> can.Message:
        """Reboot (0x16). 0.6: ``action`` 0 reboot, 1 save_configuration, 2
        erase_configuration, 3 enter DFU; 0.5.6 has no payload (action 0 only)."""
        if self.dlc(Cmd.REBOOT) == 0:
            if action != 0:
                raise EncodeError(f"Reboot has no action byte in {self.profile}")
            return self.encode(node_id, Cmd.REBOOT, {})
        return self.encode(node_id, Cmd.REBOOT, {"action": action})

    # ---------------------------------------------------- typed, drive -> host
    def encoder_estimates(self, node_id: int, pos_turns: float,
                          vel_turns_per_s: float) -> can.Message:
        """Get_Encoder_Estimates (0x09) reply / cyclic frame."""
        return self._f32_pair(node_id, 0x09, "Get_Encoder_Estimates", pos_turns, vel_turns_per_s)

    def bus_voltage_current(self, node_id: int, bus_voltage_v: float,
                            bus_current_a: float) -> can.Message:
        """Get_Bus_Voltage_Current (0x17) reply / cyclic frame."""
        return self.encode(node_id, Cmd.GET_BUS_VOLTAGE_CURRENT,
                           {"bus_voltage": bus_voltage_v, "bus_current": bus_current_a})

    def heartbeat(self, node_id: int, axis_error: int, axis_state: int, *,
                  procedure_result: int = 0, trajectory_done: bool = False,
                  motor_error_flag: bool = False, encoder_error_flag: bool = False,
                  controller_error_flag: bool = False) -> can.Message:
        """Heartbeat (0x01). ``procedure_result`` is 0.6 only; the three error
        flags are 0.5.6 only (a non-default value for the other profile raises)."""
        values: dict[str, int | float] = {"axis_error": axis_error, "axis_state": axis_state,
                                          "trajectory_done_flag": int(trajectory_done)}
        if self.profile == "odrive-0.6":
            if motor_error_flag or encoder_error_flag or controller_error_flag:
                raise EncodeError("the 0.6 heartbeat has no error flags")
            values["procedure_result"] = procedure_result
        else:
            if procedure_result:
                raise EncodeError("the 0.5.6 heartbeat has no procedure_result")
            values.update(motor_error_flag=int(motor_error_flag),
                          encoder_error_flag=int(encoder_error_flag),
                          controller_error_flag=int(controller_error_flag))
        return self.encode(node_id, Cmd.HEARTBEAT, values)


_CODECS: dict[str, Codec] = {}
_CODECS_LOCK = threading.Lock()


def get_codec(profile: str = DEFAULT_PROFILE) -> Codec:
    """The process-wide :class:`Codec` of ``profile`` (the DBC is compiled once)."""
    codec = _CODECS.get(profile)
    if codec is not None:
        return codec
    if profile not in PROFILES:
        raise LinkError(f"unknown CANSimple profile {profile!r} (known: {', '.join(PROFILES)})")
    with _CODECS_LOCK:  # an emulator thread and the loop may ask at the same time
        if profile not in _CODECS:
            _CODECS[profile] = Codec(profile)
        return _CODECS[profile]
