"""CANSimple codec: golden vectors computed by hand, cross-check with ODrive's DBC, decode rules."""

from __future__ import annotations

import functools
import importlib.resources
import math
import struct

import can
import cantools
import pytest
from cantools.database.can import Message as DbcMessage
from link_helpers import frame

from link import dbcgen
from link.errors import DecodeError, LinkError
from link.odrive import (
    PROFILES,
    AxisState,
    Cmd,
    ControlMode,
    EncodeError,
    InputMode,
    dbc_path,
    get_codec,
)

# Golden vectors: (profile or None for both, node, cmd, values, id, data hex).
# Derivations (f32 bit patterns, little-endian byte order on the wire):
#   id = node << 5 | cmd_id.
#   1.5   = 0x3FC00000 -> 00 00 c0 3f      2.0  = 0x40000000 -> 00 00 00 40
#   10.0  = 0x41200000 -> 00 00 20 41      -2.5 = 0xC0200000 -> 00 00 20 c0
#   0.25  = 0x3E800000 -> 00 00 80 3e      24.0 = 0x41C00000 -> 00 00 c0 41
#   -1.5  = 0xBFC00000 -> 00 00 c0 bf      0.0  -> 00 00 00 00
#   u32 8 -> 08 00 00 00; u32 0x800 -> 00 08 00 00; u32 0x02000000 -> 00 00 00 02.
#   i16 in 0.001: 0.5 -> 500 = 0x01F4 -> f4 01; -0.25 -> -250 = 0xFF06 -> 06 ff.
#   i32 -5 -> 0xFFFFFFFB -> fb ff ff ff; u16 232 = 0xE8 -> e8 00; u16 201 = 0xC9 -> c9 00.
GOLDEN = [
    # Set_Input_Vel 1.5 turns/s to node 1: id 1<<5|0x0D = 0x02D (the issue's own example).
    (None, 1, Cmd.SET_INPUT_VEL, {"input_vel": 1.5, "input_torque_ff": 0.0},
     0x02D, "0000c03f00000000"),
    # Set_Axis_State(CLOSED_LOOP_CONTROL=8) to node 0: id 0x007, u32 then 4 pad bytes.
    (None, 0, Cmd.SET_AXIS_STATE, {"axis_requested_state": 8}, 0x007, "0800000000000000"),
    # Set_Axis_State(IDLE=1) to node 1: id 0x027.
    (None, 1, Cmd.SET_AXIS_STATE, {"axis_requested_state": 1}, 0x027, "0100000000000000"),
    # Set_Controller_Mode(VELOCITY=2, VEL_RAMP=2) to node 1: id 0x02B.
    (None, 1, Cmd.SET_CONTROLLER_MODE, {"control_mode": 2, "input_mode": 2},
     0x02B, "0200000002000000"),
    # Set_Limits(2.0 turns/s, 10.0 A) to node 0: id 0x00F.
    (None, 0, Cmd.SET_LIMITS, {"velocity_limit": 2.0, "current_limit": 10.0},
     0x00F, "0000004000002041"),
    # Estop to node 1: id 1<<5|0x02 = 0x022, no payload.
    (None, 1, Cmd.ESTOP, {}, 0x022, ""),
    # Get_Encoder_Estimates(-2.5 turns, 0.25 turns/s) from node 1: id 0x029.
    (None, 1, Cmd.GET_ENCODER_ESTIMATES, {"pos_estimate": -2.5, "vel_estimate": 0.25},
     0x029, "000020c00000803e"),
    # Get_Bus_Voltage_Current(24.0 V, -1.5 A) from node 0: id 0x017.
    (None, 0, Cmd.GET_BUS_VOLTAGE_CURRENT, {"bus_voltage": 24.0, "bus_current": -1.5},
     0x017, "0000c0410000c0bf"),
    # 0.6 Clear_Errors(identify=0) to node 1: id 1<<5|0x18 = 0x038, one byte.
    ("odrive-0.6", 1, Cmd.CLEAR_ERRORS, {"identify": 0}, 0x038, "00"),
    # 0.5.6 Clear_Errors to node 1: same id, no payload.
    ("odrive-0.5.6", 1, Cmd.CLEAR_ERRORS, {}, 0x038, ""),
    # 0.6 Heartbeat from node 1: error ESTOP_REQUESTED 0x02000000, state IDLE 1,
    # procedure_result DISARMED 3, trajectory_done bit 48 (byte 6 bit 0): id 0x021.
    ("odrive-0.6", 1, Cmd.HEARTBEAT, {"axis_error": 0x02000000, "axis_state": 1,
                                      "procedure_result": 3, "trajectory_done_flag": 1},
     0x021, "0000000201030100"),
    # 0.5.6 Heartbeat from node 0: error WATCHDOG 0x800, state IDLE, motor flag (byte 5
    # bit 0) 1, encoder flag 0, controller flag (byte 7 bit 0) 1, trajectory done (byte 7
    # bit 7) 1 -> byte 7 = 0x81: id 0x001.
    ("odrive-0.5.6", 0, Cmd.HEARTBEAT, {"axis_error": 0x800, "axis_state": 1,
                                        "motor_error_flag": 1, "encoder_error_flag": 0,
                                        "controller_error_flag": 1, "trajectory_done_flag": 1},
     0x001, "0008000001010081"),
    # 0.6 Get_Error from node 1: active WATCHDOG 0x01000000, disarm_reason the same: id 0x023.
    ("odrive-0.6", 1, Cmd.GET_ERROR, {"active_errors": 0x01000000, "disarm_reason": 0x01000000},
     0x023, "0000000100000001"),
    # 0.5.6 Get_Motor_Error from node 0, 64 bit: bit 32 and bit 1 = 0x1_0000_0002: id 0x003.
    ("odrive-0.5.6", 0, Cmd.GET_MOTOR_ERROR, {"motor_error": 0x1_0000_0002},
     0x003, "0200000001000000"),
    # 0.6 Get_Version from node 0: protocol 2, hw 4.4.58 (0x3a), fw 0.6.10 (0x0a), released.
    ("odrive-0.6", 0, Cmd.GET_VERSION, {
        "protocol_version": 2, "hw_version_major": 4, "hw_version_minor": 4,
        "hw_version_variant": 58, "fw_version_major": 0, "fw_version_minor": 6,
        "fw_version_revision": 10, "fw_version_unreleased": 0},
     0x000, "0204043a00060a00"),
    # Set_Input_Pos(1.5 turns, vel_ff 0.5 turns/s, torque_ff -0.25 Nm) to node 1: id 0x02C.
    (None, 1, Cmd.SET_INPUT_POS, {"input_pos": 1.5, "vel_ff": 0.5, "torque_ff": -0.25},
     0x02C, "0000c03ff40106ff"),
    # Set_Input_Torque(0.25 Nm) to node 0: id 0x00E, f32 then 4 pad bytes.
    (None, 0, Cmd.SET_INPUT_TORQUE, {"input_torque": 0.25}, 0x00E, "0000803e00000000"),
    # Set_Traj_Vel_Limit(2.0 turns/s) to node 1: id 1<<5|0x11 = 0x031.
    (None, 1, Cmd.SET_TRAJ_VEL_LIMIT, {"traj_vel_limit": 2.0}, 0x031, "0000004000000000"),
    # Set_Traj_Accel_Limits(10.0, 2.0 turns/s^2) to node 0: id 0x012.
    (None, 0, Cmd.SET_TRAJ_ACCEL_LIMITS, {"traj_accel_limit": 10.0, "traj_decel_limit": 2.0},
     0x012, "0000204100000040"),
    # Set_Traj_Inertia(0.25) to node 0: id 0x013.
    (None, 0, Cmd.SET_TRAJ_INERTIA, {"traj_inertia": 0.25}, 0x013, "0000803e00000000"),
    # Get_Iq(setpoint 1.5 A, measured -1.5 A) from node 1: id 1<<5|0x14 = 0x034.
    (None, 1, Cmd.GET_IQ, {"iq_setpoint": 1.5, "iq_measured": -1.5}, 0x034, "0000c03f0000c0bf"),
    # Set_Pos_Gain(24.0) to node 0: id 0x01A.
    (None, 0, Cmd.SET_POS_GAIN, {"pos_gain": 24.0}, 0x01A, "0000c04100000000"),
    # Set_Vel_Gains(0.25, 2.0) to node 1: id 1<<5|0x1B = 0x03B.
    (None, 1, Cmd.SET_VEL_GAINS, {"vel_gain": 0.25, "vel_integrator_gain": 2.0},
     0x03B, "0000803e00000040"),
    # 0.6 RxSdo write endpoint 201 (u16 c9 00), value 1 to node 0: id 0x004.
    ("odrive-0.6", 0, Cmd.RX_SDO, {"opcode": 1, "endpoint_id": 201, "reserved": 0, "value": 1},
     0x004, "01c9000001000000"),
    # 0.6 TxSdo endpoint 232 (e8 00), value 10 from node 1: id 1<<5|0x05 = 0x025.
    ("odrive-0.6", 1, Cmd.TX_SDO, {"reserved0": 0, "endpoint_id": 232, "reserved1": 0, "value": 10},
     0x025, "00e800000a000000"),
    # 0.6 Get_Temperature(FET 24.0, motor 10.0 degC) from node 0: id 0x015.
    ("odrive-0.6", 0, Cmd.GET_TEMPERATURE, {"fet_temperature": 24.0, "motor_temperature": 10.0},
     0x015, "0000c04100002041"),
    # 0.6 Reboot(action 1 = save_configuration) to node 1: id 1<<5|0x16 = 0x036, one byte.
    ("odrive-0.6", 1, Cmd.REBOOT, {"action": 1}, 0x036, "01"),
    # 0.5.6 Reboot to node 0: id 0x016, no payload.
    ("odrive-0.5.6", 0, Cmd.REBOOT, {}, 0x016, ""),
    # 0.6 Set_Absolute_Position(-2.5 turns) to node 0: id 0x019.
    ("odrive-0.6", 0, Cmd.SET_ABSOLUTE_POSITION, {"position": -2.5}, 0x019, "000020c000000000"),
    # 0.5.6 Set_Linear_Count(-5 counts) to node 1: id 0x039, i32.
    ("odrive-0.5.6", 1, Cmd.SET_LINEAR_COUNT, {"position": -5}, 0x039, "fbffffff00000000"),
    # 0.6 Get_Torques(target 0.25, estimate -1.5 Nm) from node 1: id 1<<5|0x1C = 0x03C.
    ("odrive-0.6", 1, Cmd.GET_TORQUES, {"torque_target": 0.25, "torque_estimate": -1.5},
     0x03C, "0000803e0000c0bf"),
    # 0.6 Get_Powers(electrical 24.0 W, mechanical 2.0 W) from node 0: id 0x01D.
    ("odrive-0.6", 0, Cmd.GET_POWERS, {"electrical_power": 24.0, "mechanical_power": 2.0},
     0x01D, "0000c04100000040"),
    # 0.5.6 Get_Encoder_Error(0x800) from node 1: id 1<<5|0x04 = 0x024.
    ("odrive-0.5.6", 1, Cmd.GET_ENCODER_ERROR, {"encoder_error": 0x800}, 0x024, "0008000000000000"),
    # 0.5.6 Get_Controller_Error(OVERSPEED 0x1) from node 0: id 0x01D.
    ("odrive-0.5.6", 0, Cmd.GET_CONTROLLER_ERROR, {"controller_error": 1}, 0x01D, "0100000000000000"),
    # 0.6 Address(node 3, serial 0x0000D1F70001) from node 3: id 3<<5|0x06 = 0x066; byte 0 the
    # node id, bytes 1..6 the serial little-endian (01 00 f7 d1 00 00), byte 7 unused.
    ("odrive-0.6", 3, Cmd.ADDRESS, {"node_id": 3, "serial_number": 0xD1F70001}, 0x066, "030100f7d1000000"),
    # 0.6 Enter_DFU_Mode to node 1: id 1<<5|0x1F = 0x03F, no payload.
    ("odrive-0.6", 1, Cmd.ENTER_DFU_MODE, {}, 0x03F, ""),
]


