"""The ground-station process cases' parts: the mission they upload, the fragments they flood with, their checks.

The cases themselves run in wall time in ``difftrack bench faults`` (not
in the test suite); what they are judged by is tested here against inputs
built by hand, so the checks are seen to fail when they should.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import all as mavlink2

from firmware_model.missions import mission_reference
from hil_sim.campaign.gcs_cases import (
    MISSION_PASS_M,
    SURVEY_MIN_STEPS,
    _mission_findings,
    _param_flood_findings,
    _survey_findings,
)
from hil_sim.campaign.gcs_scripts import (
    JUMP_AFTER_ITEM,
    JUMP_TO_ITEM,
    MISSION_WAYPOINTS,
    PARAM_FLOOD_DURATION_S,
    PARAM_FLOOD_NAME,
    PARAM_FLOOD_PER_S,
    FloodScript,
    MissionScript,
    ParamFloodScript,
    SurveyScript,
    mission_items,
    mission_waypoints,
    survey_waypoints,
)
from hil_sim.campaign.gcs_station import UdpGcs

FLOWN = f"mission flown: the robot passed within {MISSION_PASS_M:g} m of items 2, 3, 39, 40"


def test_the_mission_is_40_waypoints_heavy_to_plan_and_the_jump_is_a_straight_line() -> None:
    wps = mission_waypoints()
    assert len(wps) == MISSION_WAYPOINTS
    m = mission_reference((0.3, 0.3), wps, speed_mps=0.3, corner_radius_m=0.3, period_s=0.05)
    # 25 m of loop + 3.6 m of line at 0.3 m/s and T = 0.05 s: about 1900 steps (well over 1500).
    assert m.reference.n_steps > 1500
    # Items 3, 39 and 40 lie on the x1 axis, in that order: the jump goes straight on.
    on_axis = [wps[JUMP_AFTER_ITEM - 1], wps[JUMP_TO_ITEM - 1], wps[MISSION_WAYPOINTS - 1]]
    assert all(y == 0.0 for _, y in on_axis) and [x for x, _ in on_axis] == sorted(x for x, _ in on_axis)
    items = mission_items(wps)
    assert len(items) == MISSION_WAYPOINTS + 1 and items[0].current == 1  # item 0 is home
    assert (items[1].x, items[1].y) == (round(wps[0][0] * 1e4), 0)  # local frame: metres x 1e4


def test_a_flood_fragment_is_ten_bytes_of_a_heartbeat_that_never_completes_a_packet() -> None:
    gcs = UdpGcs()
    script = FloodScript(gcs)
    try:
        assert len(script.fragment) == 10 and script.fragment[0] == 0xFD  # MAVLink 2 start byte
        whole = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink2.MAVLink(None, 6, 8))
        assert whole.startswith(script.fragment) and len(whole) > 10
        parser = mavlink2.MAVLink(None)
        assert parser.parse_char(script.fragment) is None  # the packet never completes
    finally:
        script.close()
        gcs.close()


def _script(ack: int = mavlink2.MAV_MISSION_ACCEPTED) -> MissionScript:
    gcs = UdpGcs()
    gcs.close()
    script = MissionScript(gcs)
    script.t_upload_s, script.t_ack_s, script.ack_type = 10.0, 12.0, ack
    script.items_sent = len(script.items)
    script.reached, script.reached_at_s = [1, 2, 3, 39, 40], [13.0, 14.0, 15.0, 16.0, 17.0]
    return script


def _report(uploads: int = 1, progress: float = 1.0) -> dict[str, Any]:
    return {"mavlink": {"mission_uploads": uploads}, "status": {"progress": progress}, "reference": {}}


def _truth_through(points: list[tuple[float, float]], miss_m: float = 0.0) -> list[tuple[float, ...]]:
    return [(20.0 + i, x, y + miss_m, 0.0, 0.0, 0.0) for i, (x, y) in enumerate(points)]


def test_mission_checks_pass_when_the_robot_went_through_the_items_and_fail_when_it_missed_them() -> None:
    wps = mission_waypoints()
    through = _truth_through(wps)
    _, checks = _mission_findings(_script(), _report(), through)
    assert all(checks.values()), checks
    # 0.2 m to the side of every waypoint: more than MISSION_PASS_M (0.15 m).
    _, checks = _mission_findings(_script(), _report(), _truth_through(wps, miss_m=0.2))
    assert not checks[FLOWN]
    # Item 1's own corner is not judged (its approach depends on where the figure-eight left the robot).
    _, checks = _mission_findings(_script(), _report(), [r for r in through if r[1:3] != wps[0]])
    assert checks[FLOWN]


def test_mission_checks_fail_on_a_refused_upload_an_unreached_end_or_no_upload_counted() -> None:
    through = _truth_through(mission_waypoints())
    accepted = "mission accepted (MISSION_ACK ACCEPTED, counted)"
    end = f"item {MISSION_WAYPOINTS} reported reached, the path's end"
    assert not _mission_findings(_script(ack=mavlink2.MAV_MISSION_ERROR), _report(), through)[1][accepted]
    assert not _mission_findings(_script(), _report(uploads=0), through)[1][accepted]
    assert not _mission_findings(_script(), _report(progress=0.9), through)[1][end]
    short = _script()
    short.reached, short.reached_at_s = [1, 2, 3, 39], [13.0, 14.0, 15.0, 16.0]
    assert not _mission_findings(short, _report(), through)[1][end]


def _param_flood(sent: int, answers: int) -> ParamFloodScript:
    gcs = UdpGcs()
    gcs.close()
    script = ParamFloodScript(gcs)
    script.t_start_s, script.sent = 1.0, sent
    # PARAM_VALUE answers of the flooded gain as the station would have received them
    value = mavlink2.MAVLink_param_value_message(PARAM_FLOOD_NAME.encode(), 0.7, mavlink2.MAV_PARAM_TYPE_REAL32, 26, 0)
    gcs.received = [(2.0, value)] * answers
    return script


def test_param_flood_checks_count_every_set_answered_or_dropped_and_fail_on_a_set_lost_unseen() -> None:
    wanted = int(PARAM_FLOOD_PER_S * PARAM_FLOOD_DURATION_S)
    report = {"mavlink": {"rx_bulk_dropped": 200, "rx_deferred": 5}, "status": {"progress": 1.0}}
    _, checks = _param_flood_findings(_param_flood(wanted, wanted - 200), report)
    assert all(checks.values()), checks  # 4800 answered + 200 counted dropped = 5000 sent
    _, checks = _param_flood_findings(_param_flood(wanted, wanted - 201), report)
    assert not checks["every set answered (PARAM_VALUE) or counted dropped"]  # one set neither answered nor counted
    _, checks = _param_flood_findings(_param_flood(wanted - 1, wanted), report)
    assert not checks[f"flood sent ({wanted} PARAM_SETs)"]


def test_the_survey_is_8_waypoints_with_600_m_legs_and_its_checks_need_it_installed_and_tracked() -> None:
    points = survey_waypoints()
    assert len(points) == 8 and max(x for x, _ in points) == 600.0
    gcs = UdpGcs()
    gcs.close()
    script = SurveyScript(gcs)
    script.t_upload_s, script.t_ack_s, script.ack_type = 1.0, 1.5, mavlink2.MAV_MISSION_ACCEPTED

    def report(steps: int, progress: float, uploads: int = 1) -> dict[str, Any]:
        return {"mavlink": {"mission_uploads": uploads},
                "status": {"reference_steps": steps, "progress": progress}}

    installed = f"survey installed and tracked (over {SURVEY_MIN_STEPS} steps, progress > 0)"
    assert all(_survey_findings(script, report(165_000, 0.001))[1].values())
    assert not _survey_findings(script, report(2_000, 0.5))[1][installed]  # still the figure-eight
    assert not _survey_findings(script, report(165_000, 0.0))[1][installed]  # installed, never tracked
    assert not _survey_findings(script, report(165_000, 0.001, uploads=0))[1][
        "survey accepted (MISSION_ACK ACCEPTED, counted)"]
