"""The words of CANopen (CiA 301) and of its drive profile (CiA 402) that both sides of the bus use.

Pure data and pure functions: COB-IDs of the pre-defined connection set,
NMT commands and states, the object indices this project reads and writes,
the 402 state machine's states as the statusword shows them
(:func:`state_of`) and as a drive builds the statusword
(:func:`statusword_of`), the device control commands a controlword carries
(:func:`command_of`), and the emergency codes the project raises. The robot
side (:mod:`link.cia402`) and the emulated drive
(:mod:`hil_sim.emulator.cia402`) share them, so the two cannot drift apart.

References: CiA 301 v4.2 (NMT, heartbeat, SYNC, EMCY, SDO, PDO; table 21
for the emergency codes), CiA 402-2 v4 (the state machine, section 6.3: the
statusword bit patterns of its table 30 and the controlword commands of its
table 31).
"""

from __future__ import annotations

import enum
from typing import Final

# ------------------------------------------------------------------ CiA 301: COB-IDs (pre-defined set)
NMT_COB_ID: Final = 0x000
SYNC_COB_ID: Final = 0x080
EMCY_BASE: Final = 0x080
TPDO1_BASE: Final = 0x180
RPDO1_BASE: Final = 0x200
TPDO2_BASE: Final = 0x280
SDO_TX_BASE: Final = 0x580  # server -> client (the drive answers)
SDO_RX_BASE: Final = 0x600  # client -> server (the master asks)
HEARTBEAT_BASE: Final = 0x700

#: COB-ID bits of a PDO communication parameter (sub-index 1).
PDO_NOT_VALID: Final = 1 << 31
PDO_RTR_NOT_ALLOWED: Final = 1 << 30
PDO_COB_ID_MASK: Final = 0x7FF

#: Node ids a CANopen node may have (0 is the NMT broadcast).
NODE_ID_MIN: Final = 1
NODE_ID_MAX: Final = 127


class NmtCommand(enum.IntEnum):
    """The NMT command specifiers (byte 0 of a frame on COB-ID 0)."""

    START = 0x01
    STOP = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(enum.IntEnum):
    """NMT states as the heartbeat reports them (its byte 0, toggle bit masked)."""

    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


def nmt_state_name(code: int) -> str:
    """``"OPERATIONAL"`` for 5, ``"UNKNOWN 0x12"`` for a code no NMT state has."""
    try:
        return NmtState(code).name
    except ValueError:
        return f"UNKNOWN 0x{code:02X}"


# ------------------------------------------------------------------ object indices
DEVICE_TYPE: Final = 0x1000
ERROR_REGISTER: Final = 0x1001
DEVICE_NAME: Final = 0x1008
STORE_PARAMETERS: Final = 0x1010
PRODUCER_HEARTBEAT_TIME: Final = 0x1017
IDENTITY: Final = 0x1018
RPDO1_COMM: Final = 0x1400
RPDO1_MAPPING: Final = 0x1600
TPDO1_COMM: Final = 0x1800
TPDO2_COMM: Final = 0x1801
TPDO1_MAPPING: Final = 0x1A00
TPDO2_MAPPING: Final = 0x1A01
ABORT_CONNECTION_OPTION: Final = 0x6007
ERROR_CODE: Final = 0x603F
CONTROLWORD: Final = 0x6040
STATUSWORD: Final = 0x6041
QUICK_STOP_OPTION: Final = 0x605A
MODES_OF_OPERATION: Final = 0x6060
MODES_DISPLAY: Final = 0x6061
POSITION_ACTUAL: Final = 0x6064
VELOCITY_ACTUAL: Final = 0x606C
DC_LINK_VOLTAGE: Final = 0x6079  # mV
MAX_PROFILE_VELOCITY: Final = 0x607F
POSITION_ENCODER_RESOLUTION: Final = 0x608F  # sub 1 increments per sub 2 motor revolutions
TARGET_VELOCITY: Final = 0x60FF
SUPPORTED_DRIVE_MODES: Final = 0x6502

#: The signature written to 0x1010 sub 1 to store the parameters ("save", little-endian).
SAVE_SIGNATURE: Final = 0x65766173
#: CiA 402 device type of a servo drive: profile 402 (0x0192) with type 0x0002 in bits 16..23.
DEVICE_TYPE_SERVO_DRIVE: Final = 0x0002_0192
#: Modes of operation (0x6060): profile velocity.
MODE_PROFILE_VELOCITY: Final = 3
#: 0x6502 bit of profile velocity mode.
SUPPORTS_PROFILE_VELOCITY: Final = 1 << 2

