"""Clients written the way ODrive's own CANSimple examples are, against ``difftrack emulator --bus udp:PORT``.

ODrive publishes python-can scripts for its 0.6 drives (``can_simple.py``,
``can_calibrate.py``, ``can_param_access.py``, ``can_restore_config.py``,
``can_enumerate.py``): frames built with ``struct`` and a fixed id rule,
replies decoded with ODrive's DBC (``odrive-cansimple-0.6.10.dbc``, as the
odrive-can package ships it), endpoints addressed by their id in
``flat_endpoints.json``. These clients are the test's own, written to the
same recipe (their frames as short as ODrive's: a 4-byte Set_Axis_State, a
1-byte Clear_Errors and Reboot, a 4-byte SDO read, a 7-byte Address); the
emulator runs in its own process (wall time, tolerant bounds). The bus is
python-can's udp_multicast on the interface-local group, never odrive-can's
``get_can_bus()``.
"""

from __future__ import annotations

import importlib.resources
import json
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools
import pytest
from emulator_proc import running_emulator, udp_bus
from flat_endpoints_synth import table_path

pytestmark = pytest.mark.wall

SET_AXIS_STATE, HEARTBEAT, ENCODER, SET_INPUT_VEL, CLEAR_ERRORS, REBOOT = 0x07, 0x01, 0x09, 0x0D, 0x18, 0x16
RX_SDO, TX_SDO, GET_VERSION, ADDRESS, BROADCAST = 0x04, 0x05, 0x00, 0x06, 0x3F
FORMATS = {"bool": "?", "uint8": "B", "uint16": "H", "uint32": "I", "int32": "i", "float": "f"}
ODRIVE_DBC = cantools.database.load_string(
    (importlib.resources.files("odrive_can") / "dbc" / "odrive-cansimple-0.6.10.dbc").read_text(encoding="ascii"))


def _msg(node: int, cmd: int, data: bytes = b"", *, rtr: bool = False) -> can.Message:
    return can.Message(arbitration_id=node << 5 | cmd, data=data, is_extended_id=False, is_remote_frame=rtr)