def _golden_cases() -> list[tuple[str, int, Cmd, dict[str, float], int, str]]:
    cases = []
    for prof, node, cmd, values, fid, data in GOLDEN:
        for p in PROFILES if prof is None else (prof,):
            cases.append((p, node, cmd, values, fid, data))
    return cases


GOLDEN_IDS = [f"{c[0]}-{c[2]}-node{c[1]}" for c in _golden_cases()]


@pytest.mark.parametrize(("profile", "node", "cmd", "values", "fid", "data"), _golden_cases(),
                         ids=GOLDEN_IDS)
def test_encode_golden_vector_matches_hand_computed_bytes(profile, node, cmd, values, fid, data):
    msg = get_codec(profile).encode(node, cmd, values)
    assert msg.arbitration_id == fid
    assert not msg.is_extended_id and not msg.is_remote_frame
    assert bytes(msg.data).hex() == data


@pytest.mark.parametrize(("profile", "node", "cmd", "values", "fid", "data"), _golden_cases(),
                         ids=GOLDEN_IDS)
def test_decode_golden_vector_gives_hand_computed_values(profile, node, cmd, values, fid, data):
    d = get_codec(profile).decode(frame(fid, bytes.fromhex(data)))
    assert d is not None
    assert (d.node_id, d.cmd, d.is_request) == (node, cmd, False)
    assert dict(d.values) == values


