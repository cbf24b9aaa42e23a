"""One CiA 402 drive as the loop sees it: the feedback mapping (link.cia402.feedback's table) and the
controlword the axis sends (link.cia402.axis's table)."""

from __future__ import annotations

import canopen
import pytest

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, AXIS_STATE_UNDEFINED
from link.cia402 import profile as p
from link.cia402.axis import Cia402Axis, Cia402Fault
from link.cia402.config import Cia402Setup, default_eds
from link.cia402.feedback import DriveView
from link.cia402.pdo import project_maps
from link.cia402.profile import State402
from link.cia402.units import DriveUnits

OE = p.statusword_of(State402.OPERATION_ENABLED, voltage_enabled=True)
SOD = p.statusword_of(State402.SWITCH_ON_DISABLED)
RTSO = p.statusword_of(State402.READY_TO_SWITCH_ON, voltage_enabled=True)
FAULT = p.statusword_of(State402.FAULT)
QSA = p.statusword_of(State402.QUICK_STOP_ACTIVE, voltage_enabled=True)


def _view() -> DriveView:
    return DriveView(DriveUnits(8192, 1.0, 1), 0.1)


def test_no_statusword_yet_is_undefined() -> None:
    v = _view()
    v.heartbeat(p.NmtState.PRE_OPERATIONAL, 0.0)
    assert (v.axis_state, v.axis_error, v.hb_time_s) == (AXIS_STATE_UNDEFINED, 0, 0.0)


def test_operation_enabled_is_closed_loop_until_a_later_heartbeat_says_not_operational() -> None:
    v = _view()
    v.heartbeat(p.NmtState.OPERATIONAL, 0.0)
    v.statusword_read(OE, 0.05)
    assert v.axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL
    v.heartbeat(p.NmtState.STOPPED, 0.1)  # newer than the statusword
    assert v.axis_state == AXIS_STATE_IDLE
    v.statusword_read(OE, 0.15)  # a TPDO again: the node is operational
    assert v.axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL


def test_any_other_state_is_idle() -> None:
    v = _view()
    for word in (SOD, RTSO, QSA, FAULT):
        v.statusword_read(word, 0.0)
        assert v.axis_state == AXIS_STATE_IDLE


def test_an_emcy_newer_than_the_statusword_is_the_error_until_a_statusword_without_fault() -> None:
    v = _view()
    v.statusword_read(OE, 0.0)
    v.emcy(0x2310, 0.01)
    assert v.axis_error == 0x2310  # the freshest news
    v.statusword_read(OE, 0.05)
    assert v.axis_error == 0  # a warning: the drive stayed enabled
    v.emcy(0x8250, 0.06)
    v.statusword_read(FAULT, 0.1)
    assert v.axis_error == 0x8250  # the fault it reported
    v.emcy(0x0000, 0.2)  # error reset EMCY
    v.error_code = 0
    assert v.axis_error == p.EMCY_GENERIC  # still in FAULT, no code known: generic error


def test_fault_without_emcy_reports_the_error_code_object() -> None:
    v = _view()
    v.error_code = 0x7305
    v.statusword_read(FAULT, 0.0)
    assert v.axis_error == 0x7305


def test_encoder_samples_and_bootup_restart_the_count() -> None:
    v = DriveView(DriveUnits(8192, 2.0, 1), 0.1)
    v.encoder(8192, 4096, 0.05)
    # 8192 increments = 1 motor rev = 0.5 wheel rev = pi; 4096 inc/s = 0.5 motor rev/s = pi / 2 rad/s at the wheel.
    assert v.angle_rad == pytest.approx(3.141592653589793) and v.speed_radps == pytest.approx(1.5707963267948966)
    v.heartbeat(p.NmtState.BOOTUP, 0.1)
    v.encoder(0, 0, 0.2)
    assert v.angle_rad == 0.0 and v.bootups == 1 and [t for t, _ in v.samples] == [0.05, 0.2]


def test_heartbeats_at_twice_the_rate_are_two_nodes_on_one_id() -> None:
    v = _view()
    for k in range(30):
        v.heartbeat(p.NmtState.OPERATIONAL, k * 0.05)  # 20 per second for a 10 per second node
    assert v.duplicate_time_s is not None and v.duplicate_heartbeats > 0
    w = _view()
    for k in range(30):
        w.heartbeat(p.NmtState.OPERATIONAL, k * 0.1)
    assert w.duplicate_time_s is None


def _axis() -> Cia402Axis:
    net = canopen.Network()
    node = canopen.RemoteNode(1, canopen.import_od(default_eds(), 1))
    net.add_node(node)
    return Cia402Axis(node, project_maps(node), Cia402Setup(), 0)


