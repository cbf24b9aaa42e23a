"""A third-party ODrive client, odrive-can 2.1.0, against ``difftrack emulator --bus udp:PORT``.

The client is used as its users use it (its own DBC, its own asyncio reader
thread), handed a python-can bus of the test's own on the interface-local
group: never its ``get_can_bus()`` (traps: docs/third-party.md).
Its examples are written for a drive with the watchdog off, as a factory
drive ships: the emulator runs with ``emulator.watchdog_enabled=false``.
Wall time; tolerant bounds.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest
from emulator_proc import running_emulator, udp_bus
from odrive_can.odrive import CanMsg, HeartbeatError, ODriveCAN

pytestmark = pytest.mark.wall

FACTORY = ("emulator.watchdog_enabled=false",)


def _run(flow: Callable[[ODriveCAN], Awaitable[None]], port: int, axis_id: int = 0) -> None:
    """Start the client on its own bus, run ``flow``, stop it (its reader thread joins)."""

    async def main() -> None:
        drv = ODriveCAN(axis_id, can_bus=udp_bus(port))
        try:
            await asyncio.wait_for(drv.start(), 15.0)
            await flow(drv)
        finally:
            drv.stop()
            drv._bus.shutdown()  # noqa: SLF001 - the bus is ours; the client only shuts it in __del__

    asyncio.run(main())


async def _request(drv: ODriveCAN, name: str, key: str) -> dict[str, Any]:
    """The client's generic RTR getter, retried while it hands back a stale cyclic frame of
    another message (its one-item response queue: a documented quirk)."""
    for _ in range(8):
        try:
            data = await drv._request(name, timeout=1.0)  # noqa: SLF001 - its getter for these messages
        except TimeoutError:
            continue
        if key in data:
            return dict(data)
        await asyncio.sleep(0.05)
    raise AssertionError(f"no {name} reply with {key}")


def test_position_control_flow_of_odrive_can_reaches_each_target(tmp_path: Path, free_udp_port: int) -> None:
    # The flow of odrive-can's examples/position_control.py: gains, trajectory limits,
    # Set_Absolute_Position 0, POSITION_CONTROL + POS_FILTER, closed loop, Set_Input_Pos.
    # pos_gain 5 within vel_limit 2 turns/s: 1.5 turns in < 1 s + a 0.2 s time constant tail.
    positions: list[float] = []

    def on_feedback(msg: CanMsg, caller: ODriveCAN) -> None:
        positions.append(float(msg.data["Pos_Estimate"]))

    async def flow(drv: ODriveCAN) -> None:
        drv.check_alive()
        drv.clear_errors()
        await asyncio.sleep(0.3)
        drv.check_errors()
        drv.set_pos_gain(5.0)
        drv.set_traj_vel_limit(40.0)
        drv.set_traj_accel_limits(120.0, 120.0)
        drv.set_linear_count(0)
        drv.set_controller_mode("POSITION_CONTROL", "POS_FILTER")
        await drv.set_axis_state("CLOSED_LOOP_CONTROL")
        drv.check_errors()
        drv.feedback_callback = on_feedback
        for target in (1.5, -0.5):
            drv.set_input_pos(target)
            await asyncio.sleep(3.0)
            assert positions[-1] == pytest.approx(target, abs=0.01), (target, positions[-5:])
            assert drv._last_heartbeat is not None  # noqa: SLF001
            assert drv._last_heartbeat.data["Trajectory_Done_Flag"] == 1  # noqa: SLF001
        assert drv.axis_state == "CLOSED_LOOP_CONTROL"
        drv.check_errors()

    with running_emulator(tmp_path, free_udp_port, *FACTORY) as emu:
        _run(flow, emu.port)
    assert "Traceback" not in emu.stderr


def test_telemetry_getters_of_odrive_can_get_plausible_answers(tmp_path: Path, free_udp_port: int) -> None:
    # Axis 1 at a steady 1 turn/s: friction torque 0.02 Nm (0.24 A at 0.083 Nm/A), mechanical
    # power 0.02 x 2 pi = 0.126 W, electrical 24 V x (0.05 + 0.3) A = 8.4 W, near ambient 25 degC.
    async def flow(drv: ODriveCAN) -> None:
        drv.clear_errors()
        drv.set_controller_mode("VELOCITY_CONTROL", "PASSTHROUGH")
        await drv.set_axis_state("CLOSED_LOOP_CONTROL")
        drv.set_input_vel(1.0)
        await asyncio.sleep(1.0)
        iq = await _request(drv, "Get_Iq", "Iq_Measured")
        torques = await _request(drv, "Get_Torques", "Torque_Estimate")
        powers = await _request(drv, "Get_Powers", "Mechanical_Power")
        temps = await _request(drv, "Get_Temperature", "Motor_Temperature")
        bus = await _request(drv, "Get_Bus_Voltage_Current", "Bus_Voltage")
        version = await _request(drv, "Get_Version", "Fw_Version_Minor")
        errors = await _request(drv, "Get_Error", "Active_Errors")
        enc = await _request(drv, "Get_Encoder_Estimates", "Vel_Estimate")
        assert enc["Vel_Estimate"] == pytest.approx(1.0, abs=1e-3)
        assert torques["Torque_Estimate"] == pytest.approx(0.02, rel=0.05)
        assert iq["Iq_Measured"] == pytest.approx(0.02 / 0.083, rel=0.05)
        assert powers["Mechanical_Power"] == pytest.approx(0.02 * 2 * math.pi, rel=0.05)
        assert powers["Electrical_Power"] == pytest.approx(24.0 * 0.35, rel=0.05)
        assert 25.0 <= temps["Motor_Temperature"] < 26.0 and 25.0 <= temps["FET_Temperature"] < 26.0
        assert 23.0 < bus["Bus_Voltage"] <= 24.0 and bus["Bus_Current"] > 0.0
        assert (version["Fw_Version_Major"], version["Fw_Version_Minor"], version["Fw_Version_Revision"]) == (0, 6, 10)
        assert errors["Active_Errors"] == "NONE"

    with running_emulator(tmp_path, free_udp_port, *FACTORY) as emu:
        _run(flow, emu.port, axis_id=1)
    assert "Traceback" not in emu.stderr


def test_reboot_flow_of_odrive_can_sees_the_drive_go_away_and_come_back_fresh(tmp_path: Path,
                                                                           free_udp_port: int) -> None:
    # Turn the wheel ~1 turn, Reboot: the client's heartbeat check (0.5 s) fails during the
    # 1 s gap (emulator.reboot_duration_s),
    # then the drive is back IDLE with no error and its position estimate restarted near 0
    # (the unpowered wheel coasts 1^2 / (2 x 10) = 0.05 turns after the restart).
    gap_seen: list[bool] = []

    async def flow(drv: ODriveCAN) -> None:
        drv.set_controller_mode("VELOCITY_CONTROL", "PASSTHROUGH")
        await drv.set_axis_state("CLOSED_LOOP_CONTROL")
        drv.set_input_vel(1.0)
        await asyncio.sleep(1.0)
        before = await _request(drv, "Get_Encoder_Estimates", "Pos_Estimate")
        assert before["Pos_Estimate"] > 0.8
        drv.set_axis_state_no_wait("IDLE")  # a 0.6 drive reboots from IDLE only (ODrive's DBC)
        drv.reboot()
        for _ in range(50):  # 2.5 s
            await asyncio.sleep(0.05)
            try:
                drv.check_alive()
            except HeartbeatError:
                gap_seen.append(True)
        drv.check_alive()
        assert drv.axis_state == "IDLE"
        drv.check_errors()
        # On a loaded machine the client's one-item response queue may still hold an estimate the
        # drive streamed before its reboot (>= 0.8 turns); newer replies follow within the stream's
        # 10 ms. A drive that never restarted its estimate keeps answering >= 0.8 and fails below.
        after = await _request(drv, "Get_Encoder_Estimates", "Pos_Estimate")
        for _ in range(20):
            if after["Pos_Estimate"] < 0.5:
                break
            await asyncio.sleep(0.05)
            after = await _request(drv, "Get_Encoder_Estimates", "Pos_Estimate")
        assert after["Pos_Estimate"] == pytest.approx(0.05, abs=0.01)

    with running_emulator(tmp_path, free_udp_port, *FACTORY) as emu:
        _run(flow, emu.port)
    assert gap_seen, "the client never saw the heartbeat stop"
    assert "Traceback" not in emu.stderr


def test_estop_with_setpoints_streaming_latches_estop_alone_and_clear_errors_rearms(tmp_path: Path,
                                                                                   free_udp_port: int) -> None:
    # The drive's watchdog on (the emulator's default, 0.25 s), setpoints every 50 ms from a task:
    # Estop disarms with ESTOP_REQUESTED; the setpoints that follow still feed the watchdog (every
    # frame to the axis does, in any state, as ODrive's firmware), so it never adds
    # WATCHDOG_TIMER_EXPIRED. Clear_Errors (odrive-can's is the DBC's 1-byte frame) clears it.
    async def flow(drv: ODriveCAN) -> None:
        drv.clear_errors()
        drv.set_controller_mode("VELOCITY_CONTROL", "PASSTHROUGH")
        running = True

        async def stream() -> None:
            while running:
                drv.set_input_vel(0.5)
                await asyncio.sleep(0.05)

        task = asyncio.create_task(stream())
        try:
            await drv.set_axis_state("CLOSED_LOOP_CONTROL")
            await asyncio.sleep(0.5)
            drv._send_message("Estop")  # noqa: SLF001 - odrive-can's own way to send it
            await asyncio.sleep(1.0)
            hb = drv._last_heartbeat  # noqa: SLF001
            assert hb is not None
            assert (hb.data["Axis_State"], str(hb.data["Axis_Error"])) == ("IDLE", "ESTOP_REQUESTED")
            drv.clear_errors()
            await asyncio.sleep(0.3)
            drv.check_errors()
            await drv.set_axis_state("CLOSED_LOOP_CONTROL")
            assert drv.axis_state == "CLOSED_LOOP_CONTROL"
        finally:
            running = False
            await task

    with running_emulator(tmp_path, free_udp_port) as emu:
        _run(flow, emu.port)
    assert "Traceback" not in emu.stderr