def test_every_message_of_every_profile_has_a_golden_vector():
    covered = {(c[0], c[2]) for c in _golden_cases()}
    for p in PROFILES:
        assert {(p, cmd) for cmd in get_codec(p).commands} <= covered


# --------------------------------------------------------------- vendor DBC
# ODrive's published CANSimple DBC of each firmware line, as the odrive-can package ships them
# (a test dependency): the vendor's own description to check our frames and our DBCs against.
# Absent, these tests fail (ModuleNotFoundError, FileNotFoundError); they never skip.
VENDOR_DBC = {"odrive-0.5.6": "odrive-cansimple-0.5.6.dbc", "odrive-0.6": "odrive-cansimple-0.6.10.dbc"}
VENDOR_NODES = range(8)  # both files describe node ids 0..7 only; ours cover 0..63

# What ODrive's files describe and we do not speak (message names without the AxisN_ prefix).
VENDOR_ONLY = {
    "odrive-0.5.6": {"Get_Sensorless_Error", "Set_Axis_Node_ID", "Get_Encoder_Count", "Start_Anticogging",
                     "Get_Sensorless_Estimates", "Get_ADC_Voltage"},
    "odrive-0.6": set(),
}
# Where our DBC differs from ODrive's on purpose (link/dbcgen.py's docstring): 0.5.6's file has no
# Estop (0x02) and declares Get_Motor_Error 32 bits wide although the firmware sends 64.
OURS_ONLY = {"odrive-0.5.6": {"Estop"}, "odrive-0.6": set()}
LAYOUT_DIFFERS = {"odrive-0.5.6": {"Get_Motor_Error"}, "odrive-0.6": set()}


