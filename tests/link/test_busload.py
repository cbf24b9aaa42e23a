"""CAN bus load: worst-case frame lengths (golden values by hand) and the report's section."""

from __future__ import annotations

import can
import pytest

from link.busload import BusTraffic, bus_load_section, frame_bits_worst_case
from link.drives_config import DrivesConfig


@pytest.mark.parametrize(("n", "extended", "remote", "bits"), [
    # 11-bit id: 34 + 8n stuffable + 13 fixed + floor((34 + 8n - 1) / 4) stuff bits
    (8, False, False, 135),   # 98 + 13 + 24
    (1, False, False, 65),    # 42 + 13 + 10
    (0, False, False, 55),    # 34 + 13 + 8
    (8, False, True, 55),     # a remote frame carries no data whatever its DLC
    (4, False, False, 95),    # 66 + 13 + 16
    # 29-bit id: 54 + 8n stuffable
    (8, True, False, 160),    # 118 + 13 + 29
])
def test_worst_case_frame_bits(n: int, extended: bool, remote: bool, bits: int):
    assert frame_bits_worst_case(n, extended_id=extended, remote=remote) == bits


def test_the_reference_budget_six_8_byte_frames_per_ms_load_1_mbit_to_81_percent():
    # worst case 135 bits per 8-byte frame (docs/timing.md, section 6): 6 x 135 = 810 bits per 1 ms = 81 % of 1 Mbit/s
    traffic = BusTraffic()
    msg = can.Message(arbitration_id=0x0D, data=bytes(8), is_extended_id=False)
    for k in range(1001):  # cycles at 0, 1 ms, ..., 1 s: 1000 periods
        for _ in range(3):
            traffic.sent(msg, k * 0.001)
            traffic.received(msg, k * 0.001)
    section = bus_load_section({"frames_tx": traffic.frames_tx, "frames_rx": traffic.frames_rx,
                                **traffic.counters()}, DrivesConfig())
    assert section is not None
    # 1001 cycles of 810 bits over a 1 s span (the last cycle's frames are counted too)
    assert section["total_fraction"] == pytest.approx(1001 * 810 / 1e6)
    assert section["tx_fraction"] == pytest.approx(section["rx_fraction"])
    assert section["warning"] is not None and "above 70 %" in section["warning"]


def test_below_the_threshold_there_is_no_warning_and_the_bitrate_scales_it():
    counters = {"frames_tx": 10, "frames_rx": 10, "wire_bits_tx": 100_000, "wire_bits_rx": 50_000,
                "traffic_span_s": 1.0, "data_bytes_tx": 0, "data_bytes_rx": 0}
    fast = bus_load_section(counters, DrivesConfig())
    slow = bus_load_section(counters, DrivesConfig(bitrate=250_000))
    assert fast is not None and slow is not None
    assert (fast["total_fraction"], fast["warning"]) == (pytest.approx(0.15), None)
    assert slow["total_fraction"] == pytest.approx(0.6) and slow["warning"] is None
    assert bus_load_section(counters, DrivesConfig(bitrate=250_000, bus_load_warn_fraction=0.5))["warning"]


def test_no_counters_or_no_span_give_no_figure():
    assert bus_load_section(None, DrivesConfig()) is None
    assert bus_load_section({"frames_tx": 1}, DrivesConfig()) is None  # a port that does not count bits
    empty = bus_load_section({**BusTraffic().counters(), "frames_tx": 0, "frames_rx": 0}, DrivesConfig())
    assert empty is not None and empty["total_fraction"] is None


@pytest.mark.parametrize("data_bytes", [0, 1, 8])
def test_received_classic_counts_what_as_many_received_calls_count(data_bytes: int):
    # The drive client's short path counts a drain's encoder frames at once: 5 frames of n bytes,
    # an earlier frame at 1.0 s, the drain at 2.0 s; every counter and the span as 5 calls give them.
    one_by_one, batched = BusTraffic(), BusTraffic()
    first = can.Message(arbitration_id=0x01, data=b"\x00" * 8, is_extended_id=False)
    for t in (one_by_one, batched):
        t.received(first, 1.0)
    frame = can.Message(arbitration_id=0x29, data=b"\x00" * data_bytes, is_extended_id=False)
    for _ in range(5):
        one_by_one.received(frame, 2.0)
    batched.received_classic(5, data_bytes, 2.0)
    assert vars(batched) == vars(one_by_one)
    assert batched.span_s == 1.0
