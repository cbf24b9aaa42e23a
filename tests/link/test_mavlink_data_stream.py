"""REQUEST_DATA_STREAM as ArduPilot takes it (``link.mavlink.stream_handlers``): stream groups, rate 0 stops.

QGroundControl's ArduPilot support and MAVProxy set telemetry rates with
this legacy message; ArduPilot applies ``req_message_rate`` to every message
of the named group. A loopback pymavlink ground station steps the endpoint
in simulated time (``mavproxy_util.Bench``, 20 steps per second).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from mavproxy_util import Bench, acks, command, default_sections, endpoint_bench, finish_bench
from pymavlink.dialects.v20 import all as M

from link.mavlink import SectionStore
from link.mavlink.stream_handlers import STREAM_GROUPS


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = endpoint_bench(SectionStore(default_sections()))
    yield b
    finish_bench(b)


def _request(bench: Bench, stream_id: int, rate_hz: int, start_stop: int = 1) -> None:
    bench.gcs.send(M.MAVLink_request_data_stream_message(1, 1, stream_id, rate_hz, start_stop))
    bench.step(1)


def _count(bench: Bench, kind: str, steps: int) -> int:
    start = len(bench.gcs.of_type(kind))
    bench.step(steps)
    return len(bench.gcs.of_type(kind)) - start


def test_position_group_at_2_hz_sends_global_position_int_at_2_hz_and_rate_0_stops_it(bench: Bench) -> None:
    _request(bench, M.MAV_DATA_STREAM_POSITION, 2)
    # 10 s = 200 steps of 0.05 s; at 2 Hz on a grid from the request: 20 messages, each group member.
    assert _count(bench, "GLOBAL_POSITION_INT", 200) == 20
    assert _count(bench, "LOCAL_POSITION_NED", 200) == 20
    # the other groups kept their rates: ATTITUDE (EXTRA1) at the default 5 Hz, 10 s -> 50
    assert _count(bench, "ATTITUDE", 200) == 50
    _request(bench, M.MAV_DATA_STREAM_POSITION, 0)
    assert _count(bench, "GLOBAL_POSITION_INT", 100) == 0
    assert _count(bench, "LOCAL_POSITION_NED", 100) == 0
    # start_stop = 0 stops a group whatever the rate says
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 10, start_stop=0)
    assert _count(bench, "ATTITUDE", 100) == 0
    assert not bench.gcs.of_type("COMMAND_ACK")  # REQUEST_DATA_STREAM has no answer


def test_all_sets_every_group_and_leaves_the_heartbeat_at_1_hz(bench: Bench) -> None:
    _request(bench, M.MAV_DATA_STREAM_ALL, 4)  # what MAVProxy sends (its --streamrate default)
    # 5 s = 100 steps: every grouped message at 4 Hz -> 20; HEARTBEAT in no group: 1 Hz -> 5
    for kind in ("SYS_STATUS", "MISSION_CURRENT", "GLOBAL_POSITION_INT", "ATTITUDE", "WHEEL_DISTANCE",
                 "SYSTEM_TIME", "NAV_CONTROLLER_OUTPUT"):
        assert _count(bench, kind, 100) == 20, kind
    assert _count(bench, "HEARTBEAT", 100) == 5


def test_unknown_stream_or_start_stop_changes_nothing(bench: Bench) -> None:
    before = _count(bench, "ATTITUDE", 100)
    _request(bench, 7, 1)  # no group 7
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 1, start_stop=2)
    assert _count(bench, "ATTITUDE", 100) == before == 25  # still 5 Hz


def test_group_rate_replaces_message_interval_and_a_later_interval_replaces_it_for_one(bench: Bench) -> None:
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6)
    bench.step(1)
    _request(bench, M.MAV_DATA_STREAM_POSITION, 2)  # the group's rate wins over the 1 Hz interval
    assert _count(bench, "LOCAL_POSITION_NED", 100) == 10
    command(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6)
    bench.step(1)
    command(bench, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    msg = bench.wait_for("MESSAGE_INTERVAL", max_steps=3)
    assert msg.interval_us == 500_000  # 2 Hz, as the group set it
    assert _count(bench, "GLOBAL_POSITION_INT", 100) == 5  # 1 Hz: the interval set after the group
    assert acks(bench, M.MAV_CMD_SET_MESSAGE_INTERVAL) == [M.MAV_RESULT_ACCEPTED] * 2


def test_every_group_of_ardupilot_with_a_data_stream_id_is_known() -> None:
    ids = {M.MAV_DATA_STREAM_RAW_SENSORS, M.MAV_DATA_STREAM_EXTENDED_STATUS, M.MAV_DATA_STREAM_RC_CHANNELS,
           M.MAV_DATA_STREAM_RAW_CONTROLLER, M.MAV_DATA_STREAM_POSITION, M.MAV_DATA_STREAM_EXTRA1,
           M.MAV_DATA_STREAM_EXTRA2, M.MAV_DATA_STREAM_EXTRA3}
    assert set(STREAM_GROUPS) == ids
    grouped = [m for _, members in STREAM_GROUPS.values() for m in members]
    assert len(grouped) == len(set(grouped))  # a message is in one group at most
    assert M.MAVLINK_MSG_ID_HEARTBEAT not in grouped
