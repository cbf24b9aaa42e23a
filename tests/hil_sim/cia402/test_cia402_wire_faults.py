"""FaultyBus on a CANopen bus: the CiA 402 family's frames for a second master, a second drive and garbage off
the drives' node ids (hil_sim.drive_families' wire; golden frames from the project's PDO mapping)."""

from __future__ import annotations

import uuid

import can

from hil_sim.drive_families import FAMILIES
from hil_sim.emulator.fault_config import FaultConfig
from hil_sim.faults import FaultyBus
from hil_sim.run_config import load_config

WIRE = FAMILIES["cia402"].wire(load_config(None, ["drives.protocol=cia402"]))


def _pair(cfg: FaultConfig, t: list[float]) -> tuple[FaultyBus, can.BusABC]:
    channel = uuid.uuid4().hex
    return (FaultyBus(can.Bus(interface="virtual", channel=channel), cfg, lambda: t[0], 1, wire=WIRE),
            can.Bus(interface="virtual", channel=channel))


def _drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (m := bus.recv(timeout=0.0)) is not None:
        out.append(m)
    return out


def test_a_second_master_sends_rpdo1_enabling_operation_at_its_setpoint() -> None:
    t = [0.0]
    faulty, drives = _pair(FaultConfig(foreign_setpoints_start_s=0.0, foreign_setpoints_duration_s=0.01,
                                       foreign_setpoint_nodes=(1, 2), foreign_setpoint_turns_per_s=0.5), t)
    try:
        faulty.poll()
        # 0.5 rev/s at 8192 increments per revolution: 4096 increments/s; controlword 0x000F.
        got = [(m.arbitration_id, bytes(m.data)) for m in _drain(drives)]
        assert got == [(0x201, bytes.fromhex("0f0000100000")), (0x202, bytes.fromhex("0f0000100000"))]
        assert [m.arbitration_id for m in _drain(faulty)] == [0x201, 0x202]  # and we hear it
    finally:
        faulty.shutdown()
        drives.shutdown()


def test_a_ghost_repeats_heartbeats_and_tpdos_but_not_sdo_answers() -> None:
    t = [0.0]
    faulty, drives = _pair(FaultConfig(ghost_drive_start_s=0.0, ghost_drive_delay_s=0.037), t)
    try:
        for cob in (0x701, 0x181, 0x281, 0x581):
            drives.send(can.Message(arbitration_id=cob, is_extended_id=False, data=b"\x05"))
        first = [m.arbitration_id for m in _drain(faulty)]
        t[0] = 0.04
        again = [m.arbitration_id for m in _drain(faulty)]
        assert first == [0x701, 0x181, 0x281, 0x581] and sorted(again) == [0x181, 0x281, 0x701]
    finally:
        faulty.shutdown()
        drives.shutdown()


def test_garbage_keeps_off_the_excluded_node_ids_by_the_identifiers_low_seven_bits() -> None:
    t = [0.0]
    faulty, drives = _pair(FaultConfig(garbage_frames_per_s=20_000.0, garbage_exclude_nodes=(0, 1, 2),
                                       bus_directions="rx"), t)
    try:
        t[0] = 0.1
        ids = [m.arbitration_id for m in _drain(faulty)]
        # About 2000 random identifiers, none to NMT, SYNC or TIME (node 0) nor to the drives (nodes 1, 2).
        assert len(ids) > 1000 and not {i & 0x7F for i in ids} & {0, 1, 2}
    finally:
        faulty.shutdown()
        drives.shutdown()
