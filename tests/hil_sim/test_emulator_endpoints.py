"""The emulator answers every endpoint of a ``flat_endpoints.json`` by RxSdo/TxSdo, as a 0.6 ODrive does.

The host here writes its frames the way ODrive's ``can_param_access.py`` and
``can_restore_config.py`` do (``struct.pack('<BHB' + fmt, ...)``: a read is
4 bytes, a write as long as its value) against the emulator on a virtual bus
in lockstep, every write of a pass in one batch and every read in another,
so the whole table takes a few simulated seconds. The table is the
synthetic one of ``flat_endpoints_synth.py`` (ODrive's 0.6.10 file for hw
6.2 has no licence and is not shipped), or ODrive's own when
``DIFFTRACK_FLAT_ENDPOINTS`` names it.
"""

from __future__ import annotations

import json
import math
import struct
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest
from flat_endpoints_synth import table_path

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import EmulatorConfig, EmulatorNode
from hil_sim.emulator.odrive.endpoint_model import FUNCTIONS, MODELLED
from link.drives_config import DrivesConfig

OPCODE_READ, OPCODE_WRITE = 0, 1
RX_SDO, TX_SDO = 0x04, 0x05
NODE = 0  # the left drive
# ODrive's examples' lookup; a 64-bit endpoint travels as its low 32 bits (hil_sim/emulator/odrive/endpoint_store.py).
FORMATS = {"bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h", "uint32": "I", "int32": "i",
           "float": "f", "endpoint_ref": "I", "uint64": "I", "int64": "i"}
# Values the modelled endpoints take without making the drive unreachable (its node id stays).
MODELLED_VALUES: dict[str, Any] = {
    "axis0.config.enable_watchdog": False, "axis0.config.watchdog_timeout": 2.5, "axis0.config.can.node_id": NODE,
    "axis0.config.can.heartbeat_msg_rate_ms": 50, "axis0.config.can.encoder_msg_rate_ms": 20,
    "axis0.config.can.bus_voltage_msg_rate_ms": 200, "axis0.config.can.error_msg_rate_ms": 0,
    "axis0.controller.config.vel_limit": 3.5, "axis0.config.motor.current_soft_max": 12.5,
    "axis0.controller.config.control_mode": 2, "axis0.controller.config.input_mode": 2,
}
LIVE_ONLY = {"axis0.controller.input_vel", "axis0.requested_state"}  # inputs: not configuration, not saved


def _value(t: str, k: int) -> Any:
    """A value of type ``t`` that no other endpoint of the pass holds (distinct per ``k``), not zero."""
    return {"bool": True, "uint8": 1 + k % 255, "int8": -1 - k % 127, "uint16": 1000 + k,
            "int16": -1000 - k, "uint32": 100_000 + k, "int32": -100_000 - k, "float": k + 0.25,
            "endpoint_ref": 0x10000 + k, "uint64": 200_000 + k, "int64": -200_000 - k}[t]


def _stored(t: str, v: Any) -> Any:
    """What reading back gives for ``v`` (float32 rounding)."""
    return struct.unpack("<f", struct.pack("<f", v))[0] if t == "float" else v


