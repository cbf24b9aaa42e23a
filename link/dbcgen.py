"""The project's own CANSimple DBCs, written from the protocol facts.

This module is the protocol table (messages, signals, value tables) for the
two profiles and renders it as DBC text. The rendered files are committed as
``link/dbc/odrive-0.6.dbc`` and ``link/dbc/odrive-0.5.6.dbc``; at run time
:mod:`link.odrive.messages` loads those files with cantools and nothing here.
Regenerate after editing the table with::

    python -m link.dbcgen

(a test fails when the committed files and this table disagree).

Sources: ODrive's CANSimple protocol documentation and firmware for 0.5.x,
ODrive's published 0.5.6 DBC, and for 0.6 the layouts of ``ros_odrive``'s
``can_simple_messages.hpp``. The 0.5.6 DBC here differs from ODrive's own on
purpose: Estop (0x02) is present, Set_Input_Vel's unit strings are right
(ODrive's swaps them), Get_Motor_Error is 64 bits wide (as the firmware sends
it; ODrive's declares 32) and every node id 0..63 is covered (ODrive's files
cover 0..7). ``tests/link/test_cansimple.py`` checks both tables against
ODrive's published DBCs of each line (0.5.6 and 0.6.10, as the ``odrive-can``
package ships them): same layout for every message both describe, and the
differences above are the only ones.

Notes
-----
* Frame id = ``node_id << 5 | cmd_id`` (standard 11-bit), all signals
  little-endian (``@1``), floats are IEEE float32 (``SIG_VALTYPE_ ... 1``).
* Value tables (``VAL_``) are written for enumerations only (AxisState,
  ControlMode, InputMode, ProcedureResult); the codec treats them as the
  legal set. Error words are bitfields and get no value table.
* ``[min|max]`` is written only where the protocol has a range the codec
  enforces (limits are >= 0, 1-bit and 8-bit flags); ``[0|0]`` means none.
* The lengths a receiver takes are two message attributes of ours,
  ``MinDLC`` and ``MaxDLC`` (``BO_``'s own DLC is the length a sender
  sends), defaulting to 0 and 8 and written for each message that takes
  other lengths. A drive takes a host->drive command of any
  length 0..8: ODrive's firmware reads the bytes each handler needs from
  its receive buffer and never looks at the DLC (0.5.6's
  ``can_simple.cpp``; 0.6's handlers are generated from the DBC and decode
  the payload buffer the same way, and ODrive's own 0.6 examples send a
  4-byte Set_Axis_State, a 1-byte Clear_Errors and Reboot, a 7-byte Address
  and RxSdo cut after the value). Bytes not sent read as zero here (the
  firmware reads whatever its buffer holds there; ODrive's senders always
  send what the handler reads). A drive->host message is taken at its own
  length only (ODrive sends full frames), TxSdo from 4 bytes (the value
  field cut short, as for RxSdo).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

NODE_IDS = range(64)
HOST = "Master"
PROFILES = ("odrive-0.6", "odrive-0.5.6")

AXIS_STATES_056: dict[int, str] = {
    0: "UNDEFINED", 1: "IDLE", 2: "STARTUP_SEQUENCE", 3: "FULL_CALIBRATION_SEQUENCE",
    4: "MOTOR_CALIBRATION", 6: "ENCODER_INDEX_SEARCH", 7: "ENCODER_OFFSET_CALIBRATION",
    8: "CLOSED_LOOP_CONTROL", 9: "LOCKIN_SPIN", 10: "ENCODER_DIR_FIND", 11: "HOMING",
    12: "ENCODER_HALL_POLARITY_CALIBRATION", 13: "ENCODER_HALL_PHASE_CALIBRATION",
}
AXIS_STATES_06: dict[int, str] = {
    **AXIS_STATES_056, 5: "SENSORLESS_CONTROL", 14: "ANTICOGGING_CALIBRATION",
    15: "HARMONIC_CALIBRATION", 16: "HARMONIC_CALIBRATION_COMMUTATION",
}
CONTROL_MODES: dict[int, str] = {
    0: "VOLTAGE_CONTROL", 1: "TORQUE_CONTROL", 2: "VELOCITY_CONTROL", 3: "POSITION_CONTROL",
}
INPUT_MODES: dict[int, str] = {
    0: "INACTIVE", 1: "PASSTHROUGH", 2: "VEL_RAMP", 3: "POS_FILTER", 4: "MIX_CHANNELS",
    5: "TRAP_TRAJ", 6: "TORQUE_RAMP", 7: "MIRROR", 8: "TUNING",
}
PROCEDURE_RESULTS: dict[int, str] = {
    0: "SUCCESS", 1: "BUSY", 2: "CANCELLED", 3: "DISARMED", 4: "NO_RESPONSE",
    5: "POLE_PAIR_CPR_MISMATCH", 6: "PHASE_RESISTANCE_OUT_OF_RANGE",
    7: "PHASE_INDUCTANCE_OUT_OF_RANGE", 8: "UNBALANCED_PHASES", 9: "INVALID_MOTOR_TYPE",
    10: "ILLEGAL_HALL_STATE", 11: "TIMEOUT", 12: "HOMING_WITHOUT_ENDSTOP", 13: "INVALID_STATE",
    14: "NOT_CALIBRATED", 15: "NOT_CONVERGING",
}

F32_MAX = "3.4028235E+38"
#: (MinDLC, MaxDLC) of a message that does not say (the lengths a drive takes a command at).
DLC_DEFAULT = (0, 8)


@dataclass(frozen=True, slots=True)
class SignalDef:
    """One signal: little-endian, ``kind`` is ``"uint"``, ``"int"`` (signed) or ``"float"`` (f32);
    the physical value is ``raw * scale``."""

    name: str
    start: int
    length: int
    kind: str = "uint"
    unit: str = ""
    minimum: str = "0"
    maximum: str = "0"
    choices: dict[int, str] | None = None
    scale: str = "1"


@dataclass(frozen=True, slots=True)
class MessageDef:
    """One CANSimple message; ``sender`` is ``"host"`` or ``"drive"``; ``min_dlc`` the shortest frame a
    receiver takes (``None``: 0 for a host->drive command, the DLC for a drive->host message)."""

    cmd_id: int
    name: str
    dlc: int
    sender: str
    signals: tuple[SignalDef, ...] = ()
    cycle_time_ms: int | None = None
    min_dlc: int | None = None

    @property
    def dlc_range(self) -> tuple[int, int]:
        """(MinDLC, MaxDLC): the lengths a receiver takes (see the module docstring)."""
        if self.sender == "host":
            return (0 if self.min_dlc is None else self.min_dlc), 8
        return (self.dlc if self.min_dlc is None else self.min_dlc), self.dlc


def _f32(name: str, start: int, unit: str, *, non_negative: bool = False) -> SignalDef:
    return SignalDef(name, start, 32, "float", unit,
                     "0" if non_negative else "-" + F32_MAX, F32_MAX)


def _u32(name: str, start: int, choices: dict[int, str] | None = None) -> SignalDef:
    if choices is None:
        return SignalDef(name, start, 32)
    return SignalDef(name, start, 32, minimum=str(min(choices)), maximum=str(max(choices)),
                     choices=choices)


def _u8(name: str, start: int, choices: dict[int, str] | None = None) -> SignalDef:
    lo, hi = (min(choices), max(choices)) if choices else (0, 255)
    return SignalDef(name, start, 8, minimum=str(lo), maximum=str(hi), choices=choices)


def _flag(name: str, start: int) -> SignalDef:
    return SignalDef(name, start, 1, minimum="0", maximum="1")


def _u16(name: str, start: int) -> SignalDef:
    return SignalDef(name, start, 16, minimum="0", maximum="65535")


def _i16_milli(name: str, start: int, unit: str) -> SignalDef:
    """A signed 16-bit field in thousandths (Set_Input_Pos feed-forwards: -32.768..32.767)."""
    return SignalDef(name, start, 16, "int", unit, "-32.768", "32.767", scale="0.001")


REBOOT_ACTIONS: dict[int, str] = {
    0: "reboot", 1: "save_configuration", 2: "erase_configuration", 3: "enter_dfu_mode",
}
SDO_OPCODES: dict[int, str] = {0: "READ", 1: "WRITE"}


def _common(axis_states: dict[int, str]) -> list[MessageDef]:
    """Messages with the same id and layout in both profiles."""
    return [
        MessageDef(0x02, "Estop", 0, "host"),
        MessageDef(0x07, "Set_Axis_State", 8, "host",
                   (_u32("Axis_Requested_State", 0, axis_states),)),
        MessageDef(0x09, "Get_Encoder_Estimates", 8, "drive",
                   (_f32("Pos_Estimate", 0, "turns"), _f32("Vel_Estimate", 32, "turns/s")),
                   cycle_time_ms=10),
        MessageDef(0x0B, "Set_Controller_Mode", 8, "host",
                   (_u32("Control_Mode", 0, CONTROL_MODES), _u32("Input_Mode", 32, INPUT_MODES))),
        MessageDef(0x0C, "Set_Input_Pos", 8, "host",
                   (_f32("Input_Pos", 0, "turns"), _i16_milli("Vel_FF", 32, "turns/s"),
                    _i16_milli("Torque_FF", 48, "Nm"))),
        MessageDef(0x0D, "Set_Input_Vel", 8, "host",
                   (_f32("Input_Vel", 0, "turns/s"), _f32("Input_Torque_FF", 32, "Nm"))),
        MessageDef(0x0E, "Set_Input_Torque", 8, "host", (_f32("Input_Torque", 0, "Nm"),)),
        MessageDef(0x0F, "Set_Limits", 8, "host",
                   (_f32("Velocity_Limit", 0, "turns/s", non_negative=True),
                    _f32("Current_Limit", 32, "A", non_negative=True))),
        MessageDef(0x11, "Set_Traj_Vel_Limit", 8, "host",
                   (_f32("Traj_Vel_Limit", 0, "turns/s", non_negative=True),)),
        MessageDef(0x12, "Set_Traj_Accel_Limits", 8, "host",
                   (_f32("Traj_Accel_Limit", 0, "turns/s^2", non_negative=True),
                    _f32("Traj_Decel_Limit", 32, "turns/s^2", non_negative=True))),
        MessageDef(0x13, "Set_Traj_Inertia", 8, "host", (_f32("Traj_Inertia", 0, "Nm/(turns/s^2)"),)),
        MessageDef(0x14, "Get_Iq", 8, "drive",
                   (_f32("Iq_Setpoint", 0, "A"), _f32("Iq_Measured", 32, "A"))),
        MessageDef(0x17, "Get_Bus_Voltage_Current", 8, "drive",
                   (_f32("Bus_Voltage", 0, "V"), _f32("Bus_Current", 32, "A"))),
        MessageDef(0x1A, "Set_Pos_Gain", 8, "host", (_f32("Pos_Gain", 0, "(turns/s)/turn"),)),
        MessageDef(0x1B, "Set_Vel_Gains", 8, "host",
                   (_f32("Vel_Gain", 0, "Nm/(turns/s)"), _f32("Vel_Integrator_Gain", 32, "Nm/turn"))),
    ]


def messages(profile: str) -> list[MessageDef]:
    """The message table of ``profile``, sorted by command id."""
    if profile == "odrive-0.6":
        msgs = _common(AXIS_STATES_06) + [
            MessageDef(0x00, "Get_Version", 8, "drive", tuple(
                _u8(n, 8 * i) for i, n in enumerate((
                    "Protocol_Version", "Hw_Version_Major", "Hw_Version_Minor",
                    "Hw_Version_Variant", "Fw_Version_Major", "Fw_Version_Minor",
                    "Fw_Version_Revision", "Fw_Version_Unreleased"))),
            ),
            MessageDef(0x01, "Heartbeat", 8, "drive", (
                _u32("Axis_Error", 0),
                _u8("Axis_State", 32, AXIS_STATES_06),
                _u8("Procedure_Result", 40, PROCEDURE_RESULTS),
                _flag("Trajectory_Done_Flag", 48),
            ), cycle_time_ms=100),
            MessageDef(0x03, "Get_Error", 8, "drive",
                       (_u32("Active_Errors", 0), _u32("Disarm_Reason", 32))),
            # Generic parameter access: Value is the endpoint's bytes as a u32 (link.odrive.sdo types it).
            MessageDef(0x04, "RxSdo", 8, "host",
                       (_u8("Opcode", 0, SDO_OPCODES), _u16("Endpoint_ID", 8), _u8("Reserved", 24),
                        _u32("Value", 32))),
            MessageDef(0x05, "TxSdo", 8, "drive",
                       (_u8("Reserved0", 0), _u16("Endpoint_ID", 8), _u8("Reserved1", 24),
                        _u32("Value", 32)), min_dlc=4),
            # Discovery and addressing by serial number (both ways on one id: an RTR or empty
            # frame asks, a data frame from the host assigns, a drive answers with its own).
            MessageDef(0x06, "Address", 8, "host",
                       (_u8("Node_ID", 0), SignalDef("Serial_Number", 8, 48))),
            MessageDef(0x15, "Get_Temperature", 8, "drive",
                       (_f32("FET_Temperature", 0, "degC"), _f32("Motor_Temperature", 32, "degC"))),
            MessageDef(0x16, "Reboot", 1, "host", (_u8("Action", 0, REBOOT_ACTIONS),)),
            MessageDef(0x18, "Clear_Errors", 1, "host",
                       (SignalDef("Identify", 0, 8, minimum="0", maximum="1"),)),
            MessageDef(0x19, "Set_Absolute_Position", 8, "host", (_f32("Position", 0, "turns"),)),
            MessageDef(0x1C, "Get_Torques", 8, "drive",
                       (_f32("Torque_Target", 0, "Nm"), _f32("Torque_Estimate", 32, "Nm"))),
            MessageDef(0x1D, "Get_Powers", 8, "drive",
                       (_f32("Electrical_Power", 0, "W"), _f32("Mechanical_Power", 32, "W"))),
            MessageDef(0x1F, "Enter_DFU_Mode", 0, "host"),
        ]
    elif profile == "odrive-0.5.6":
        msgs = _common(AXIS_STATES_056) + [
            MessageDef(0x01, "Heartbeat", 8, "drive", (
                _u32("Axis_Error", 0),
                _u8("Axis_State", 32, AXIS_STATES_056),
                _flag("Motor_Error_Flag", 40),
                _flag("Encoder_Error_Flag", 48),
                _flag("Controller_Error_Flag", 56),
                _flag("Trajectory_Done_Flag", 63),
            ), cycle_time_ms=100),
            MessageDef(0x03, "Get_Motor_Error", 8, "drive",
                       (SignalDef("Motor_Error", 0, 64),)),
            MessageDef(0x04, "Get_Encoder_Error", 8, "drive", (_u32("Encoder_Error", 0),)),
            MessageDef(0x16, "Reboot", 0, "host"),
            MessageDef(0x18, "Clear_Errors", 0, "host"),
            MessageDef(0x19, "Set_Linear_Count", 8, "host",
                       (SignalDef("Position", 0, 32, "int", "counts", "-2147483648", "2147483647"),)),
            MessageDef(0x1D, "Get_Controller_Error", 8, "drive", (_u32("Controller_Error", 0),)),
        ]
    else:
        raise ValueError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")
    return sorted(msgs, key=lambda m: m.cmd_id)


_NS = """NS_ :
\tNS_DESC_
\tCM_
\tBA_DEF_
\tBA_
\tVAL_
\tBA_DEF_DEF_
\tSIG_VALTYPE_
"""


def _attribute_lines(msgs: list[MessageDef]) -> list[str]:
    """The ``BA_DEF_``/``BA_`` lines: cycle times, and the lengths a receiver takes."""
    out = ['BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;', 'BA_DEF_ BO_ "MinDLC" INT 0 8;',
           'BA_DEF_ BO_ "MaxDLC" INT 0 8;', 'BA_DEF_DEF_ "GenMsgCycleTime" 0;',
           f'BA_DEF_DEF_ "MinDLC" {DLC_DEFAULT[0]};', f'BA_DEF_DEF_ "MaxDLC" {DLC_DEFAULT[1]};']
    for node in NODE_IDS:
        for m in msgs:
            if m.cycle_time_ms is not None:
                out.append(f'BA_ "GenMsgCycleTime" BO_ {node << 5 | m.cmd_id} {m.cycle_time_ms};')
    for node in NODE_IDS:  # the defaults (0, 8) are a host->drive command's: written for the others
        for m in msgs:
            lo, hi = m.dlc_range
            if (lo, hi) != DLC_DEFAULT:
                out.append(f'BA_ "MinDLC" BO_ {node << 5 | m.cmd_id} {lo};')
                out.append(f'BA_ "MaxDLC" BO_ {node << 5 | m.cmd_id} {hi};')
    return out


def render(profile: str) -> str:
    """DBC text of ``profile`` for node ids 0..63."""
    msgs = messages(profile)
    drive = [f"ODrive_Axis{n}" for n in NODE_IDS]
    out = [f'VERSION "difftrack {profile}"', "", "", _NS, "BS_:", "",
           "BU_: " + " ".join([HOST, *drive]), "", ""]
    for node in NODE_IDS:
        for m in msgs:
            fid = node << 5 | m.cmd_id
            sender, receiver = (HOST, drive[node]) if m.sender == "host" else (drive[node], HOST)
            out.append(f"BO_ {fid} Axis{node}_{m.name}: {m.dlc} {sender}")
            for s in m.signals:
                sign = "+" if s.kind == "uint" else "-"
                out.append(f' SG_ {s.name} : {s.start}|{s.length}@1{sign} ({s.scale},0) '
                           f'[{s.minimum}|{s.maximum}] "{s.unit}" {receiver}')
            out.append("")
    out.append("")
    out.append(f'CM_ "ODrive CANSimple, profile {profile}, written by difftrack from the '
               f'protocol facts; frame id = node_id << 5 | cmd_id; little-endian; float32 in '
               f'turns and turns/s. Requests are RTR frames with the reply DLC.";')
    out.extend(_attribute_lines(msgs))
    for node in NODE_IDS:
        for m in msgs:
            for s in m.signals:
                if s.choices:
                    pairs = " ".join(f'{k} "{v}"' for k, v in sorted(s.choices.items()))
                    out.append(f"VAL_ {node << 5 | m.cmd_id} {s.name} {pairs} ;")
    for node in NODE_IDS:
        for m in msgs:
            for s in m.signals:
                if s.kind == "float":
                    out.append(f"SIG_VALTYPE_ {node << 5 | m.cmd_id} {s.name} : 1;")
    out.append("")
    return "\n".join(out)


def dbc_dir() -> Path:
    """Directory of the committed DBC files."""
    return Path(__file__).resolve().parent / "dbc"


def main(argv: list[str] | None = None) -> int:
    """Write both profiles' DBCs into :func:`dbc_dir`."""
    del argv
    for profile in PROFILES:
        path = dbc_dir() / f"{profile}.dbc"
        path.write_text(render(profile), encoding="ascii")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
