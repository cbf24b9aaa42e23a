"""GcsBridge between a pymavlink ground station and the real FirmwareLoop, stepped in simulated time.

The deployed bridge (``link.runtime.gcs``) with the real loop and supervisor
on the exact plant (``hil_sim.plants.IdealPlant``), the runner's order of
calls per cycle, and a loopback ground station: the parameter log, the
current mission item, the battery, GUIDED end to end.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from gcs_rig import Rig, upload
from pymavlink.dialects.v20 import all as M

from firmware_model.supervisor_io import State
from link.mavlink import MODE_GUIDED
from link.runtime.gcs import ParameterChange


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    r.step(2)
    assert r.gcs.peer is not None
    yield r
    counters = r.bridge.endpoint.counters
    r.close()
    assert counters.get("handler_errors", 0) == 0 and counters.get("internal_errors", 0) == 0


def _arm(rig: Rig) -> None:
    rig.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.step(4)
    assert rig.loop.supervisor.state is State.HOLD


def test_parameter_log_keeps_each_change_with_time_name_key_old_and_new(rig: Rig) -> None:
    rig.step(18)  # 1 s after the first cycle (T = 0.05 s)
    rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_EPS", 0.0125, M.MAV_PARAM_TYPE_REAL32))
    rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"FS_GUIDED_TMO", 0.0, M.MAV_PARAM_TYPE_REAL32))  # 0 = off
    rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_EPS", 5.0, M.MAV_PARAM_TYPE_REAL32))  # refused
    rig.step(2)
    log = rig.bridge.parameter_log
    t = log[0].time_s
    assert log == (ParameterChange(t, "CTL_EPS", "controller.switch_epsilon", 0.005, 0.0125),
                   ParameterChange(t, "FS_GUIDED_TMO", "failsafe.guided_timeout_s", 0.5, None))
    assert t == pytest.approx(20 * rig.config.controller.period_s)  # the 21st cycle serviced both
    # the configuration as it is now: what the report states at the end
    assert rig.bridge.store.sections["controller"].switch_epsilon == 0.0125
    assert rig.loop.supervisor.config.guided_timeout_s is None
    report = rig.bridge.report()
    assert report["parameter_log"][0] == {"time_s": t, "name": "CTL_EPS", "key": "controller.switch_epsilon",
                                          "old": 0.005, "new": 0.0125}
    assert report["param_changes"] == 1 and report["parameter_log_dropped"] == 0


def test_set_current_mission_item_runs_the_mission_from_that_waypoint(rig: Rig) -> None:
    points = [(0.5, 0.1), (1.0, 0.1), (1.5, 0.1)]
    upload(rig, points)
    rig.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 3)  # item 3: the last waypoint (index 2)
    rig.step(6)
    assert [a.result for a in rig.gcs.of_type("COMMAND_ACK") if a.command == 224] == [M.MAV_RESULT_ACCEPTED]
    assert rig.loop.mission is not None and len(rig.loop.mission.waypoints) == 1
    assert rig.loop.mission.waypoints[0] == pytest.approx(points[2], abs=0.02)
    assert rig.last("MISSION_CURRENT").seq == 3 and rig.last("MISSION_CURRENT").total == 3
    _arm(rig)
    rig.command(M.MAV_CMD_MISSION_START, 0, 0)
    rig.step(200)  # 10 s: the 1.5 m to the last waypoint at 0.3 m/s
    x1, x2, _ = rig.plant.true_pose
    assert math.hypot(x1 - 1.5, x2 - 0.1) < 0.05
    reached = [m.seq for m in rig.gcs.of_type("MISSION_ITEM_REACHED")]
    assert reached == [3]  # only the waypoint run (items 1 and 2 were skipped)


def test_battery_shown_when_one_drive_reports_its_bus_voltage(rig: Rig) -> None:
    rig.volts = 23.5  # the left drive answered Get_Bus_Voltage_Current, the right not yet
    rig.step(25)
    msg = rig.last("SYS_STATUS")
    assert msg.voltage_battery == 23500 and msg.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_guided_entered_without_setpoint_then_a_velocity_setpoint_moves_and_times_out(rig: Rig) -> None:
    _arm(rig)
    rig.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_GUIDED)
    rig.step(2)
    assert rig.loop.supervisor.state is State.GUIDED
    assert [a.result for a in rig.gcs.of_type("COMMAND_ACK") if a.command == 176] == [M.MAV_RESULT_ACCEPTED]
    assert rig.last("HEARTBEAT").custom_mode == MODE_GUIDED  # announced in the next cycle
    before = rig.plant.true_pose
    rig.gcs.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_BODY_NED, 4039, 0, 0, 0, 0.3, 0, 0, 0, 0, 0, 0, 0))  # MAVProxy's "velocity 0.3 0 0"
    rig.step(30)  # 1.5 s: followed for the 0.5 s timeout, then a stop
    moved = math.hypot(rig.plant.true_pose[0] - before[0], rig.plant.true_pose[1] - before[1])
    assert 0.1 < moved < 0.3 * 0.6  # up to 0.3 m/s for 0.5 s and the stop ramp
    assert rig.plant.wheel_speeds_radps == (0.0, 0.0) and rig.loop.supervisor.state is State.GUIDED
    rig.step(40)
    assert any(t.text.startswith("guided setpoint timed out") for t in rig.gcs.of_type("STATUSTEXT"))


def test_a_long_mission_uploaded_in_auto_is_planned_off_the_cycle_and_the_loop_goes_on(rig: Rig) -> None:
    import time

    rig.close()
    rig = Rig("controller.period_s=0.01", background_planning=True)
    try:
        rig.step(2)
        rig.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        rig.step(40)
        assert rig.loop.supervisor.state is State.HOLD
        rig.command(M.MAV_CMD_DO_SET_MODE, 1, 10)  # ArduRover AUTO: the scenario runs
        rig.step(20)
        assert rig.loop.supervisor.state is State.AUTO
        # 40 legs of about 10 m: over 100,000 steps at T = 0.01 s; planning it takes most of a second.
        upload(rig, [(10.0 if i % 2 else -10.0, 2.0 * i) for i in range(1, 41)])
        cycle_s: list[float] = []
        t0 = time.perf_counter()
        while rig.loop.mission is None or rig.loop.mission_pending:
            t = time.perf_counter()
            rig.step(1)
            cycle_s.append(time.perf_counter() - t)
            assert time.perf_counter() - t0 < 120, "the plan never arrived"
            # Paced at the period, as a wall-clock loop sleeps between its cycles: stepped back to back
            # the loop thread took the interpreter from the worker at its 0.1 ms switch interval, and the
            # plan took 13-31 s (530,000 cycles) instead of about 1.4 s (117 cycles).
            time.sleep(0.01)
        plan_s = time.perf_counter() - t0
        assert rig.loop.mission.reference.n_steps > 100_000
        # Meanwhile the loop cycled on (holding still in AUTO), each cycle far shorter than the plan.
        assert len(cycle_s) >= 2 and max(cycle_s) < plan_s / 2, (max(cycle_s), plan_s)
        assert rig.loop.supervisor.state is State.AUTO
    finally:
        rig.close()


def test_on_cost_hook_is_called_once_per_cycle_with_a_duration() -> None:
    # The bench's timing hook (difftrack bench mavlink): one call per cycle, after after_step, with the
    # seconds before_step + after_step took. 5 cycles -> 5 calls; the values are durations (>= 0), not
    # judged here (no timing assertions in the suite).
    costs: list[float] = []
    rig = Rig(on_cost=costs.append)
    try:
        rig.step(5)
        assert len(costs) == 5 and all(isinstance(c, float) and c >= 0.0 for c in costs)
        assert rig.gcs.of_type("HEARTBEAT")  # the bridge still did its work
    finally:
        rig.close()


def test_each_command_taken_and_its_answer_reach_the_on_notice_hook_in_words() -> None:
    from link.mavlink import ArmDisarm, CommandResult
    from link.runtime.gcs_notices import answer_words

    rig = Rig()
    said: list[tuple[float, str, bool]] = []
    rig.bridge.on_notice = lambda t, text, warning: said.append((t, text, warning))
    try:
        rig.step(2)
        rig.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        rig.step(10)
        rig.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        rig.step(2)
    finally:
        rig.close()
    assert [text for _, text, _ in said] == ["ground station asks: arm", "answered arm: ACCEPTED",
                                             "ground station asks: disarm", "answered disarm: ACCEPTED"]
    assert not any(w for _, _, w in said)
    assert 0.0 < said[1][0] < 0.6 and said[0][0] < said[1][0]  # run times: the answer once both drives confirmed
    # a refusal is a warning, with its reason
    assert answer_words(ArmDisarm(1, True), CommandResult.FAILED, "arming timed out") == (
        "answered arm: FAILED (arming timed out)", True)
