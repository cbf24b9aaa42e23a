"""One emulated CiA 402 node: NMT, heartbeat, node guarding, SYNC and TPDOs, RPDOs, EMCY, the PDO
mapping rules, storing parameters, rebooting. Frames golden by hand from CiA 301."""

from __future__ import annotations

import random

import pytest

from hil_sim.emulator.cia402.node import Cia402Node
from hil_sim.emulator.cia402.wheel import Wheel402
from hil_sim.emulator.emulator_config import EmulatorConfig
from link.cia402 import profile as p
from link.cia402.config import default_eds
from link.cia402.profile import NmtState, State402
from link.cia402.units import DriveUnits

NID = 3


def _node() -> Cia402Node:
    return Cia402Node(NID, Wheel402(EmulatorConfig(), random.Random(1)), DriveUnits(8192, 1.0, 1), default_eds(),
                      substep_s=0.001, reboot_ticks=1000, bus_voltage_v=lambda: 24.0)


def _at(node: Cia402Node, tick: int) -> None:
    """What the emulator core does at ``tick``: the wheel's own event (an enable's entry delay), then the node's."""
    node.wheel.on_tick(tick)
    node.events(tick)


def _sdo(node: Cia402Node, hexframe: str, tick: int = 1) -> str:
    out = node.handle(p.SDO_RX_BASE + NID, bytes.fromhex(hexframe), False, tick)
    sdo = [d for cob, d, _ in out if cob == p.SDO_TX_BASE + NID]
    return sdo[0].hex() if sdo else ""


def _operational() -> Cia402Node:
    node = _node()
    node.events(0)
    node.handle(p.NMT_COB_ID, bytes([p.NmtCommand.START, 0]), False, 1)  # broadcast start
    return node


def test_power_on_sends_the_bootup_message_then_heartbeats_in_pre_operational() -> None:
    node = _node()
    assert node.events(0) == [(0x703, b"\x00", False)]  # boot-up: 0x700 + id, one byte 0
    assert node.nmt == NmtState.PRE_OPERATIONAL and node.next_event_tick() == 100  # 0x1017 = 100 ms
    assert node.events(100) == [(0x703, b"\x7f", False)]


def test_nmt_commands_for_this_node_or_all_and_not_for_others() -> None:
    node = _node()
    node.events(0)
    node.handle(0, bytes([0x01, 9]), False, 1)  # start node 9
    assert node.nmt == NmtState.PRE_OPERATIONAL
    node.handle(0, bytes([0x01, NID]), False, 1)
    assert node.nmt == NmtState.OPERATIONAL
    node.handle(0, bytes([0x02, 0]), False, 2)
    assert node.nmt == NmtState.STOPPED
    assert _sdo(node, "4000100000000000") == ""  # no SDO while stopped
    node.handle(0, bytes([0x80, NID]), False, 3)
    assert node.nmt == NmtState.PRE_OPERATIONAL and _sdo(node, "4000100000000000") == "4300100092010200"


def test_node_guarding_answers_with_the_state_and_a_toggling_bit() -> None:
    node = _node()
    node.events(0)
    assert node.handle(0x703, b"", True, 1) == [(0x703, b"\x7f", False)]
    assert node.handle(0x703, b"", True, 2) == [(0x703, b"\xff", False)]  # toggle bit 7 set


def test_sync_sends_both_tpdos_only_when_operational() -> None:
    node = _node()
    node.events(0)
    assert node.handle(p.SYNC_COB_ID, b"", False, 1) == []
    node.handle(0, bytes([0x01, 0]), False, 1)
    out = node.handle(p.SYNC_COB_ID, b"", False, 2)
    # TPDO1 0x183: statusword 0x1240 (SOD, remote, speed 0), mode 0, error code 0; TPDO2 0x283: position, velocity 0.
    assert out == [(0x183, bytes.fromhex("4012000000"), False), (0x283, bytes(8), False)]


def test_a_tpdo_with_transmission_type_2_goes_out_every_second_sync() -> None:
    node = _operational()
    node.store.set(0x1801, 2, 2)
    sent = [len(node.handle(p.SYNC_COB_ID, b"", False, 2 + k)) for k in range(4)]
    assert sent == [1, 2, 1, 2]  # TPDO1 on each, TPDO2 on the 2nd and 4th


def test_rpdo_carries_controlword_and_target_velocity() -> None:
    node = _operational()
    node.handle(0x203, bytes.fromhex("0600") + (0).to_bytes(4, "little"), False, 2)
    assert node.drive.state is State402.READY_TO_SWITCH_ON
    node.store.set(p.MODES_OF_OPERATION, 0, 3)
    node.drive.mode = 3
    node.handle(0x203, bytes.fromhex("0f00") + (4096).to_bytes(4, "little", signed=True), False, 3)
    _at(node, 23)  # the 20 ms entry delay
    assert node.drive.state is State402.OPERATION_ENABLED
    assert node.wheel.input_vel_turns_per_s == pytest.approx(0.5)