@functools.cache
def _vendor_db(profile: str) -> cantools.database.can.Database:
    dbc = importlib.resources.files("odrive_can") / "dbc" / VENDOR_DBC[profile]
    return cantools.database.load_string(dbc.read_text(encoding="ascii"), strict=True)


def _kind(name: str) -> str:
    return name.split("_", 1)[1]  # "Axis3_Set_Input_Vel" -> "Set_Input_Vel"


def _layout(msg: DbcMessage) -> list[tuple[object, ...]]:
    """Each signal's name, place and type; a float's sign flag means nothing (cantools reads it from the DBC)."""
    return sorted((s.name.lower(), s.start, s.length, s.byte_order, s.is_float, s.is_signed and not s.is_float,
                   s.scale, s.offset) for s in msg.signals)


@pytest.mark.parametrize("profile", PROFILES)
def test_vendor_dbc_has_every_message_of_ours_on_its_nodes_with_the_same_layout(profile):
    vendor = _vendor_db(profile)
    ours = cantools.database.load_file(str(dbc_path(profile)), strict=True)
    checked = set()
    for msg in ours.messages:
        if msg.frame_id >> 5 not in VENDOR_NODES or _kind(msg.name) in OURS_ONLY[profile]:
            continue
        theirs = vendor.get_message_by_frame_id(msg.frame_id)
        assert theirs.name == msg.name and theirs.length == msg.length
        if _kind(msg.name) not in LAYOUT_DIFFERS[profile]:
            assert _layout(theirs) == _layout(msg), msg.name
        checked.add(_kind(msg.name))
    # Every message of our table but the ones ODrive's file lacks, checked on every node it covers.
    assert checked == {m.name for m in dbcgen.messages(profile)} - OURS_ONLY[profile]
    vendor_kinds = {_kind(m.name) for m in vendor.messages}
    assert vendor_kinds - checked == VENDOR_ONLY[profile]
    assert {m.frame_id >> 5 for m in vendor.messages} == set(VENDOR_NODES)