class Host:
    """The emulator serving ``table`` and a host on one virtual channel."""

    def __init__(self, table: Path) -> None:
        data = json.loads(table.read_text(encoding="utf-8"))
        fw = tuple(int(x) for x in data["fw_version"].partition("-")[0].split("."))
        hw = tuple(int(x) for x in data["hw_version"].split("."))
        self.endpoints: dict[str, dict[str, Any]] = data["endpoints"]
        channel = uuid.uuid4().hex
        self.emu_bus = can.Bus(interface="virtual", channel=channel)
        self.bus = can.Bus(interface="virtual", channel=channel)
        cfg = EmulatorConfig(closed_loop_entry_delay_s=0.0, fw_version=fw, hw_version=hw,  # type: ignore[arg-type]
                             endpoints_path=str(table))
        self.node = EmulatorNode(self.emu_bus, cfg, DrivesConfig(), RobotConfig(), 1)
        self.t = 0.0

    def close(self) -> None:
        self.emu_bus.shutdown()
        self.bus.shutdown()

    def batch(self, frames: list[can.Message], dt: float = 0.05) -> dict[int, bytes]:
        """Send ``frames``, advance ``dt``; the TxSdo replies by endpoint id (the newest of each)."""
        for m in frames:
            self.bus.send(m)
        self.t += dt
        self.node.advance(self.t)
        out: dict[int, bytes] = {}
        while (m := self.bus.recv(timeout=0)) is not None:
            if m.arbitration_id == (NODE << 5 | TX_SDO):
                out[struct.unpack_from("<H", m.data, 1)[0]] = bytes(m.data)
        return out

    def read_frame(self, path: str) -> can.Message:
        return can.Message(arbitration_id=NODE << 5 | RX_SDO, is_extended_id=False,
                           data=struct.pack("<BHB", OPCODE_READ, self.endpoints[path]["id"], 0))

    def write_frame(self, path: str, value: Any) -> can.Message:
        ep = self.endpoints[path]
        return can.Message(arbitration_id=NODE << 5 | RX_SDO, is_extended_id=False,
                           data=struct.pack("<BHB" + FORMATS[ep["type"]], OPCODE_WRITE, ep["id"], 0, value))

    def read_all(self, paths: list[str]) -> dict[str, Any]:
        replies = self.batch([self.read_frame(p) for p in paths])
        out = {}
        for p in paths:
            raw = replies.get(self.endpoints[p]["id"])
            out[p] = None if raw is None else struct.unpack_from("<BHB" + FORMATS[self.endpoints[p]["type"]], raw)[3]
        return out


@pytest.fixture
def host(tmp_path: Path) -> Iterator[Host]:
    h = Host(table_path(tmp_path))
    yield h
    h.close()


def _properties(h: Host) -> list[str]:
    return [p for p, e in h.endpoints.items() if e["type"] != "function"]


def test_every_writable_endpoint_round_trips_and_save_configuration_and_reboot_keep_it(host: Host) -> None:
    props = _properties(host)
    writable = [p for p in props if p not in MODELLED or MODELLED[p].write is not None]
    want = {}
    for k, p in enumerate(writable):
        if p in MODELLED_VALUES:
            want[p] = MODELLED_VALUES[p]
        elif p not in LIVE_ONLY:
            want[p] = _value(host.endpoints[p]["type"], k)
    host.batch([host.write_frame(p, v) for p, v in want.items()])
    got = host.read_all(list(want))
    expected = {p: _stored(host.endpoints[p]["type"], v) for p, v in want.items()}
    assert got == expected
    # save_configuration (no arguments: a 4-byte call, as ODrive's example sends it) reboots the drive;
    # back after reboot_duration_s (1 s), it holds every value.
    save = host.endpoints["save_configuration"]["id"]
    host.batch([can.Message(arbitration_id=NODE << 5 | RX_SDO, is_extended_id=False,
                            data=struct.pack("<BHB", OPCODE_WRITE, save, 0))])
    assert host.node.stats.reboots[0] == 1
    host.batch([], dt=1.1)
    assert host.read_all(list(want)) == expected
    # Every property but the 16 read-only measurements and the live inputs was written and kept
    # (ODrive's 0.6.10 file for hw 6.2: 517 properties - 16 - 2 = 499).
    assert len(want) == len(props) - 16 - len(LIVE_ONLY & set(props))
    # erase_configuration restores the factory configuration: every stored endpoint reads its zero.
    erase = host.endpoints["erase_configuration"]["id"]
    host.batch([can.Message(arbitration_id=NODE << 5 | RX_SDO, is_extended_id=False,
                            data=struct.pack("<BHB", OPCODE_WRITE, erase, 0))], dt=1.1)
    stored = [p for p in want if p not in MODELLED]
    assert all(not v for v in host.read_all(stored).values())