def test_controlword_policy_table() -> None:
    a = _axis()
    v = a.view
    v.statusword_read(SOD, 0.0)
    assert a.controlword() == p.CW_SHUTDOWN  # disarmed: shutdown, SOD -> RTSO
    v.statusword_read(RTSO, 0.05)
    a.arm(0.1)
    assert a.controlword() == p.CW_ENABLE_OPERATION  # arming from RTSO: switch on + enable
    v.statusword_read(SOD, 0.1)
    assert a.controlword() == p.CW_SHUTDOWN  # arming from SOD: shutdown first
    a.confirmed = True
    v.statusword_read(OE, 0.15)
    assert a.controlword() == p.CW_ENABLE_OPERATION
    v.statusword_read(SOD, 0.2)  # dropped out while armed: never re-enabled on its own
    assert a.controlword() == p.CW_SHUTDOWN
    a.estop()
    assert a.controlword() == p.CW_QUICK_STOP
    a.clear_errors()
    assert a.controlword() == p.CW_FAULT_RESET  # one cycle of bit 7
    assert a.controlword() == p.CW_SHUTDOWN
    v.statusword_read(QSA, 0.3)
    assert a.controlword() == p.CW_DISABLE_VOLTAGE  # out of quick stop when not e-stopped


def test_confirmation_needs_a_statusword_received_after_the_arm_request() -> None:
    a = _axis()
    tpdo1 = a.maps.tpdos[0]
    a.arm(1.0)
    tpdo1.on_message(tpdo1.cob_id, bytearray(OE.to_bytes(2, "little") + b"\x03\x00\x00"), 1.0)  # same instant
    assert not a.confirmed
    tpdo1.on_message(tpdo1.cob_id, bytearray(OE.to_bytes(2, "little") + b"\x03\x00\x00"), 1.05)
    assert a.confirmed and a.view.mode_display == 3


def test_target_velocity_is_zero_unless_armed_confirmed_and_enabled() -> None:
    a = _axis()
    assert a.target_velocity(3.0) == 0
    a.arm(0.0)
    a.view.statusword_read(OE, 0.1)
    assert a.target_velocity(3.0) == 0  # not confirmed
    a.confirmed = True
    assert a.target_velocity(6.283185307179586) == 8192
    assert a.target_velocity(None) == 0


def test_faults_of_an_axis() -> None:
    a = _axis()
    a.arm(0.0)
    assert a.fault(0.5) == Cia402Fault.NONE
    assert a.fault(1.01) == Cia402Fault.ARM_TIMEOUT  # 1 s arm timeout
    a.confirmed = True
    a.view.statusword_read(FAULT, 1.1)
    assert a.fault(1.1) == Cia402Fault.DRIVE_ERROR | Cia402Fault.NOT_ENABLED


def test_a_tpdo_shorter_than_its_map_is_counted_and_dropped() -> None:
    a = _axis()
    tpdo2 = a.maps.tpdos[1]
    tpdo2.on_message(tpdo2.cob_id, bytearray(b"\x01\x02\x03"), 0.1)  # 3 of 8 bytes
    assert a.tpdo_rejected == 1 and a.view.enc_time_s is None


def test_a_reading_older_than_the_newest_is_dropped_and_one_of_the_same_instant_replaces_it() -> None:
    v = _view()
    v.statusword_read(OE, 0.10)
    v.encoder(8192, 0, 0.10)  # one revolution: 2 pi at gear 1
    v.statusword_read(SOD, 0.05)  # a frame the bus delayed past a newer one
    v.encoder(0, 0, 0.05)
    assert (v.state, v.enc_time_s, v.tpdos_out_of_order) == (State402.OPERATION_ENABLED, 0.10, 2)
    v.encoder(16384, 0, 0.10)  # the answer to a SYNC repeated in the same cycle
    assert list(v.samples) == [(0.10, pytest.approx(4 * 3.141592653589793))] and v.enc_seq == 2


def test_a_heartbeat_delivered_twice_is_one_frame_and_a_second_node_is_seen() -> None:
    v = _view()  # heartbeat every 0.1 s: more than 1.5 x 10 in a 1 s window is a second node
    for k in range(20):
        v.heartbeat(p.NmtState.OPERATIONAL, 0.1 * k)
        v.heartbeat(p.NmtState.OPERATIONAL, 0.1 * k)  # the bus duplicated it: the same frame at once
    assert v.duplicate_heartbeats == 0
    for k in range(20, 40):
        v.heartbeat(p.NmtState.OPERATIONAL, 0.1 * k)
        v.heartbeat(p.NmtState.OPERATIONAL, 0.1 * k + 0.037)  # a ghost 37 ms behind: 20 a window
    assert v.duplicate_heartbeats > 0 and v.duplicate_time_s is not None
