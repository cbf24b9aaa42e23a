"""Mission protocol, vehicle side: upload, download, clear, progress, refusals.

Item 0 is home (stored, not part of the path); waypoints are items 1..n.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavproxy_util import Bench, default_sections
from pymavlink.dialects.v20 import all as M

from link.mavlink import (
    MODE_AUTO,
    CommandResult,
    LocalOrigin,
    MavlinkConfig,
    MissionSetCurrent,
    MissionStart,
    MissionUploaded,
    ParameterTable,
    VehicleStatus,
)
from link.mavlink.mission import EARTH_RADIUS_M

CFG = MavlinkConfig()
ORIGIN = LocalOrigin(CFG.origin_lat_deg, CFG.origin_lon_deg, CFG.origin_alt_m)
# degE7 rounding moves a point by at most half of 1e-7 deg: 0.5e-7 * pi/180 * R = 5.6 mm
DEG_E7_HALF_M = 0.5e-7 * math.pi / 180.0 * EARTH_RADIUS_M


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = Bench(ParameterTable.from_sections(default_sections()))
    b.connect()
    yield b
    counters = b.endpoint.counters
    b.close()
    assert counters.get("handler_errors", 0) == 0 and counters.get("internal_errors", 0) == 0, counters


def global_item(seq: int, north_m: float, east_m: float, command: int = M.MAV_CMD_NAV_WAYPOINT,
                frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> M.MAVLink_mission_item_int_message:
    lat, lon = ORIGIN.to_global(north_m, east_m)
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, int(seq == 0), 1,
                                              0, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7), 0.0, 0)


def upload(bench: Bench, items: list[object], *, max_steps: int = 40) -> list[object]:
    """Play the GCS side: MISSION_COUNT, then answer each MISSION_REQUEST_INT."""
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    seen = len(bench.gcs.received)
    for _ in range(max_steps):
        bench.step(1)
        new = bench.gcs.received[seen:]
        seen = len(bench.gcs.received)
        for msg in new:
            if msg.get_type() == "MISSION_REQUEST_INT":
                bench.gcs.send(items[msg.seq])
            if msg.get_type() == "MISSION_ACK":
                return new
    return []


def mission_acks(bench: Bench) -> list[int]:
    return [a.type for a in bench.gcs.of_type("MISSION_ACK")]


SQUARE = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]


def square_items() -> list[object]:
    return [global_item(0, 0.0, 0.0)] + [global_item(i + 1, n, e) for i, (n, e) in enumerate(SQUARE)]


# --- frames ------------------------------------------------------------------


@given(st.floats(-500, 500), st.floats(-500, 500))
def test_local_origin_round_trip(north: float, east: float) -> None:
    lat, lon = ORIGIN.to_global(north, east)
    assert ORIGIN.to_local(lat, lon) == pytest.approx((north, east), abs=1e-6)


def test_local_origin_one_degree_north_is_r_pi_over_180() -> None:
    # 1 deg of latitude on a sphere of radius R: R * pi / 180 = 111319.49 m
    north, east = ORIGIN.to_local(ORIGIN.lat_deg + 1.0, ORIGIN.lon_deg)
    assert north == pytest.approx(EARTH_RADIUS_M * math.pi / 180.0) and east == pytest.approx(0.0)


# --- upload ------------------------------------------------------------------


def test_upload_global_int_becomes_local_waypoints_without_home(bench: Bench) -> None:
    upload(bench, square_items())
    assert mission_acks(bench) == [M.MAV_MISSION_ACCEPTED]
    done = [r for r in bench.requests if isinstance(r, MissionUploaded)]
    assert len(done) == 1 and len(done[0].waypoints) == len(SQUARE)
    for got, want in zip(done[0].waypoints, SQUARE, strict=True):
        assert got == pytest.approx(want, abs=2 * DEG_E7_HALF_M)
    assert bench.endpoint.waypoints == done[0].waypoints


def test_upload_requests_items_in_order_and_targets_sender(bench: Bench) -> None:
    upload(bench, square_items())
    requests = bench.gcs.of_type("MISSION_REQUEST_INT")
    assert [r.seq for r in requests] == [0, 1, 2, 3, 4]
    assert {(r.target_system, r.target_component) for r in requests} == {(255, 190)}


def test_upload_legacy_mission_item_local_frame_in_metres(bench: Bench) -> None:
    items = [M.MAVLink_mission_item_message(1, 1, i, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                            0, 0, 0, 0, x, y, 0.0, 0)
             for i, (x, y) in enumerate([(0.0, 0.0), (1.5, -0.5), (3.0, 1.0)])]
    upload(bench, items)
    assert bench.endpoint.waypoints == ((1.5, -0.5), (3.0, 1.0))


def test_upload_local_int_frame_is_metres_times_1e4(bench: Bench) -> None:
    items = [M.MAVLink_mission_item_int_message(1, 1, i, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                                0, 0, 0, 0, x, y, 0.0, 0)
             for i, (x, y) in enumerate([(0, 0), (15000, -5000)])]
    upload(bench, items)
    assert bench.endpoint.waypoints == ((1.5, -0.5),)


def test_upload_out_of_order_item_is_requested_again(bench: Bench) -> None:
    items = square_items()
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    bench.step(1)
    bench.gcs.send(items[2])  # seq 0 was asked for
    bench.step(1)
    assert [r.seq for r in bench.gcs.of_type("MISSION_REQUEST_INT")] == [0, 0]


def test_upload_silent_gcs_retries_then_cancels_keeping_old_mission(bench: Bench) -> None:
    upload(bench, square_items())
    old = bench.endpoint.waypoints
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    bench.step(60)  # 3 s: far beyond (1 + 5 retries) x 0.25 s
    seq0 = [r for r in bench.gcs.of_type("MISSION_REQUEST_INT") if r.seq == 0]
    # 1 for the first upload, then 1 + mission_retries (5) for the silent one
    assert len(seq0) == 1 + 1 + CFG.mission_retries
    assert mission_acks(bench)[-1] == M.MAV_MISSION_OPERATION_CANCELLED
    assert bench.endpoint.waypoints == old


@pytest.mark.parametrize(("bad", "result"), [
    (global_item(2, 1.0, 1.0, command=M.MAV_CMD_NAV_TAKEOFF), M.MAV_MISSION_UNSUPPORTED),
    (global_item(2, 1.0, 1.0, frame=M.MAV_FRAME_LOCAL_ENU), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (global_item(2, 2000.0, 0.0), M.MAV_MISSION_INVALID),  # beyond mission_max_range_m (1 km)
])
def test_upload_bad_item_refused_and_old_mission_kept(bench: Bench, bad: object, result: int) -> None:
    upload(bench, square_items())
    old = bench.endpoint.waypoints
    items = [global_item(0, 0, 0), global_item(1, 1.0, 0.0), bad, global_item(3, 0.0, 1.0)]
    upload(bench, items)
    assert mission_acks(bench)[-1] == result
    assert bench.endpoint.waypoints == old
    assert len([r for r in bench.requests if isinstance(r, MissionUploaded)]) == 1
    assert bench.gcs.of_type("STATUSTEXT")  # says why


def test_upload_too_many_items_no_space(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, CFG.mission_max_items + 1, 0))
    bench.step(2)
    assert mission_acks(bench) == [M.MAV_MISSION_NO_SPACE]
    assert not bench.gcs.of_type("MISSION_REQUEST_INT")


def test_upload_fence_is_unsupported(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 4, M.MAV_MISSION_TYPE_FENCE))
    bench.step(2)
    acks = bench.gcs.of_type("MISSION_ACK")
    assert [(a.type, a.mission_type) for a in acks] == [(M.MAV_MISSION_UNSUPPORTED, M.MAV_MISSION_TYPE_FENCE)]


def test_upload_from_second_gcs_while_busy_denied(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    bench.step(1)
    other = M.MAVLink(None, 254, 190)
    bench.gcs.send_raw(M.MAVLink_mission_count_message(1, 1, 2, 0).pack(other))
    bench.step(1)
    denied = [a for a in bench.gcs.of_type("MISSION_ACK") if a.target_system == 254]
    assert [a.type for a in denied] == [M.MAV_MISSION_DENIED]


def test_gcs_mission_ack_cancels_upload(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    bench.step(1)
    bench.gcs.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0))
    bench.step(20)
    assert len(bench.gcs.of_type("MISSION_REQUEST_INT")) == 1


# --- download and clear ------------------------------------------------------


def test_download_returns_the_uploaded_items(bench: Bench) -> None:
    items = square_items()
    upload(bench, items)
    bench.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    count = bench.wait_for("MISSION_COUNT", max_steps=3)
    assert count.count == len(items)
    for seq in range(len(items)):
        bench.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
    bench.step(2)
    got = bench.gcs.of_type("MISSION_ITEM_INT")
    assert [(m.seq, m.x, m.y, m.command) for m in got] == [(i.seq, i.x, i.y, i.command) for i in items]


def test_download_legacy_request_answers_float_item(bench: Bench) -> None:
    items = square_items()
    upload(bench, items)
    bench.gcs.send(M.MAVLink_mission_request_message(1, 1, 2, 0))
    item = bench.wait_for("MISSION_ITEM", max_steps=3)
    assert item.seq == 2 and item.x == pytest.approx(items[2].x / 1e7)


def test_download_bad_seq_invalid_sequence(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 3, 0))
    bench.step(2)
    assert mission_acks(bench) == [M.MAV_MISSION_INVALID_SEQUENCE]


def test_download_fence_has_zero_items(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_mission_request_list_message(1, 1, M.MAV_MISSION_TYPE_FENCE))
    assert bench.wait_for("MISSION_COUNT", max_steps=3).count == 0


def test_clear_all_empties_mission_and_tells_loop(bench: Bench) -> None:
    upload(bench, square_items())
    bench.gcs.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
    bench.step(2)
    assert mission_acks(bench)[-1] == M.MAV_MISSION_ACCEPTED
    assert bench.requests[-1] == MissionUploaded(()) and bench.endpoint.waypoints == ()


def test_count_zero_is_a_clear(bench: Bench) -> None:
    upload(bench, square_items())
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 0, 0))
    bench.step(2)
    assert bench.endpoint.waypoints == () and bench.requests[-1] == MissionUploaded(())


# --- start and progress ------------------------------------------------------


def _command(bench: Bench, cmd: int, *params: float) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    bench.gcs.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))


def test_mission_start_goes_to_loop_from_the_current_or_the_given_waypoint(bench: Bench) -> None:
    upload(bench, square_items())
    _command(bench, M.MAV_CMD_MISSION_START, 2, 0)  # from item 2: waypoint index 1, to the end
    request = bench.step(1)[0]
    assert request == MissionStart(request.token, 1, None)
    bench.endpoint.complete_command(request, CommandResult.ACCEPTED)
    _command(bench, M.MAV_CMD_MISSION_START, 0, 0)  # param1 0: from the current item (ArduPilot)
    request = bench.step(1)[0]
    assert request == MissionStart(request.token, None, None)
    bench.endpoint.complete_command(request, CommandResult.ACCEPTED)
    bench.step(1)
    assert [a.result for a in bench.gcs.of_type("COMMAND_ACK")] == [M.MAV_RESULT_ACCEPTED] * 2


def test_set_current_command_and_message_give_index(bench: Bench) -> None:
    upload(bench, square_items())
    _command(bench, M.MAV_CMD_DO_SET_MISSION_CURRENT, 3)
    bench.gcs.send(M.MAVLink_mission_set_current_message(1, 1, 2))
    new = bench.step(1)
    # seq 3 and seq 2 are waypoint indices 2 and 1 (home is seq 0)
    assert [(type(r), r.index) for r in new] == [(MissionSetCurrent, 2), (MissionSetCurrent, 1)]


def test_mission_current_follows_index_and_reached_sent_once(bench: Bench) -> None:
    upload(bench, square_items())
    bench.status = VehicleStatus(armed=True, mode=MODE_AUTO, mission_index=1, mission_reached_index=0)
    current = bench.wait_for("MISSION_CURRENT", max_steps=3)
    # index 1 is seq 2; total excludes home: 4
    assert (current.seq, current.total, current.mission_state) == (2, 4, M.MISSION_STATE_ACTIVE)
    bench.step(30)
    bench.status = VehicleStatus(armed=True, mode=MODE_AUTO, mission_index=3, mission_reached_index=2)
    bench.step(3)
    reached = [m.seq for m in bench.gcs.of_type("MISSION_ITEM_REACHED")]
    assert reached == [1, 2, 3]  # indices 0, 1, 2 once each, though index 1 was skipped over


def test_mission_current_complete_after_last_reached(bench: Bench) -> None:
    upload(bench, square_items())
    bench.status = VehicleStatus(mode=MODE_AUTO, mission_index=3, mission_reached_index=3)
    msg = bench.wait_for("MISSION_CURRENT", max_steps=25, where=lambda m: m.mission_state == M.MISSION_STATE_COMPLETE)
    assert msg is not None and msg.seq == 4
