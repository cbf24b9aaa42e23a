"""CANSimple codec: round-trip properties and malformed frames, for every message and profile."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from link_helpers import frame

from link.errors import DecodeError as LinkDecodeError
from link.odrive import PROFILES, Cmd, Codec, DecodeError, get_codec

assert DecodeError is LinkDecodeError  # re-exported name is the link error


def _message_cases() -> list[tuple[str, Cmd]]:
    return [(p, cmd) for p in PROFILES for cmd in sorted(get_codec(p).commands)]


MESSAGES = _message_cases()
MESSAGE_IDS = [f"{p}-{c}" for p, c in MESSAGES]

f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
node_ids = st.integers(0, 63)


def _legal_values(codec: Codec, cmd: Cmd) -> st.SearchStrategy[dict[str, float | int]]:
    """Strategy of legal field values of ``cmd``, read from the codec's DBC-derived rules."""
    entry = codec._entry(0, cmd)  # noqa: SLF001 - the test reads the same tables the codec uses
    fields: dict[str, st.SearchStrategy[float | int]] = {}
    for dbc_name, key in entry.names:
        sig = entry.message.get_signal_by_name(dbc_name)
        if key in entry.choices:
            fields[key] = st.sampled_from(sorted(entry.choices[key]))
        elif sig.is_float:
            lo, hi = entry.ranges.get(key, (-math.inf, math.inf))
            fields[key] = st.floats(width=32, min_value=_f32_bound(lo), max_value=_f32_bound(hi),
                                    allow_nan=False, allow_infinity=False)
        else:
            lo, hi = entry.ranges.get(key, (0, 2 ** sig.length - 1))
            fields[key] = st.integers(int(lo), int(hi))
    return st.fixed_dictionaries(fields)


def _f32_bound(x: float) -> float | None:
    """``x`` if float32 can hold it exactly (0 for the limits), else None (f32's own range)."""
    return x if math.isfinite(x) and struct.unpack("<f", struct.pack("<f", x))[0] == x else None


def _valid_frame(codec: Codec, cmd: Cmd, node: int = 1):
    values = {k: 0 for k in codec.fields(cmd)}
    if cmd == Cmd.HEARTBEAT:
        values["axis_state"] = 1
    return codec.encode(node, cmd, values)


# ---------------------------------------------------------------- round trips
@pytest.mark.parametrize(("profile", "cmd"), MESSAGES, ids=MESSAGE_IDS)
@settings(max_examples=60, deadline=None)
@given(data=st.data(), node=node_ids)
def test_encode_then_decode_returns_the_same_values(profile, cmd, data, node):
    codec = get_codec(profile)
    values = data.draw(_legal_values(codec, cmd))
    d = codec.decode(codec.encode(node, cmd, values))
    assert d is not None
    assert (d.node_id, d.cmd, d.is_request) == (node, cmd, False)
    assert dict(d.values) == values  # float32 inputs survive float32 exactly


@pytest.mark.parametrize("profile", PROFILES)
@settings(max_examples=200, deadline=None)
@given(node=node_ids, vel=f32, torque=f32)
def test_set_input_vel_struct_path_equals_cantools_and_round_trips(profile, node, vel, torque):
    codec = get_codec(profile)
    fast = codec.set_input_vel(node, vel, torque)
    slow = codec.encode(node, Cmd.SET_INPUT_VEL, {"input_vel": vel, "input_torque_ff": torque})
    assert (fast.arbitration_id, bytes(fast.data)) == (slow.arbitration_id, bytes(slow.data))
    assert dict(codec.decode(fast).values) == {"input_vel": vel, "input_torque_ff": torque}


@pytest.mark.parametrize("profile", PROFILES)
@settings(max_examples=200, deadline=None)
@given(node=node_ids, pos=f32, vel=f32)
def test_encoder_estimates_struct_path_equals_cantools(profile, node, pos, vel):
    codec = get_codec(profile)
    fast = codec.encoder_estimates(node, pos, vel)
    slow = codec.encode(node, Cmd.GET_ENCODER_ESTIMATES,
                        {"pos_estimate": pos, "vel_estimate": vel})
    assert (fast.arbitration_id, bytes(fast.data)) == (slow.arbitration_id, bytes(slow.data))


@pytest.mark.parametrize("profile", PROFILES)
@settings(max_examples=300, deadline=None)
@given(arb_id=st.integers(0, 0x7FF), payload=st.binary(max_size=8), rtr=st.booleans())
def test_decode_of_arbitrary_frame_returns_none_decoded_or_raises_decode_error(
        profile, arb_id, payload, rtr):
    codec = get_codec(profile)
    msg = frame(arb_id, payload, rtr=rtr, dlc=len(payload))
    try:
        d = codec.decode(msg)
    except DecodeError:
        return
    if d is None:
        assert (arb_id & 0x1F) not in {codec.frame_id(0, c) for c in codec.commands}
        return
    assert d.node_id == arb_id >> 5
    if not d.is_request:
        # decoding is idempotent through encode (reserved bits are not kept)
        again = codec.decode(codec.encode(d.node_id, d.cmd, dict(d.values)))
        assert again == d