# ------------------------------------------------------------------ CiA 301 table 21: emergency codes
EMCY_NO_ERROR: Final = 0x0000  # the "error reset / no error" EMCY
EMCY_GENERIC: Final = 0x1000
EMCY_CONTINUOUS_OVERCURRENT: Final = 0x2310
EMCY_COMMUNICATION: Final = 0x8100
EMCY_HEARTBEAT: Final = 0x8130
EMCY_RECOVERED_FROM_BUS_OFF: Final = 0x8140
EMCY_PDO_LENGTH: Final = 0x8210
EMCY_RPDO_TIMEOUT: Final = 0x8250
EMCY_VELOCITY_CONTROLLER: Final = 0x8400  # CiA 402: velocity speed controller (overspeed)

#: 0x1001 bits: generic error, communication error.
ERROR_REGISTER_GENERIC: Final = 0x01
ERROR_REGISTER_COMMUNICATION: Final = 0x10


# ------------------------------------------------------------------ CiA 402: the state machine
class State402(enum.Enum):
    """A CiA 402 state; ``value`` is the name canopen's ``BaseNode402.state`` uses."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


#: CiA 402-2 table 30: (mask, value) of the statusword bits 0..3, 5 and 6 for each state.
STATUSWORD_PATTERNS: Final[tuple[tuple[State402, int, int], ...]] = (
    (State402.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State402.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State402.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State402.SWITCHED_ON, 0x6F, 0x23),
    (State402.OPERATION_ENABLED, 0x6F, 0x27),
    (State402.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State402.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State402.FAULT, 0x4F, 0x08),
)

SW_VOLTAGE_ENABLED: Final = 1 << 4
SW_WARNING: Final = 1 << 7
SW_REMOTE: Final = 1 << 9
SW_TARGET_REACHED: Final = 1 << 10
SW_SPEED_ZERO: Final = 1 << 12  # profile velocity mode: the speed is 0

FAULT_STATES: Final = frozenset({State402.FAULT, State402.FAULT_REACTION_ACTIVE})


def state_of(statusword: int) -> State402 | None:
    """The 402 state a statusword shows (table 30); ``None`` for a pattern no state has."""
    for state, mask, value in STATUSWORD_PATTERNS:
        if statusword & mask == value:
            return state
    return None


def statusword_of(state: State402, *, voltage_enabled: bool = False, warning: bool = False,
                  target_reached: bool = False, speed_zero: bool = False) -> int:
    """The statusword a drive in ``state`` sends: the state's pattern, "remote" set, and the flags given."""
    for s, _mask, value in STATUSWORD_PATTERNS:
        if s is state:
            word = value | SW_REMOTE
            break
    if voltage_enabled:
        word |= SW_VOLTAGE_ENABLED
    if warning:
        word |= SW_WARNING
    if target_reached:
        word |= SW_TARGET_REACHED
    if speed_zero:
        word |= SW_SPEED_ZERO
    return word


# Controlwords of the device control commands (table 31), as a master sends them.
CW_DISABLE_VOLTAGE: Final = 0x0000
CW_QUICK_STOP: Final = 0x0002
CW_SHUTDOWN: Final = 0x0006
CW_SWITCH_ON: Final = 0x0007  # also "disable operation"
CW_ENABLE_OPERATION: Final = 0x000F  # also "switch on + enable operation"
CW_FAULT_RESET: Final = 0x0080


class Command(enum.Enum):
    """A device control command, as the drive reads it from the controlword (bits 0..3 and 7)."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on"  # also "disable operation" (from OPERATION ENABLED)
    ENABLE_OPERATION = "enable operation"  # also "switch on + enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"
    FAULT_RESET = "fault reset"
    NONE = "none"  # the rest of a fault reset's pattern, or no command


def command_of(controlword: int, previous: int) -> Command:
    """The command of ``controlword`` (table 31); a fault reset is bit 7's rising edge from ``previous``.

    Bits (7, 3, 2, 1, 0): shutdown ``0 x 1 1 0``, switch on ``0 0 1 1 1``,
    enable operation ``0 1 1 1 1``, disable voltage ``0 x x 0 x``, quick
    stop ``0 x 0 1 x``. Bit 7 held high after its edge is no command.
    """
    if controlword & 0x80:
        return Command.FAULT_RESET if not previous & 0x80 else Command.NONE
    if not controlword & 0x02:
        return Command.DISABLE_VOLTAGE
    if not controlword & 0x04:
        return Command.QUICK_STOP
    if not controlword & 0x01:
        return Command.SHUTDOWN
    return Command.ENABLE_OPERATION if controlword & 0x08 else Command.SWITCH_ON
