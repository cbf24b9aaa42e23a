"""MAVLink 2 signing: key files, refusing unsigned/forged/replayed input, stock pymavlink interop."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavproxy_util import Bench, default_sections
from pymavlink.dialects.v20 import all as M

from link.mavlink import ArmDisarm, MavlinkConfig, MavlinkEndpoint, ParameterTable, SigningKeyError
from link.mavlink.signing import key_from_passphrase, load_signing_key, signing_timestamp

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


# --- key file ------------------------------------------------------------------


def test_key_file_raw_32_bytes(tmp_path: Path) -> None:
    path = tmp_path / "key.bin"
    path.write_bytes(KEY)
    assert load_signing_key(path) == KEY


def test_key_file_hex_text_with_newline(tmp_path: Path) -> None:
    path = tmp_path / "key.hex"
    path.write_text(KEY.hex() + "\n")
    assert load_signing_key(path) == KEY


@pytest.mark.parametrize("content", [b"", b"abc", bytes(31), b"zz" * 32, bytes(32), b"00" * 32])
def test_key_file_bad_or_zero_refused(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    with pytest.raises(SigningKeyError):
        load_signing_key(path)


def test_key_file_missing_refused_at_construction(tmp_path: Path) -> None:
    cfg = MavlinkConfig(url="udpout:127.0.0.1:9", signing_key_path=str(tmp_path / "nope"))
    with pytest.raises(SigningKeyError):
        MavlinkEndpoint(cfg, ParameterTable.from_sections(default_sections()))


def test_passphrase_key_is_mavproxys_sha256() -> None:
    assert key_from_passphrase("testkey") == hashlib.sha256(b"testkey").digest()


# --- over the link --------------------------------------------------------------


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    path = tmp_path / "key.hex"
    path.write_text(KEY.hex())
    b = Bench(ParameterTable.from_sections(default_sections()), cfg_changes={"signing_key_path": str(path)})
    b.connect()
    yield b
    b.close()


def _stamp(bench: Bench) -> int:
    # the bench's wall clock is 1.7e9 s + loop time
    return signing_timestamp(1.7e9 + bench.now_s)


def arm(bench: Bench) -> bytes:
    return bench.gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                          1, 0, 0, 0, 0, 0, 0))


def test_outgoing_packets_are_signed_with_the_key(bench: Bench) -> None:
    checker = M.MAVLink(None, 255, 190)
    checker.signing.secret_key = KEY
    checker.robust_parsing = True
    bench.gcs.received.clear()
    bench.step(25)
    assert bench.gcs.received
    for msg in bench.gcs.received:
        buf = bytearray(msg.get_msgbuf())
        assert buf[2] & M.MAVLINK_IFLAG_SIGNED
        assert checker.check_signature(buf, msg.get_srcSystem(), msg.get_srcComponent())


def test_unsigned_param_request_refused_and_counted(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_param_request_list_message(1, 1))
    bench.step(5)
    assert not bench.gcs.of_type("PARAM_VALUE")
    assert bench.endpoint.counters["signing_rejected"] == 1


@pytest.mark.parametrize("message", [
    M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
    M.MAVLink_param_set_message(1, 1, b"CTL_EPS", 0.01, M.MAV_PARAM_TYPE_REAL32),
    M.MAVLink_mission_count_message(1, 1, 3, 0),
])
def test_wrong_key_commands_params_missions_refused(bench: Bench, message: object) -> None:
    bench.gcs.use_key(OTHER_KEY, timestamp=_stamp(bench))
    before = bench.endpoint.params.wire_value(bench.endpoint.params.index_of("CTL_EPS"))
    bench.gcs.send(message)
    bench.step(5)
    assert bench.requests == []
    assert not bench.gcs.of_type("PARAM_VALUE") and not bench.gcs.of_type("MISSION_REQUEST_INT")
    assert bench.endpoint.params.wire_value(bench.endpoint.params.index_of("CTL_EPS")) == before
    counters = bench.endpoint.counters
    assert counters["signed_bad"] == 1 and counters["signing_rejected"] == 1


def test_right_key_from_stock_pymavlink_accepted(bench: Bench) -> None:
    bench.gcs.use_key(KEY, timestamp=_stamp(bench))
    bench.gcs.send(M.MAVLink_param_request_list_message(1, 1))
    arm(bench)
    bench.step(10)
    assert len({v.param_index for v in bench.gcs.of_type("PARAM_VALUE")}) == len(bench.endpoint.params)
    assert [type(r) for r in bench.requests] == [ArmDisarm]
    assert bench.endpoint.counters["signed_good"] == 2


def test_replayed_signed_packet_refused(bench: Bench) -> None:
    bench.gcs.use_key(KEY, timestamp=_stamp(bench))
    packet = arm(bench)
    bench.step(2)
    bench.gcs.send_raw(packet)  # the same bytes again: timestamp not newer
    bench.step(2)
    assert len(bench.requests) == 1
    assert bench.endpoint.counters["signing_rejected"] == 1


def test_new_stream_over_a_minute_old_refused(bench: Bench) -> None:
    bench.gcs.use_key(KEY, timestamp=_stamp(bench) - 6_000_001 - 100_000)  # 61 s in the past
    arm(bench)
    bench.step(2)
    assert bench.requests == []


def test_forged_future_timestamp_does_not_lock_out_the_key_holder(bench: Bench) -> None:
    far_future = _stamp(bench) + 10**9
    forger = M.MAVLink(None, 255, 190)  # same stream (link 0, system 255, component 190)
    forger.signing.secret_key, forger.signing.sign_outgoing = OTHER_KEY, True
    forger.signing.timestamp = far_future
    bench.gcs.send_raw(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)
                       .pack(forger))
    bench.step(1)
    bench.gcs.use_key(KEY, timestamp=_stamp(bench))
    arm(bench)
    bench.step(2)
    assert [type(r) for r in bench.requests] == [ArmDisarm]


def test_unsigned_radio_status_allowed(bench: Bench) -> None:
    bench.gcs.send(M.MAVLink_radio_status_message(200, 190, 0, 0, 0, 0, 0))
    bench.step(1)
    assert bench.endpoint.counters["unsigned_accepted"] == 1


def test_setup_signing_never_changes_the_key(bench: Bench) -> None:
    bench.gcs.use_key(KEY, timestamp=_stamp(bench))
    bench.gcs.send(M.MAVLink_setup_signing_message(1, 1, list(OTHER_KEY), _stamp(bench)))
    bench.step(2)
    assert bench.endpoint.mav.signing.secret_key == KEY
    assert bench.endpoint.counters["setup_signing_ignored"] == 1


def test_outgoing_timestamp_keeps_up_with_the_clock(bench: Bench) -> None:
    bench.now_s += 600.0  # the bench's wall clock advances with loop time  # ten minutes pass between two calls
    bench.step(1)
    assert bench.endpoint.mav.signing.timestamp >= signing_timestamp(1.7e9 + 600.0)