# ------------------------------------------------------------ malformed frames
@pytest.mark.parametrize(("profile", "cmd"), MESSAGES, ids=MESSAGE_IDS)
def test_drive_message_of_another_length_raises_decode_error(profile, cmd):
    # A drive->host message is taken at its DLC only (TxSdo from 4 bytes: the value cut short).
    codec = get_codec(profile)
    if cmd in codec.host_commands:
        return  # test_host_command_of_any_length_decodes_with_the_bytes_left_out_as_zero
    good = _valid_frame(codec, cmd)
    dlc = codec.dlc(cmd)
    requestable = cmd not in (Cmd.HEARTBEAT, Cmd.TX_SDO)
    short_ok = range(4, dlc) if cmd is Cmd.TX_SDO else range(0)
    for n in range(9):
        if n == dlc or (n == 0 and requestable) or n in short_ok:
            continue  # the right length; an empty Get_ frame is a request; TxSdo may be cut short
        with pytest.raises(DecodeError, match="DLC"):
            codec.decode(frame(good.arbitration_id, bytes(good.data[:n]).ljust(n, b"\0")))


HOST_COMMANDS = [(p, c) for p, c in MESSAGES if c in get_codec(p).host_commands and c is not Cmd.ADDRESS]


@pytest.mark.parametrize(("profile", "cmd"), HOST_COMMANDS, ids=[f"{p}-{c}" for p, c in HOST_COMMANDS])
@settings(max_examples=30, deadline=None)
@given(data=st.data(), n=st.integers(0, 8))
def test_host_command_of_any_length_decodes_with_the_bytes_left_out_as_zero(profile, cmd, data, n):
    # A drive takes a command at any length 0..8 (ODrive's firmware reads the bytes each handler
    # needs, whatever the DLC): the first n bytes of a legal frame, the rest zero, decode like the
    # full frame with those bytes zeroed; bytes beyond the DLC are ignored. (Address: an empty
    # frame asks instead; test_cansimple.py.)
    codec = get_codec(profile)
    full = bytes(codec.encode(1, cmd, data.draw(_legal_values(codec, cmd))).data)
    dlc = codec.dlc(cmd)
    fid = codec.frame_id(1, cmd)
    zeroed = (full[:n] + bytes(dlc))[:dlc]
    try:
        want = codec.decode(frame(fid, zeroed))
    except DecodeError:
        return  # zeros where this command has no legal zero (none today)
    assert codec.decode(frame(fid, full[:n] + bytes(max(0, n - dlc)))) == want


FLOAT_MESSAGES = [(p, c) for p, c in MESSAGES if get_codec(p)._entry(0, c).floats]  # noqa: SLF001


@pytest.mark.parametrize(("profile", "cmd"), FLOAT_MESSAGES,
                         ids=[f"{p}-{c}" for p, c in FLOAT_MESSAGES])
def test_nan_and_inf_in_every_float_field_raise_decode_error(profile, cmd):
    codec = get_codec(profile)
    entry = codec._entry(1, cmd)  # noqa: SLF001
    # the float32 fields (a scaled integer field cannot hold a NaN pattern)
    floats = [(entry.message.get_signal_by_name(dbc).start, key)
              for dbc, key in entry.names if entry.message.get_signal_by_name(dbc).is_float]
    good = bytes(_valid_frame(codec, cmd).data)
    for start_bit, key in floats:
        for bad in (math.nan, math.inf, -math.inf):
            data = bytearray(good)
            data[start_bit // 8:start_bit // 8 + 4] = struct.pack("<f", bad)
            with pytest.raises(DecodeError, match=key):
                codec.decode(frame(entry.message.frame_id, bytes(data)))


@pytest.mark.parametrize(("profile", "cmd"), MESSAGES, ids=MESSAGE_IDS)
def test_rtr_is_a_request_only_where_the_drive_answers_one(profile, cmd):
    codec = get_codec(profile)
    fid = codec.frame_id(1, cmd)
    for dlc in (0, codec.dlc(cmd), 8):
        if (cmd in codec.host_commands and cmd is not Cmd.ADDRESS) or cmd in (Cmd.HEARTBEAT, Cmd.TX_SDO):
            with pytest.raises(DecodeError, match="remote frame"):
                codec.decode(frame(fid, rtr=True, dlc=dlc))
        else:
            d = codec.decode(frame(fid, rtr=True, dlc=dlc))
            assert d is not None and d.is_request and d.cmd == cmd


@pytest.mark.parametrize(("profile", "cmd"), MESSAGES, ids=MESSAGE_IDS)
def test_valid_frame_of_every_message_decodes(profile, cmd):
    codec = get_codec(profile)
    d = codec.decode(_valid_frame(codec, cmd, node=63))
    assert d is not None and d.cmd == cmd and d.node_id == 63 and not d.is_request
    assert set(d.values) == set(codec.fields(cmd))