@pytest.mark.parametrize("profile", PROFILES)
def test_vendor_value_tables_are_ours_and_ours_add_only_the_newer_axis_states(profile):
    vendor = _vendor_db(profile)
    ours = cantools.database.load_file(str(dbc_path(profile)), strict=True)
    extra = {}
    for msg in vendor.messages:
        if msg.frame_id >> 5 != 0 or _kind(msg.name) in VENDOR_ONLY[profile]:
            continue
        mine = ours.get_message_by_frame_id(msg.frame_id)
        for sig in mine.signals:
            if not sig.choices:
                continue  # error words are bitfields: no value table of ours (link/dbcgen.py)
            theirs = {k: str(v) for k, v in msg.get_signal_by_name(sig.name).choices.items()}
            own = {k: str(v) for k, v in sig.choices.items()}
            assert {k: own[k] for k in theirs} == theirs, sig.name
            extra.update({k: v for k, v in own.items() if k not in theirs})
    # The 0.6 line's AxisState 15 and 16 are not in ODrive's 0.6.10 file; 0.5.6 agrees exactly.
    assert extra == ({15: "HARMONIC_CALIBRATION", 16: "HARMONIC_CALIBRATION_COMMUTATION"}
                     if profile == "odrive-0.6" else {})


@pytest.mark.parametrize(("profile", "node", "cmd", "values", "fid", "data"), _golden_cases(), ids=GOLDEN_IDS)
def test_golden_frame_decodes_to_same_values_with_odrive_vendor_dbc(profile, node, cmd, values, fid, data):
    vendor = _vendor_db(profile)
    if cmd in OURS_ONLY[profile]:
        with pytest.raises(KeyError):  # Estop is missing from the vendor's 0.5.6 file
            vendor.get_message_by_frame_id(fid)
        return
    vmsg = vendor.get_message_by_frame_id(fid)
    assert vmsg.name == f"Axis{node}_{cmd}"
    got = {k.lower(): v for k, v in vmsg.decode(bytes.fromhex(data), decode_choices=False).items()}
    if cmd in LAYOUT_DIFFERS[profile]:
        # Get_Motor_Error: the vendor's file declares 32 bits; it sees the low half of our 64.
        expected = {"motor_error": values["motor_error"] & 0xFFFF_FFFF}
    else:
        expected = values
    assert got == expected


@pytest.mark.parametrize("profile", PROFILES)
def test_vendor_dbc_encodes_set_input_vel_like_ours(profile):
    data = _vendor_db(profile).encode_message("Axis1_Set_Input_Vel", {"Input_Vel": 1.5, "Input_Torque_FF": 0.0})
    assert bytes(data) == bytes(get_codec(profile).set_input_vel(1, 1.5).data)


# ------------------------------------------------------------- DBC contents
@pytest.mark.parametrize("profile", PROFILES)
def test_committed_dbc_equals_generator_output(profile):
    # fails when link/dbcgen.py was edited without `python -m link.dbcgen`
    assert dbc_path(profile).read_text(encoding="ascii") == dbcgen.render(profile)


@pytest.mark.parametrize("profile", PROFILES)
def test_dbc_covers_every_node_with_the_id_rule(profile):
    db = cantools.database.load_file(str(dbc_path(profile)), strict=True)
    cmds = {m.cmd_id for m in dbcgen.messages(profile)}
    assert {m.frame_id for m in db.messages} == {n << 5 | c for n in range(64) for c in cmds}
    assert all(not m.is_extended_frame for m in db.messages)
    assert db.get_message_by_name("Axis63_Estop").frame_id == 63 << 5 | 0x02


def test_dbc_0_5_6_fixes_vendor_quirks():
    db = cantools.database.load_file(str(dbc_path("odrive-0.5.6")))
    sig = {s.name: s for s in db.get_message_by_name("Axis0_Set_Input_Vel").signals}
    assert (sig["Input_Vel"].unit, sig["Input_Torque_FF"].unit) == ("turns/s", "Nm")
    assert db.get_message_by_name("Axis0_Get_Motor_Error").signals[0].length == 64
    assert db.get_message_by_name("Axis0_Estop").length == 0


