"""ODrive CANSimple vocabulary: profiles, command names and ids, enumerations, a decoded frame.

Everything both sides of the wire (the host's drive client and the bench's
drive emulator) name frames and values by. Frames carry standard 11-bit ids
``node_id << 5 | cmd_id`` (:data:`CMD_IDS`), little-endian, float32 in turns
and turns/s. The layouts themselves come from the project's DBCs
(:mod:`link.odrive.messages`); the codec is :mod:`link.odrive.codec`.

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
    (0.6): identify; Address (0.6): node_id, serial_number (48 bit); Estop,
    Enter_DFU_Mode (0.6): none.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum
from types import MappingProxyType
from typing import Final

PROFILES: Final = ("odrive-0.6", "odrive-0.5.6")
DEFAULT_PROFILE: Final = "odrive-0.6"
MAX_NODE_ID: Final = 63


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
    ADDRESS = "Address"                            # 0x06, 0.6 (both ways)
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
    ENTER_DFU_MODE = "Enter_DFU_Mode"              # 0x1F, 0.6


CMD_IDS: Final[Mapping[Cmd, int]] = MappingProxyType({
    Cmd.GET_VERSION: 0x00, Cmd.HEARTBEAT: 0x01, Cmd.ESTOP: 0x02, Cmd.GET_ERROR: 0x03,
    Cmd.GET_MOTOR_ERROR: 0x03, Cmd.RX_SDO: 0x04, Cmd.GET_ENCODER_ERROR: 0x04, Cmd.TX_SDO: 0x05,
    Cmd.ADDRESS: 0x06,
    Cmd.SET_AXIS_STATE: 0x07, Cmd.GET_ENCODER_ESTIMATES: 0x09, Cmd.SET_CONTROLLER_MODE: 0x0B,
    Cmd.SET_INPUT_POS: 0x0C, Cmd.SET_INPUT_VEL: 0x0D, Cmd.SET_INPUT_TORQUE: 0x0E, Cmd.SET_LIMITS: 0x0F,
    Cmd.SET_TRAJ_VEL_LIMIT: 0x11, Cmd.SET_TRAJ_ACCEL_LIMITS: 0x12, Cmd.SET_TRAJ_INERTIA: 0x13,
    Cmd.GET_IQ: 0x14, Cmd.GET_TEMPERATURE: 0x15, Cmd.REBOOT: 0x16, Cmd.GET_BUS_VOLTAGE_CURRENT: 0x17,
    Cmd.CLEAR_ERRORS: 0x18, Cmd.SET_ABSOLUTE_POSITION: 0x19, Cmd.SET_LINEAR_COUNT: 0x19,
    Cmd.SET_POS_GAIN: 0x1A, Cmd.SET_VEL_GAINS: 0x1B, Cmd.GET_TORQUES: 0x1C, Cmd.GET_POWERS: 0x1D,
    Cmd.GET_CONTROLLER_ERROR: 0x1D, Cmd.ENTER_DFU_MODE: 0x1F,
})

#: The node id every 0.6 drive takes frames on besides its own (broadcast), and the id of a drive
#: that has none (unaddressed); ODrive's 0.6 discovery uses both (see :mod:`link.odrive.address`).
BROADCAST_NODE_ID: Final = 0x3F

#: Host commands that move a wheel or change how it is driven: received from another host
#: on our node ids, they mean a second master on the bus (see :mod:`link.odrive.pair`).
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

