"""The PDO layout's SDO writes (CiA 301's sequence), the EDS's mapping, and the bring-up plan and walk."""

from __future__ import annotations

import struct
from pathlib import Path

import canopen
import pytest

from link.cia402 import profile as p
from link.cia402.bringup import BringUp, Step, bringup_steps
from link.cia402.config import Cia402Config, Cia402Setup, default_eds
from link.cia402.pdo import LAYOUTS, TPDO1, MappingError, configured_maps, mapping_writes, project_maps
from link.cia402.sdo_channel import SdoOutcome, SdoRequest


def _u32(data: bytes | None) -> int:
    assert data is not None
    return int(struct.unpack("<L", data)[0])


def test_tpdo1_mapping_writes_follow_cia_301() -> None:
    w = mapping_writes(TPDO1, 5)
    got = [(r.index, r.subindex, int.from_bytes(r.data or b"", "little")) for r in w]
    assert got == [
        (0x1800, 1, 0xC000_0185),  # invalid (bit 31), RTR not allowed (bit 30), 0x180 + 5
        (0x1800, 2, 1),            # synchronous, every SYNC
        (0x1A00, 0, 0),            # no entries while they change
        (0x1A00, 1, 0x6041_0010),  # statusword, sub 0, 16 bits
        (0x1A00, 2, 0x6061_0008),  # modes display, 8 bits
        (0x1A00, 3, 0x603F_0010),  # error code, 16 bits
        (0x1A00, 0, 3),
        (0x1800, 1, 0x4000_0185),  # valid
    ]
    assert [len(r.data or b"") for r in w] == [4, 1, 1, 4, 4, 4, 1, 4]


def _node(node_id: int = 3) -> canopen.RemoteNode:
    net = canopen.Network()
    node = canopen.RemoteNode(node_id, canopen.import_od(default_eds(), node_id))
    net.add_node(node)
    return node


def test_the_eds_maps_the_project_layout_so_configured_and_sdo_agree() -> None:
    a, b = configured_maps(_node()), project_maps(_node())
    for x, y in ((a.rpdo, b.rpdo), *zip(a.tpdos, b.tpdos, strict=True)):
        assert (x.cob_id, x.trans_type, [(v.index, v.subindex, v.length) for v in x]) == (
            y.cob_id, y.trans_type, [(v.index, v.subindex, v.length) for v in y])
    assert [m.cob_id for m in a.tpdos] == [0x183, 0x283] and a.rpdo.cob_id == 0x203


def test_rpdo1_encodes_controlword_and_target_velocity_little_endian() -> None:
    maps = project_maps(_node())
    maps.controlword.raw = 0x000F
    maps.target_velocity.raw = -2
    assert bytes(maps.rpdo.data) == bytes.fromhex("0f00feffffff")


def test_an_eds_without_the_needed_objects_in_its_pdos_is_refused(tmp_path: Path) -> None:
    text = open(default_eds(), encoding="ascii").read().replace("DefaultValue=0x60640020", "DefaultValue=0x60790020")
    path = tmp_path / "other.eds"
    path.write_text(text, encoding="ascii")
    net = canopen.Network()
    node = canopen.RemoteNode(3, canopen.import_od(str(path), 3))
    net.add_node(node)
    with pytest.raises(MappingError, match="0x6064"):
        configured_maps(node)


def test_bringup_plan_sdo_mapping() -> None:
    steps = bringup_steps(Cia402Setup(), 0)
    assert steps[0] == Step(nmt=p.NmtCommand.ENTER_PRE_OPERATIONAL) and steps[-1] == Step(nmt=p.NmtCommand.START)
    sdo = [s.sdo for s in steps if s.sdo is not None]
    assert (sdo[0].index, sdo[0].data) == (p.MODES_OF_OPERATION, b"\x03")
    assert (sdo[1].index, sdo[1].data) == (p.PRODUCER_HEARTBEAT_TIME, struct.pack("<H", 100))
    n_map = sum(len(mapping_writes(layout, 1)) for layout in LAYOUTS)  # 7 + 8 + 7
    assert len(sdo) == 2 + n_map + 1  # and the RPDO deadline
    assert (sdo[-1].index, sdo[-1].subindex, sdo[-1].data) == (p.RPDO1_COMM, 5, struct.pack("<H", 250))


def test_bringup_plan_configured_mapping_and_options() -> None:
    cfg = Cia402Setup(cia402=Cia402Config(pdo_mapping="configured", rpdo_deadline_s=None,
                                        max_profile_velocity_radps=6.283185307179586))
    sdo = [s.sdo for s in bringup_steps(cfg, 1) if s.sdo is not None]
    # No mapping writes, no deadline; 2 pi rad/s = 1 rev/s = 8192 increments/s.
    assert [r.index for r in sdo] == [p.MODES_OF_OPERATION, p.PRODUCER_HEARTBEAT_TIME, p.MAX_PROFILE_VELOCITY]
    assert _u32(sdo[-1].data) == 8192


def test_bringup_walk_waits_for_each_sdo_and_stops_at_a_failure() -> None:
    bu = BringUp(bringup_steps(Cia402Setup(cia402=Cia402Config(pdo_mapping="configured", rpdo_deadline_s=None)), 0))
    bu.begin(0.0)
    assert bu.next_step(0.0) == Step(nmt=p.NmtCommand.ENTER_PRE_OPERATIONAL)
    first = bu.next_step(0.0)
    assert first is not None and first.sdo is not None
    assert bu.next_step(0.0) is None  # waiting for the answer
    bu.outcome(SdoOutcome(first.sdo, True))
    second = bu.next_step(0.0)
    assert second is not None and second.sdo is not None
    bu.outcome(SdoOutcome(second.sdo, False, detail="aborted with 0x06090030"))
    assert bu.state == "failed" and "0x1017" in bu.describe() and bu.next_step(0.0) is None
    bu.begin(1.0)
    assert bu.runs == 2 and bu.state == "running"


def test_bringup_walk_ends_done_with_nmt_start() -> None:
    bu = BringUp((Step(nmt=p.NmtCommand.ENTER_PRE_OPERATIONAL), Step(sdo=SdoRequest(0x6060, 0, b"\x03")),
                  Step(nmt=p.NmtCommand.START)))
    bu.begin(0.0)
    bu.next_step(0.0)
    req = bu.next_step(0.0)
    assert req is not None and req.sdo is not None
    bu.outcome(SdoOutcome(req.sdo, True))
    assert bu.next_step(2.0) == Step(nmt=p.NmtCommand.START)
    assert (bu.state, bu.done_s) == ("done", 2.0)