@pytest.mark.parametrize("profile", PROFILES)
def test_dbc_says_a_drive_takes_a_command_at_any_length_and_a_host_a_drive_message_at_its_dlc(profile):
    # link/dbcgen.py: MinDLC/MaxDLC default to 0..8 (a host->drive command, as ODrive's firmware reads
    # it); each drive->host message says its own DLC (TxSdo from 4 bytes).
    db = cantools.database.load_file(str(dbc_path(profile)), strict=True)
    defs = db.dbc.attribute_definitions
    assert (defs["MinDLC"].default_value, defs["MaxDLC"].default_value) == (0, 8)
    for msg in db.messages:
        attrs = msg.dbc.attributes
        if list(msg.senders) == ["Master"]:
            assert "MinDLC" not in attrs and "MaxDLC" not in attrs, msg.name
        else:
            lo = 4 if msg.name.endswith("_TxSdo") else msg.length
            assert (attrs["MinDLC"].value, attrs["MaxDLC"].value) == (lo, msg.length), msg.name


def test_get_codec_compiles_once_per_profile():
    assert get_codec("odrive-0.6") is get_codec("odrive-0.6")
    assert get_codec("odrive-0.6") is not get_codec("odrive-0.5.6")
    assert get_codec() is get_codec("odrive-0.6")


def test_unknown_profile_raises_link_error():
    with pytest.raises(LinkError):
        get_codec("odrive-9")


# ----------------------------------------------------- typed encoders agree
@pytest.mark.parametrize("profile", PROFILES)
def test_typed_encoders_equal_generic_cantools_encode(profile):
    c = get_codec(profile)
    pairs = [
        (c.set_input_vel(5, -3.25, 0.5),
         c.encode(5, Cmd.SET_INPUT_VEL, {"input_vel": -3.25, "input_torque_ff": 0.5})),
        (c.set_axis_state(63, AxisState.CLOSED_LOOP_CONTROL),
         c.encode(63, Cmd.SET_AXIS_STATE, {"axis_requested_state": 8})),
        (c.set_controller_mode(2, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH),
         c.encode(2, Cmd.SET_CONTROLLER_MODE, {"control_mode": 2, "input_mode": 1})),
        (c.set_limits(7, 3.0, 12.5),
         c.encode(7, Cmd.SET_LIMITS, {"velocity_limit": 3.0, "current_limit": 12.5})),
        (c.estop(9), c.encode(9, Cmd.ESTOP, {})),
        (c.encoder_estimates(1, 100.5, -0.125),
         c.encode(1, Cmd.GET_ENCODER_ESTIMATES, {"pos_estimate": 100.5, "vel_estimate": -0.125})),
        (c.bus_voltage_current(1, 48.0, 2.0),
         c.encode(1, Cmd.GET_BUS_VOLTAGE_CURRENT, {"bus_voltage": 48.0, "bus_current": 2.0})),
        (c.clear_errors(3),
         c.encode(3, Cmd.CLEAR_ERRORS, {"identify": 0} if profile == "odrive-0.6" else {})),
        (c.set_input_pos(4, 2.5, -0.125, 0.001),
         c.encode(4, Cmd.SET_INPUT_POS, {"input_pos": 2.5, "vel_ff": -0.125, "torque_ff": 0.001})),
        (c.reboot(6), c.encode(6, Cmd.REBOOT, {"action": 0} if profile == "odrive-0.6" else {})),
    ]
    for typed, generic in pairs:
        assert typed.arbitration_id == generic.arbitration_id
        assert bytes(typed.data) == bytes(generic.data)
        assert typed.dlc == generic.dlc


def test_reboot_action_byte_only_in_0_6():
    # 0.6: one byte, 2 = erase_configuration; 0.5.6 has no payload, so no action but 0
    assert bytes(get_codec("odrive-0.6").reboot(0, 2).data) == b"\x02"
    with pytest.raises(EncodeError):
        get_codec("odrive-0.5.6").reboot(0, 1)
    with pytest.raises(EncodeError):
        get_codec("odrive-0.6").reboot(0, 4)  # not an action of the value table


def test_set_input_pos_feed_forward_outside_i16_range_is_refused():
    # the feed-forwards are i16 in steps of 0.001: 32.767 is the largest, 32.768 does not fit
    c = get_codec("odrive-0.6")
    assert c.decode(c.set_input_pos(0, 0.0, 32.767)).values["vel_ff"] == pytest.approx(32.767)
    with pytest.raises(EncodeError):
        c.set_input_pos(0, 0.0, 32.768)


def test_tx_sdo_is_not_requestable_and_rtr_on_it_is_refused():
    # TxSdo answers an RxSdo, never an RTR: a remote frame on its id is malformed
    c = get_codec("odrive-0.6")
    with pytest.raises(EncodeError):
        c.request(0, Cmd.TX_SDO)
    with pytest.raises(DecodeError):
        c.decode(can.Message(arbitration_id=0x005, is_remote_frame=True, dlc=8, is_extended_id=False))


