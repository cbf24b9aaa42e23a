"""The gyro's link: a flight-controller board's IMU messages parsed, checked, timed; the reader on real pymavlink."""

from __future__ import annotations

import math
import socket
import time
from typing import Any

import pytest
from pymavlink import mavutil  # type: ignore[import-untyped]
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.imu import REASONS, ImuConfig, ImuConverter, ImuReport, report_of
from link.imu.reader import MavlinkImuReader


def _decoded(msg: Any, system: int = 7) -> Any:
    """``msg`` packed by system ``system`` and parsed back (so it has a header, as received)."""
    mav = mavlink2.MAVLink(None, srcSystem=system, srcComponent=1)
    return mavlink2.MAVLink(None).parse_char(msg.pack(mav))


def _highres(t_us: int, zgyro: float) -> Any:
    return mavlink2.MAVLink_highres_imu_message(t_us, 0, 0, 0, 0, 0, zgyro, 0, 0, 0, 0, 0, 0, 0, 0)


def test_report_of_reads_highres_imu_in_rad_and_us_and_scaled_imu_in_mrad_and_ms() -> None:
    hi = report_of(_decoded(_highres(2_500_000, 0.125)))
    assert hi == ImuReport("HIGHRES_IMU", 7, 2.5, pytest.approx(0.125))
    # SCALED_IMU2: time_boot_ms 1500, zgyro 250 mrad/s -> 1.5 s, 0.25 rad/s.
    sc = report_of(_decoded(mavlink2.MAVLink_scaled_imu2_message(1500, 0, 0, 0, 0, 0, 250, 0, 0, 0, 0)))
    assert sc == ImuReport("SCALED_IMU2", 7, 1.5, 0.25)
    assert report_of(_decoded(mavlink2.MAVLink_heartbeat_message(10, 3, 0, 0, 0, 3))) is None


@pytest.mark.parametrize(("report", "reason"), [
    (ImuReport("SCALED_IMU", 7, 1.0, 0.1), "other_message"),
    (ImuReport("HIGHRES_IMU", 8, 1.0, 0.1), "other_system"),
    (ImuReport("HIGHRES_IMU", 7, 1.0, math.nan), "not_finite"),
    (ImuReport("HIGHRES_IMU", 7, math.inf, 0.1), "not_finite"),
    (ImuReport("HIGHRES_IMU", 7, 1.0, 40.0), "out_of_range"),   # beyond 35 rad/s
    (ImuReport("HIGHRES_IMU", 7, 0.5, 0.1), "not_newer"),       # after a sample stamped 0.5 s
])
def test_the_converter_refuses_and_counts_each_reason(report: ImuReport, reason: str) -> None:
    conv = ImuConverter(ImuConfig(source_system=7))
    assert conv.take(ImuReport("HIGHRES_IMU", 7, 0.5, 0.0), 10.0) is not None
    assert conv.take(report, 10.1) is None
    assert conv.counts.refused[reason] == 1 and sum(conv.counts.refused.values()) == 1
    assert set(conv.counts.refused) == set(REASONS)


def test_the_yaw_rate_is_zgyro_or_its_negative_upside_down_and_the_stamp_is_on_the_robot_clock() -> None:
    # Jitter correction: the first arrival - stamp is 10.0 - 0.5 = 9.5 s; less the 5 ms latency,
    # a sample stamped 0.6 s (arrived 10.102 s: 2 ms slower than the first) is robot time 10.095 s.
    up, down = ImuConverter(ImuConfig(latency_s=0.005)), ImuConverter(ImuConfig(latency_s=0.005, inverted=True))
    for conv in (up, down):
        conv.take(ImuReport("HIGHRES_IMU", 7, 0.5, 0.2), 10.0)
    a = up.take(ImuReport("HIGHRES_IMU", 7, 0.6, 0.2), 10.102)
    b = down.take(ImuReport("HIGHRES_IMU", 7, 0.6, 0.2), 10.102)
    assert a is not None and b is not None
    assert (a.yaw_rate_radps, b.yaw_rate_radps) == (0.2, -0.2)
    assert a.t_s == pytest.approx(10.095, abs=1e-9)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_reader_asks_a_real_board_link_for_the_stream_and_takes_its_samples() -> None:
    # A board stand-in on pymavlink (udpout to the reader's udpin port): heartbeats until the reader asks
    # for HIGHRES_IMU (COMMAND_LONG SET_MESSAGE_INTERVAL, id 105, 1e6 / 100 Hz us), then samples.
    port = _free_udp_port()
    reader = MavlinkImuReader(ImuConfig(url=f"udpin:127.0.0.1:{port}"))
    board = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        reader.start()
        asked = None
        deadline = time.monotonic() + 20.0
        while asked is None and time.monotonic() < deadline:
            board.mav.heartbeat_send(12, 3, 0, 0, 0)
            asked = board.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.2)
        assert asked is not None, "the reader never asked for the stream"
        assert (asked.command, asked.param1, asked.param2) == (511, 105, 10000)
        got = []
        for k in range(1, 200):
            board.mav.highres_imu_send(k * 10_000, 0, 0, 0, 0, 0, 0.01 * k, 0, 0, 0, 0, 0, 0, 0, 0)
            time.sleep(0.002)
            got += reader.drain(time.monotonic())
            if len(got) >= 50:
                break
        assert len(got) >= 50
        rates = [s.yaw_rate_radps for s in got]
        assert rates == sorted(rates) and all(b.t_s > a.t_s for a, b in zip(got, got[1:], strict=False))
        assert reader.report()["taken"] == len(got)
    finally:
        reader.close()
        board.close()