def test_read_only_endpoints_answer_the_model_and_refuse_a_write(host: Host) -> None:
    read_only = [p for p in _properties(host) if p in MODELLED and MODELLED[p].write is None]
    assert len(read_only) == 16
    got = host.read_all(read_only)
    assert all(v is not None for v in got.values())
    # vbus = 24 V open-circuit minus 0.1 Ohm x the idle draw of both drives (2 x 0.05 A) = 23.99 V.
    assert got["vbus_voltage"] == pytest.approx(23.99, abs=1e-5)
    assert got["fw_version_minor"] == 6 and got["axis0.current_state"] == 1  # IDLE
    assert got["serial_number"] == 0xD1F700000001 & 0xFFFF_FFFF  # the low 32 bits
    refused = host.node.stats.sdo_refused
    host.batch([host.write_frame("vbus_voltage", 12.0), host.write_frame("axis0.current_state", 8)])
    assert host.node.stats.sdo_refused == refused + 2
    assert host.read_all(["axis0.current_state"])["axis0.current_state"] == 1


def test_every_function_is_called_and_those_with_outputs_answer(host: Host) -> None:
    # Each function called with zero arguments packed as its inputs say; one with outputs answers a
    # TxSdo (save_configuration from 0.6.11 only: the table here is 0.6.10), enter_dfu_mode is refused
    # (no bootloader). The rebooting ones last (a reboot takes the drive off the bus for 1 s).
    funcs = {p: e for p, e in host.endpoints.items() if e["type"] == "function"}
    rebooting = ("save_configuration", "erase_configuration", "reboot")
    order = [p for p in funcs if p not in rebooting] + [p for p in rebooting if p in funcs]
    answered = 0
    for p in order:
        e = funcs[p]
        fmt = "".join(FORMATS[a["type"]] for a in e["inputs"])
        args = [False if a["type"] == "bool" else 0 for a in e["inputs"]]
        frame = can.Message(arbitration_id=NODE << 5 | RX_SDO, is_extended_id=False,
                            data=struct.pack("<BHB" + fmt, OPCODE_WRITE, e["id"], 0, *args)[:8])
        replies = host.batch([frame], dt=1.1 if p in rebooting else 0.05)
        expects = bool(e["outputs"]) and p not in ("save_configuration", "enter_dfu_mode2")
        assert (e["id"] in replies) == expects, p
        answered += expects
    assert host.node.stats.sdo_refused == 2  # enter_dfu_mode, enter_dfu_mode2
    assert host.node.stats.reboots[0] == 3
    assert answered >= 1


def test_emulator_summary_says_which_endpoints_are_modelled(host: Host) -> None:
    summary = host.node.summary()["endpoints"]
    assert isinstance(summary, dict)
    assert summary["count"] == len(host.endpoints)
    assert set(summary["modelled"]) == (set(MODELLED) | set(FUNCTIONS)) & set(host.endpoints)
    assert summary["stored"] == len(_properties(host)) - len(set(MODELLED) & set(host.endpoints))


def test_a_write_cut_short_of_its_type_or_a_bool_not_0_or_1_is_refused(host: Host) -> None:
    ep = next(p for p, e in host.endpoints.items() if e["type"] == "float" and p not in MODELLED)
    flag = next(p for p, e in host.endpoints.items() if e["type"] == "bool" and p not in MODELLED)
    good = host.write_frame(ep, 1.5)
    cut = can.Message(arbitration_id=good.arbitration_id, data=bytes(good.data[:6]), is_extended_id=False)
    bad_bool = can.Message(arbitration_id=good.arbitration_id, is_extended_id=False,
                           data=struct.pack("<BHBB", OPCODE_WRITE, host.endpoints[flag]["id"], 0, 2))
    host.batch([good, cut, bad_bool])
    assert host.node.stats.sdo_refused == 2
    got = host.read_all([ep, flag])
    assert got[ep] == 1.5 and got[flag] is False
    assert not math.isnan(got[ep])
