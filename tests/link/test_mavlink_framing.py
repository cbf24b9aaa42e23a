"""Framer: the bytes pymavlink's own ``pack`` gives, for every message the endpoint streams, signed or not."""

from __future__ import annotations

import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import all as M

from link.mavlink.framing import Framer

#: Every message class the endpoint packs with the Framer (streams and on-request answers).
CLASSES = [M.MAVLink_heartbeat_message, M.MAVLink_sys_status_message, M.MAVLink_system_time_message,
           M.MAVLink_mission_current_message, M.MAVLink_local_position_ned_message,
           M.MAVLink_global_position_int_message, M.MAVLink_attitude_message,
           M.MAVLink_nav_controller_output_message, M.MAVLink_position_target_local_ned_message,
           M.MAVLink_wheel_distance_message, M.MAVLink_home_position_message, M.MAVLink_current_mode_message,
           M.MAVLink_autopilot_version_message, M.MAVLink_available_modes_message,
           M.MAVLink_message_interval_message]
KEY = bytes(range(7, 39))

_INT = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
        "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
        "int64_t": (-(2**63), 2**63 - 1)}


def _field(ftype: str, length: int) -> st.SearchStrategy[Any]:
    if ftype == "char":
        return st.binary(max_size=length).map(lambda b: b.replace(b"\0", b"a"))
    if ftype == "float":
        base: st.SearchStrategy[Any] = st.floats(width=32, allow_nan=False) | st.just(0.0)
    elif ftype == "double":
        base = st.floats(allow_nan=False) | st.just(0.0)
    else:
        lo, hi = _INT[ftype.replace("_mavlink_version", "")]
        base = st.integers(lo, hi) | st.just(0)  # zeros too: trailing zeros are cut
    return st.lists(base, min_size=length, max_size=length) if length else base


@st.composite
def messages(draw: st.DrawFn) -> tuple[type, list[Any]]:
    cls = draw(st.sampled_from(CLASSES))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = [draw(_field(t, lengths[n])) for n, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)]
    return cls, args


@settings(max_examples=400, deadline=None)
@given(case=messages(), seq=st.integers(0, 255), signed=st.booleans(), timestamp=st.integers(0, 2**47))
def test_framer_bytes_equal_pymavlink_pack_and_parse_back(case: tuple[type, list[Any]], seq: int, signed: bool,
                                                          timestamp: int) -> None:
    cls, args = case
    ours, theirs = M.MAVLink(None, srcSystem=1, srcComponent=1), M.MAVLink(None, srcSystem=1, srcComponent=1)
    for mav in (ours, theirs):
        mav.seq = seq
        if signed:
            mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
            mav.signing.link_id, mav.signing.timestamp = 3, timestamp
    frame = Framer(ours).frame(cls, args)
    assert frame == cls(*args).pack(theirs)
    assert ours.signing.timestamp == theirs.signing.timestamp  # advanced alike when signed
    reader = M.MAVLink(None)
    if signed:
        reader.signing.secret_key = KEY
    msg = reader.parse_char(frame)
    assert msg is not None and msg.get_type() == cls.msgname


def test_framer_trailing_zero_payload_keeps_one_byte() -> None:
    # An all-zero MISSION_CURRENT payload: MAVLink 2 cuts every trailing zero but the first byte.
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = Framer(mav).frame(M.MAVLink_mission_current_message, (0, 0, 0, 0))
    assert frame[1] == 1 and frame == M.MAVLink_mission_current_message(0, 0, 0, 0).pack(mav)


def test_framer_value_out_of_its_field_raises_as_pymavlink_does() -> None:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    with pytest.raises(struct.error):
        Framer(mav).frame(M.MAVLink_heartbeat_message, (10, 3, 300, 4, 3, 3))  # base_mode is a uint8