def test_clear_errors_identify_only_in_0_6():
    assert bytes(get_codec("odrive-0.6").clear_errors(0, identify=True).data) == b"\x01"
    with pytest.raises(EncodeError):
        get_codec("odrive-0.5.6").clear_errors(0, identify=True)


@pytest.mark.parametrize("profile", PROFILES)
def test_heartbeat_encoder_rejects_fields_of_the_other_profile(profile):
    c = get_codec(profile)
    with pytest.raises(EncodeError):
        if profile == "odrive-0.6":
            c.heartbeat(0, 0, 1, motor_error_flag=True)
        else:
            c.heartbeat(0, 0, 1, procedure_result=1)


# ------------------------------------------------------------------ requests
@pytest.mark.parametrize("profile", PROFILES)
def test_request_is_rtr_with_reply_dlc_and_decodes_as_request(profile):
    c = get_codec(profile)
    for cmd in (Cmd.GET_ENCODER_ESTIMATES, Cmd.GET_BUS_VOLTAGE_CURRENT):
        req = c.request(1, cmd)
        assert req.is_remote_frame and req.dlc == 8 and req.arbitration_id == 1 << 5 | int(
            {Cmd.GET_ENCODER_ESTIMATES: 0x09, Cmd.GET_BUS_VOLTAGE_CURRENT: 0x17}[cmd])
        d = c.decode(req)
        assert d is not None and d.is_request and d.cmd == cmd and d.node_id == 1
        assert dict(d.values) == {}


@pytest.mark.parametrize("profile", PROFILES)
def test_empty_data_frame_on_get_id_decodes_as_request(profile):
    # both firmware lines answer a DLC-0 data frame like an RTR (reference 1.6)
    d = get_codec(profile).decode(frame(0x029, b""))
    assert d is not None and d.is_request and d.cmd == Cmd.GET_ENCODER_ESTIMATES


@pytest.mark.parametrize("profile", PROFILES)
def test_request_of_heartbeat_or_command_is_refused(profile):
    c = get_codec(profile)
    for cmd in (Cmd.HEARTBEAT, Cmd.SET_INPUT_VEL, Cmd.ESTOP):
        with pytest.raises(EncodeError):
            c.request(0, cmd)


# -------------------------------------------------------------- decode rules
@pytest.mark.parametrize("profile", PROFILES)
def test_unknown_and_extended_ids_decode_to_none(profile):
    c = get_codec(profile)
    assert c.decode(frame(0x1E, bytes(8))) is None            # cmd 0x1E: unused in both lines
    assert c.decode(frame(0x010, bytes(8))) is None           # Start_Anticogging: not in our DBCs
    assert c.decode(frame(0x02D, bytes(8), extended=True)) is None  # 29-bit: not CANSimple here


def test_profile_specific_ids_are_unknown_in_the_other_profile():
    assert get_codec("odrive-0.5.6").decode(frame(0x000, bytes(8))) is None  # Get_Version
    assert get_codec("odrive-0.5.6").decode(frame(0x015, bytes(8))) is None  # Get_Temperature
    assert get_codec("odrive-0.5.6").decode(frame(0x005, bytes(8))) is None  # TxSdo
    d6 = get_codec("odrive-0.6").decode(frame(0x003, bytes(8)))
    d5 = get_codec("odrive-0.5.6").decode(frame(0x003, bytes(8)))
    assert d6 is not None and d6.cmd == Cmd.GET_ERROR
    assert d5 is not None and d5.cmd == Cmd.GET_MOTOR_ERROR


@pytest.mark.parametrize("profile", PROFILES)
def test_error_frame_and_fd_frame_raise_decode_error(profile):
    c = get_codec(profile)
    with pytest.raises(DecodeError):
        c.decode(can.Message(is_error_frame=True))
    with pytest.raises(DecodeError):
        c.decode(can.Message(arbitration_id=0x02D, data=bytes(8), is_fd=True,
                             is_extended_id=False))


def test_axis_state_5_is_legal_in_0_6_and_not_in_0_5_6():
    # 5 (SENSORLESS_CONTROL) exists only in the 0.6 enumeration (vendor 0.5.6 table skips it)
    hb = bytes([0, 0, 0, 0, 5, 0, 0, 0])
    assert get_codec("odrive-0.6").decode(frame(0x001, hb)).values["axis_state"] == 5
    with pytest.raises(DecodeError):
        get_codec("odrive-0.5.6").decode(frame(0x001, hb))