def test_a_short_rpdo_is_dropped_with_emcy_0x8210_and_a_good_one_resets_it() -> None:
    node = _operational()
    out = node.handle(0x203, b"\x06\x00\x00", False, 2)
    # EMCY 0x83: code 0x8210 little-endian, error register 0x10 (communication), 5 zero bytes.
    assert out == [(0x83, bytes.fromhex("1082100000000000"), False)] and node.counts["frames_rejected"] == 1
    assert node.drive.state is State402.SWITCH_ON_DISABLED
    out = node.handle(0x203, bytes.fromhex("060000000000"), False, 3)
    assert out == [(0x83, bytes(8), False)]  # error reset
    assert node.drive.state is State402.READY_TO_SWITCH_ON


def test_a_fault_sends_its_emcy_and_the_reset_sends_the_error_reset() -> None:
    node = _operational()
    assert node.raise_fault(0x2310) == [(0x83, bytes.fromhex("1023010000000000"), False)]
    assert node.store.get(p.ERROR_REGISTER) == 1 and node.store.get(p.ERROR_CODE) == 0x2310
    node.handle(0x203, bytes(6), False, 2)
    out = node.handle(0x203, bytes.fromhex("8000") + bytes(4), False, 3)  # bit 7 rising
    assert out == [(0x83, bytes(8), False)] and node.drive.state is State402.SWITCH_ON_DISABLED


@pytest.mark.parametrize(("frame", "code"), [
    ("23001a0110002060", 0x08000022),  # 0x1A00 sub 1 while TPDO1 is valid: the device state forbids it
    ("2300180184010000", 0x06090030),  # a valid TPDO1's COB-ID changed to 0x184
    ("2f00180209000000", 0x00000000),  # transmission type 9: accepted
    ("2f001802f5000000", 0x06090030),  # 245: reserved
    ("2f60600001000000", 0x06090030),  # mode 1: not supported (0x6502 = profile velocity only)
    ("2310100173617666", 0x08000020),  # 0x1010 without the "save" signature
])
def test_object_rules_of_the_drive(frame: str, code: int) -> None:
    node = _node()
    node.events(0)
    answer = bytes.fromhex(_sdo(node, frame))
    assert (int.from_bytes(answer[4:8], "little") if answer[0] == 0x80 else 0) == code


def test_remapping_follows_cia_301_and_refuses_bad_entries() -> None:
    node = _node()
    node.events(0)
    assert _sdo(node, "2301180185020080")[:2] == "60"  # TPDO2 invalid (bit 31)
    assert _sdo(node, "2f011a0000000000")[:2] == "60"  # no entries
    for frame, code in (("2301 1a01 10001710", 0x06040041),  # 0x1017 is not mappable
                        ("2301 1a01 08004160", 0x06040041),  # the statusword with 8 bits: wrong length
                        ("2f01 1a00 03000000", 0x06040041)):  # 3 entries: entry 3 is empty
        answer = bytes.fromhex(_sdo(node, frame.replace(" ", "")))
        assert int.from_bytes(answer[4:8], "little") == code
    assert _sdo(node, "23011a0120006460")[:2] == "60"  # position actual, 32 bits
    assert _sdo(node, "23011a0220006460")[:2] == "60"
    assert _sdo(node, "23011a0310004160")[:2] == "60"  # 32 + 32 + 16 = 80 bits
    answer = bytes.fromhex(_sdo(node, "2f011a0003000000"))
    assert int.from_bytes(answer[4:8], "little") == 0x06040042  # more than 64 bits


def test_stored_parameters_survive_a_reboot_and_others_do_not() -> None:
    node = _node()
    node.events(0)
    _sdo(node, "2b171000c8000000")  # 0x1017 = 200
    _sdo(node, "2310100173617665")  # "save"
    _sdo(node, "2b1710002c010000")  # 0x1017 = 300, not stored
    node.handle(0, bytes([0x81, NID]), False, 10)  # reset node: a reboot
    assert not node.on_bus and node.events(500) == []
    assert node.events(1010) == [(0x703, b"\x00", False)]  # back after 1000 ticks
    assert node.store.get(0x1017) == 200 and node.counts["reboots"] == 1


def test_the_deadline_faults_an_enabled_drive_left_without_rpdos() -> None:
    node = _operational()
    node.store.set(p.RPDO1_COMM, 5, 100)
    node.drive.mode = 3
    node.handle(0x203, bytes.fromhex("0600") + bytes(4), False, 2)
    node.handle(0x203, bytes.fromhex("0f00") + bytes(4), False, 3)
    _at(node, 23)
    assert node.drive.state is State402.OPERATION_ENABLED and node.deadline == 103
    out = node.events(103)
    assert (0x83, bytes.fromhex("5082010000000000"), False) in out  # EMCY 0x8250
    assert node.drive.state is State402.FAULT and node.counts["deadline_trips"] == 1


def test_leaving_operational_while_enabled_faults_by_0x6007() -> None:
    node = _operational()
    node.drive.mode = 3
    node.handle(0x203, bytes.fromhex("0600") + bytes(4), False, 2)
    node.handle(0x203, bytes.fromhex("0f00") + bytes(4), False, 3)
    _at(node, 23)
    out = node.handle(0, bytes([0x80, NID]), False, 30)  # to pre-operational: EMCY still allowed
    assert out == [(0x83, bytes.fromhex("0081010000000000"), False)]
    assert node.drive.state is State402.FAULT and node.drive.error_code == p.EMCY_COMMUNICATION
