"""The non-blocking SDO client channel: frames golden by hand from CiA 301 7.2.4, answers, time-outs."""

from __future__ import annotations

import pytest

from link.cia402.sdo_channel import SdoChannel, SdoRequest, abort_frame, download_frame, upload_frame


def test_expedited_writes_of_one_two_and_four_bytes() -> None:
    # ccs 1 (0x20) | e (0x02) | s (0x01) | n = 4 - size in bits 2..3; index little-endian, sub-index, data.
    assert download_frame(SdoRequest(0x6060, 0, b"\x03")).hex() == "2f60600003000000"  # n = 3: 0x2F
    assert download_frame(SdoRequest(0x1017, 0, b"\x64\x00")).hex() == "2b17100064000000"  # n = 2: 0x2B
    assert download_frame(SdoRequest(0x1800, 1, bytes.fromhex("85010080"))).hex() == "2300180185010080"  # 0x23


def test_a_write_of_more_than_four_bytes_is_not_expedited() -> None:
    with pytest.raises(ValueError, match="1..4"):
        download_frame(SdoRequest(0x1008, 0, b"12345"))


def test_upload_and_abort_frames() -> None:
    assert upload_frame(SdoRequest(0x1000, 0)).hex() == "4000100000000000"  # ccs 2
    # ccs 4 (0x80), then the abort code little-endian: 0x05040000 (time-out) -> 00 00 04 05.
    assert abort_frame(0x6060, 0, 0x05040000).hex() == "8060600000000405"


def _channel() -> SdoChannel:
    return SdoChannel(timeout_s=0.3, retries=1)


def test_a_write_ends_with_the_download_response() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x6060, 0, b"\x03"), 0.0)
    frame, out = ch.on_response(bytes.fromhex("6060600000000000"), 0.01)  # scs 3 (0x60)
    assert frame is None and out is not None and out.ok and not ch.busy


def test_an_expedited_read_gives_the_value_of_the_size_it_names() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x1000, 0), 0.0)
    # 0x43: scs 2, e, s, n = 0: four bytes 92 01 02 00 = 0x00020192.
    _, out = ch.on_response(bytes.fromhex("4300100092010200"), 0.01)
    assert out is not None and out.value == bytes.fromhex("92010200")
    ch.start(SdoRequest(0x6041, 0), 0.0)
    _, out = ch.on_response(bytes.fromhex("4b41600037020000"), 0.01)  # 0x4B: n = 2
    assert out is not None and out.value == bytes.fromhex("3702")


def test_a_segmented_read_asks_each_segment_with_the_toggle_bit() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x1008, 0), 0.0)
    # Initiate answer 0x41 (scs 2, s): 10 bytes follow. The channel asks the first segment: ccs 3, t = 0: 0x60.
    frame, out = ch.on_response(bytes.fromhex("410810000a000000"), 0.0)
    assert frame is not None and frame.hex() == "6000000000000000" and out is None
    # Segment 1: t = 0, n = 0 (7 bytes), c = 0 -> 0x00; then the next request has t = 1: 0x70.
    frame, out = ch.on_response(b"\x00" + b"ABCDEFG", 0.0)
    assert frame is not None and frame[0] == 0x70 and out is None
    # Segment 2: t = 1 (0x10), 3 bytes -> n = 4 (bits 1..3: 0x08), c = 1: 0x19.
    frame, out = ch.on_response(b"\x19" + b"HIJ\x00\x00\x00\x00", 0.0)
    assert frame is None and out is not None and out.ok and out.value == b"ABCDEFGHIJ"


def test_a_segment_with_the_wrong_toggle_aborts() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x1008, 0), 0.0)
    ch.on_response(bytes.fromhex("410810000a000000"), 0.0)
    frame, out = ch.on_response(b"\x10" + b"ABCDEFG", 0.0)  # t = 1 where 0 was due
    assert frame is not None and frame.hex() == "8008100000000305"  # abort 0x05030000, toggle not alternated
    assert out is not None and not out.ok


def test_an_abort_from_the_server_ends_the_transfer_with_its_code() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x6060, 0, b"\x07"), 0.0)
    _, out = ch.on_response(bytes.fromhex("8060600030000906"), 0.0)
    assert out is not None and not out.ok and out.abort_code == 0x06090030


def test_answers_about_another_object_or_of_the_wrong_length_are_not_ours() -> None:
    ch = _channel()
    ch.start(SdoRequest(0x6060, 0, b"\x03"), 0.0)
    assert ch.on_response(bytes.fromhex("6017100000000000"), 0.0) == (None, None)  # 0x1017's answer
    assert ch.on_response(b"\x60\x60", 0.0) == (None, None)  # 2 bytes: not an SDO frame
    assert ch.busy


def test_a_late_answer_is_asked_again_then_the_transfer_fails_with_an_abort() -> None:
    ch = _channel()  # 0.3 s, one retry
    first = ch.start(SdoRequest(0x6060, 0, b"\x03"), 0.0)
    assert ch.check_timeout(0.29) == (None, None)
    again, out = ch.check_timeout(0.3)
    assert again == first and out is None
    frame, out = ch.check_timeout(0.6)
    assert frame is not None and frame.hex() == "8060600000000405" and out is not None and not out.ok
    assert (ch.started, ch.resent, ch.failed, ch.busy) == (1, 1, 1, False)


def test_nothing_in_flight_ignores_answers() -> None:
    assert _channel().on_response(bytes.fromhex("6060600000000000"), 0.0) == (None, None)