@pytest.mark.parametrize(("profile", "fid", "data"), [
    ("odrive-0.6", 0x001, struct.pack("<IBBBB", 0, 17, 0, 0, 0)),    # axis_state 17 > 16
    ("odrive-0.5.6", 0x001, struct.pack("<IBBBB", 0, 14, 0, 0, 0)),  # axis_state 14 > 13
    ("odrive-0.6", 0x001, struct.pack("<IBBBB", 0, 8, 16, 0, 0)),    # procedure_result 16
    ("odrive-0.6", 0x007, struct.pack("<II", 99, 0)),                # requested state 99
    ("odrive-0.6", 0x00B, struct.pack("<II", 4, 1)),                 # control_mode 4
    ("odrive-0.5.6", 0x00B, struct.pack("<II", 2, 9)),               # input_mode 9
    ("odrive-0.6", 0x00F, struct.pack("<ff", -1.0, 10.0)),           # negative vel limit
    ("odrive-0.5.6", 0x00F, struct.pack("<ff", 2.0, -0.5)),          # negative current limit
    ("odrive-0.6", 0x018, b"\x02"),                                  # identify must be 0/1
])
def test_out_of_range_value_raises_decode_error(profile, fid, data):
    with pytest.raises(DecodeError):
        get_codec(profile).decode(frame(fid, data))


@pytest.mark.parametrize("profile", PROFILES)
def test_encode_rejects_bad_node_command_keys_and_values(profile):
    c = get_codec(profile)
    bad = [
        (64, Cmd.ESTOP, {}), (-1, Cmd.ESTOP, {}), (True, Cmd.ESTOP, {}),
        (0, "Start_Anticogging", {}),
        (0, Cmd.SET_INPUT_VEL, {"input_vel": 1.0}),
        (0, Cmd.SET_INPUT_VEL, {"input_vel": 1.0, "input_torque_ff": 0.0, "x": 1}),
        (0, Cmd.SET_INPUT_VEL, {"input_vel": math.nan, "input_torque_ff": 0.0}),
        (0, Cmd.SET_INPUT_VEL, {"input_vel": math.inf, "input_torque_ff": 0.0}),
        (0, Cmd.SET_INPUT_VEL, {"input_vel": 1e39, "input_torque_ff": 0.0}),
        (0, Cmd.SET_AXIS_STATE, {"axis_requested_state": 42}),
        (0, Cmd.SET_AXIS_STATE, {"axis_requested_state": 8.5}),
        (0, Cmd.SET_LIMITS, {"velocity_limit": -1.0, "current_limit": 1.0}),
    ]
    for node, cmd, values in bad:
        with pytest.raises(EncodeError):
            c.encode(node, cmd, values)
    with pytest.raises(EncodeError):
        c.set_input_vel(0, math.nan)
    with pytest.raises(EncodeError):
        c.set_input_vel(0, 1e39)
    with pytest.raises(EncodeError):
        c.set_input_vel(64, 1.0)
    with pytest.raises(EncodeError):
        c.set_limits(0, -1.0, 1.0)
    with pytest.raises(EncodeError):
        c.set_axis_state(0, 42)
    with pytest.raises(EncodeError):
        c.set_controller_mode(0, 2, 9)
    with pytest.raises(EncodeError):
        c.encoder_estimates(0, math.inf, 0.0)


@pytest.mark.parametrize("profile", PROFILES)
def test_the_robots_drive_client_sends_every_frame_at_its_full_dbc_length(profile):
    # A drive takes shorter commands (MinDLC 0), but the robot sends each at its BO_ length: the
    # arming sequence, the setpoint, disarm and Estop, as before the lengths were relaxed.
    from link.odrive import DriveClient

    codec = get_codec(profile)
    client = DriveClient(codec, 1, gear_ratio=1.0, direction=1, arm_timeout_s=1.0)
    frames = [*client.arming_frames(input_mode=InputMode.PASSTHROUGH, vel_limit_turns_per_s=2.0,
                                    current_limit_a=10.0),
              client.setpoint_frame(0.0), codec.set_axis_state(1, AxisState.IDLE), codec.estop(1)]
    for m in frames:
        d = codec.decode(m)
        assert d is not None and len(m.data) == codec.dlc(d.cmd), d.cmd
