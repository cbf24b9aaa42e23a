"""Bulk traffic (parameters, missions) never hides a station's heartbeats or commands.

A loopback pymavlink ground station and the real endpoint in simulated time
(``mavproxy_util.Bench``). Before: the endpoint handled up to
``max_rx_messages`` (64) messages of any kind per call in arrival order and
left the rest in the socket, where a flood of PARAM_SETs filled the buffer and
the kernel dropped the station's heartbeats with it (1,355 of 200,000
datagrams read, the GCS-lost failsafe).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from mavproxy_util import Bench, default_sections
from pymavlink.dialects.v20 import all as M

from link.mavlink import MODE_AUTO, ParameterTable, SectionStore, SetMode
from link.mavlink.inbox import BULK_MESSAGE_IDS, message_id


def _bench(**cfg: Any) -> Bench:
    store = SectionStore(default_sections())
    b = Bench(ParameterTable.from_sections(store.sections), apply=store.apply, cfg_changes=cfg)
    b.connect()
    return b


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = _bench()
    yield b
    b.close()


def _param_set(bench: Bench, i: int) -> bytes:
    # FS_OVERRUNS 3 or 4: a valid change each time
    return bench.gcs.pack(M.MAVLink_param_set_message(1, 1, b"FS_OVERRUNS", 3.0 + i % 2, M.MAV_PARAM_TYPE_REAL32))


def _set_mode_auto(bench: Bench) -> bytes:
    return bench.gcs.pack(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                                         M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_AUTO,
                                                         0, 0, 0, 0, 0))


def test_message_id_reads_the_header_of_mavlink_1_and_2_and_nothing_else(bench: Bench) -> None:
    v2 = _param_set(bench, 0)
    assert message_id(v2) == M.MAVLINK_MSG_ID_PARAM_SET and message_id(v2) in BULK_MESSAGE_IDS
    # v1: 0xFE, len, seq, sys, comp, msgid
    assert message_id(bytes((0xFE, 9, 0, 255, 190, 0))) == M.MAVLINK_MSG_ID_HEARTBEAT
    assert message_id(b"garbage!!!") is None and message_id(v2[:5]) is None


def test_a_command_behind_200_param_sets_is_handled_in_the_first_call_and_every_set_answered_later(
        bench: Bench) -> None:
    # (200: a loopback socket's default buffer holds about 250 such datagrams)
    for i in range(200):
        bench.gcs.send_raw(_param_set(bench, i))
    bench.gcs.send_raw(_set_mode_auto(bench))
    answers_before = len(bench.gcs.of_type("PARAM_VALUE"))
    # before: 64 messages a call in arrival order, the command in the fifth call
    assert [type(r) for r in bench.step(1)] == [SetMode]
    assert bench.endpoint.counters["rx_backlog"] == 200 - bench.cfg.max_rx_bulk  # 4 sets handled: 196 wait
    # 196 / 4 = 49 calls more handle the rest; each accepted set is answered with a PARAM_VALUE
    bench.step(70)
    assert bench.endpoint.counters["rx_backlog"] == 0
    assert len(bench.gcs.of_type("PARAM_VALUE")) - answers_before >= 200
    assert bench.endpoint.counters.get("rx_bulk_dropped", 0) == 0


def test_with_the_backlog_full_the_oldest_param_sets_give_way_to_a_heartbeat() -> None:
    b = _bench(rx_backlog=100)
    try:
        seen_before = b.endpoint.gcs_last_seen_s
        for i in range(150):
            b.gcs.send_raw(_param_set(b, i))
        b.gcs.send_raw(b.gcs.pack(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)))
        now_s = b.now_s
        b.step(1)
        # 151 datagrams read in one call (up to 2 x 100): 100 held, 50 sets dropped, one more for the heartbeat
        assert b.endpoint.counters["rx_bulk_dropped"] == 51
        assert b.endpoint.gcs_last_seen_s == now_s and seen_before != now_s
    finally:
        b.close()