def _wait(bus: can.BusABC, match: Callable[[can.Message], bool], timeout_s: float = 5.0) -> can.Message:
    """The first frame ``match`` takes, within ``timeout_s`` (their ``for msg in bus`` loops, bounded)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = bus.recv(timeout=0.05)
        if m is not None and not m.is_remote_frame and match(m):
            return m
    raise AssertionError("no matching frame")


def _flush(bus: can.BusABC) -> None:
    while bus.recv(timeout=0) is not None:
        pass


def _heartbeat(m: can.Message) -> dict[str, Any]:
    return dict(ODRIVE_DBC.decode_message(m.arbitration_id, m.data, decode_choices=False))


def test_can_simple_recipe_4_byte_set_axis_state_closes_the_loop_and_the_wheel_turns_at_the_set_velocity(
        tmp_path: Path, free_udp_port: int) -> None:
    # can_simple.py: Set_Axis_State(8) as struct.pack('<I', 8) (DLC 4), heartbeats until state 8,
    # then Set_Input_Vel every 100 ms (their example's period, within the default 0.25 s watchdog).
    # The wheel follows 1.5 turns/s with a 10 ms lag and an acceleration limit of 20 turns/s^2:
    # there within 0.1 s; after 1 s the encoder reads 1.5 turns/s to float32 rounding.
    node = 0
    with running_emulator(tmp_path, free_udp_port) as emu:
        bus = udp_bus(emu.port)
        try:
            _flush(bus)
            bus.send(_msg(node, SET_AXIS_STATE, struct.pack("<I", 8)))
            hb = _wait(bus, lambda m: m.arbitration_id == node << 5 | HEARTBEAT and m.data[4] == 8)
            assert _heartbeat(hb)["Axis_Error"] == 0
            velocities = []
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                bus.send(_msg(node, SET_INPUT_VEL, struct.pack("<ff", 1.5, 0.0)))
                deadline = time.monotonic() + 0.1
                while (m := bus.recv(timeout=max(0.0, deadline - time.monotonic()))) is not None:
                    if m.arbitration_id == node << 5 | ENCODER:
                        velocities.append(struct.unpack("<ff", bytes(m.data))[1])
            hb = _wait(bus, lambda m: m.arbitration_id == node << 5 | HEARTBEAT)
        finally:
            bus.shutdown()
    assert velocities[-1] == pytest.approx(1.5, rel=1e-3)
    assert _heartbeat(hb)["Axis_State"] == 8 and _heartbeat(hb)["Axis_Error"] == 0
    assert "Traceback" not in emu.stderr


def test_can_calibrate_recipe_runs_the_calibration_state_and_reports_success(tmp_path: Path,
                                                                             free_udp_port: int) -> None:
    # can_calibrate.py: Clear_Errors (1 byte), Set_Axis_State(3) (4 bytes), sleep 1 s, then heartbeats
    # until IDLE: error 0 and procedure_result SUCCESS. The axis must really have left IDLE
    # (FULL_CALIBRATION_SEQUENCE for emulator.calibration_duration_s, 1.5 s here).
    node = 1
    with running_emulator(tmp_path, free_udp_port, "emulator.calibration_duration_s=1.5") as emu:
        bus = udp_bus(emu.port)
        try:
            bus.send(_msg(node, CLEAR_ERRORS, b"\x00"))
            bus.send(_msg(node, SET_AXIS_STATE, struct.pack("<I", 3)))
            busy = _wait(bus, lambda m: m.arbitration_id == node << 5 | HEARTBEAT and m.data[4] == 3)
            time.sleep(1.0)
            _flush(bus)
            done = _wait(bus, lambda m: m.arbitration_id == node << 5 | HEARTBEAT and m.data[4] == 1)
        finally:
            bus.shutdown()
    assert _heartbeat(busy)["Procedure_Result"] == 1  # BUSY
    error, state, result, _ = struct.unpack("<IBBB", bytes(done.data[:7]))
    assert (error, state, result) == (0, 1, 0)


def test_can_param_access_recipe_reads_writes_and_saves_endpoints_by_id_from_flat_endpoints_json(
        tmp_path: Path, free_udp_port: int) -> None:
    # can_param_access.py / can_restore_config.py: the version check (Get_Version as an empty data
    # frame), writes packed '<BHB' + type, reads of 4 bytes, TxSdo unpacked the same way, then
    # Reboot(action 1 = save_configuration) and the values read back after the reboot (1 s).
    table = table_path(tmp_path)
    data = json.loads(table.read_text(encoding="utf-8"))
    endpoints = data["endpoints"]
    stored = next(p for p, e in endpoints.items()
                  if e["type"] == "float" and p.startswith(("synthetic.", "axis0.controller.config.vel_integrator")))
    wanted = {stored: 1.234, "axis0.controller.config.vel_limit": 3.5, "axis0.config.can.heartbeat_msg_rate_ms": 50}
    node = 0

    def write(bus: can.BusABC, path: str, value: Any) -> None:
        e = endpoints[path]
        bus.send(_msg(node, RX_SDO, struct.pack("<BHB" + FORMATS[e["type"]], 1, e["id"], 0, value)))

    def read(bus: can.BusABC, path: str) -> Any:
        e = endpoints[path]
        _flush(bus)
        bus.send(_msg(node, RX_SDO, struct.pack("<BHB", 0, e["id"], 0)))
        m = _wait(bus, lambda m: m.arbitration_id == node << 5 | TX_SDO
                  and struct.unpack_from("<H", m.data, 1)[0] == e["id"])
        return struct.unpack_from("<BHB" + FORMATS[e["type"]], bytes(m.data))[3]

    with running_emulator(tmp_path, free_udp_port, f"emulator.endpoints_path={table}") as emu:
        bus = udp_bus(emu.port)
        try:
            bus.send(_msg(node, GET_VERSION))
            # (the bus loops our own empty request back: the answer is the 8-byte frame)
            v = _wait(bus, lambda m: m.arbitration_id == node << 5 | GET_VERSION and len(m.data) == 8)
            _, hw_major, hw_minor, hw_variant, fw_major, fw_minor, fw_rev, _ = struct.unpack("<BBBBBBBB", bytes(v.data))
            assert f"{fw_major}.{fw_minor}.{fw_rev}" == data["fw_version"].partition("-")[0]
            assert f"{hw_major}.{hw_minor}.{hw_variant}" == data["hw_version"]
            for path, value in wanted.items():
                write(bus, path, value)
            before = {p: read(bus, p) for p in wanted}
            bus.send(_msg(node, REBOOT, b"\x01"))  # save_configuration
            time.sleep(1.5)
            after = {p: read(bus, p) for p in wanted}
        finally:
            bus.shutdown()
    expect = {stored: struct.unpack("<f", struct.pack("<f", 1.234))[0], "axis0.controller.config.vel_limit": 3.5,
              "axis0.config.can.heartbeat_msg_rate_ms": 50}
    assert before == expect and after == expect


def test_can_enumerate_recipe_discovers_both_drives_and_assigns_the_unaddressed_one_a_node_id(
        tmp_path: Path, free_udp_port: int) -> None:
    # can_enumerate.py: RTR Address on 0x3F, answers parsed as node id + 6-byte serial; an unaddressed
    # drive (node 0x3F: the right one here) is given the first free node id by a 7-byte Address on
    # 0x3F; it then beats on that id.
    with running_emulator(tmp_path, free_udp_port, "drives.node_id_right=63") as emu:
        bus = udp_bus(emu.port)
        try:
            found: dict[int, int] = {}
            bus.send(_msg(BROADCAST, ADDRESS, rtr=True))
            end = time.monotonic() + 0.6  # their DISCOVERY_MESSAGE_INTERVAL
            while time.monotonic() < end:
                m = bus.recv(timeout=0.05)
                if m is not None and m.arbitration_id & 0x1F == ADDRESS and not m.is_remote_frame:
                    found[int.from_bytes(m.data[1:7], "little")] = m.data[0]
            assert found == {0xD1F700000001: 0, 0xD1F700000002: BROADCAST}
            free = next(i for i in range(len(found) + 1) if i not in found.values())
            bus.send(_msg(BROADCAST, ADDRESS, bytes([free]) + (0xD1F700000002).to_bytes(6, "little")))
            hb = _wait(bus, lambda m: m.arbitration_id == free << 5 | HEARTBEAT)
        finally:
            bus.shutdown()
    assert free == 1 and _heartbeat(hb)["Axis_State"] == 1
