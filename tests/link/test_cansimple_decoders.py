"""CANSimple fixed-layout decoders (issue 31) agree with cantools, the reference, bit for bit.

``Codec.value_decoder`` is what the drive client's and the emulator's receive
paths use for the frames of every cycle; cantools' ``decode`` plus
``check_values`` is the reference: for any payload of the frame's length,
both give the same numbers (float bit patterns compared, so -0.0 and 0.0
differ) or both refuse it, with the same reason.
"""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from link_helpers import frame

from link.errors import DecodeError
from link.odrive import PROFILES, Cmd, EncodeError, get_codec
from link.odrive.messages import check_values


def _fixed_layout_cases() -> list[tuple[str, Cmd]]:
    out = []
    for p in PROFILES:
        codec = get_codec(p)
        out += [(p, c) for c in sorted(codec.commands) if codec._entry(0, c).values is not None]  # noqa: SLF001
    return out


CASES = _fixed_layout_cases()


def _bits(values: tuple[int | float, ...]) -> tuple[object, ...]:
    """Floats as their IEEE bit patterns (8 bytes), integers as they are."""
    return tuple(struct.pack("<d", v) if isinstance(v, float) else v for v in values)


def test_the_cycle_frames_have_fixed_layout_decoders():
    # The frames of every cycle: the setpoint (host->drive) and the encoder estimates (drive->host).
    for p in PROFILES:
        assert {(p, Cmd.SET_INPUT_VEL), (p, Cmd.GET_ENCODER_ESTIMATES)} <= set(CASES)


def test_a_bit_field_frame_has_no_fixed_layout_decoder():
    # The heartbeat's flags are bit fields: no struct layout, cantools decodes it.
    with pytest.raises(EncodeError):
        get_codec("odrive-0.6").value_decoder(1, Cmd.HEARTBEAT)


@pytest.mark.parametrize(("profile", "cmd"), CASES, ids=[f"{p}-{c}" for p, c in CASES])
@settings(max_examples=50, deadline=None)
@given(data=st.data(), node=st.integers(0, 63))
def test_value_decoder_equals_cantools_bit_for_bit_or_both_refuse(profile, cmd, data, node):
    codec = get_codec(profile)
    entry = codec._entry(node, cmd)  # noqa: SLF001 - the same spec the codec decodes with
    payload = data.draw(st.binary(min_size=entry.dlc, max_size=entry.dlc))
    raw = entry.message.decode(payload, decode_choices=False, scaling=True)
    reference = {snake: raw[dbc] for dbc, snake in entry.names}
    why = check_values(entry, reference)
    decode = codec.value_decoder(node, cmd)
    if why is not None:
        with pytest.raises(DecodeError) as refused:
            decode(payload)
        assert str(refused.value) == why
        return
    got = decode(payload)
    assert _bits(tuple(float(v) if isinstance(v, float) else v for v in got)) == _bits(
        tuple(reference[snake] for snake in entry.snakes))
    # and the codec's own decode of the whole frame says the same
    decoded = codec.decode(frame(codec.frame_id(node, cmd), payload))
    assert decoded is not None and _bits(tuple(decoded.values.values())) == _bits(got)


@pytest.mark.parametrize("profile", PROFILES)
def test_value_decoder_refuses_a_nan_encoder_estimate_as_decode_does(profile):
    codec = get_codec(profile)
    payload = struct.pack("<ff", float("nan"), 1.0)
    with pytest.raises(DecodeError) as fast:
        codec.value_decoder(3, Cmd.GET_ENCODER_ESTIMATES)(payload)
    with pytest.raises(DecodeError) as reference:
        codec.decode(frame(codec.frame_id(3, Cmd.GET_ENCODER_ESTIMATES), payload))
    assert str(fast.value) == str(reference.value) and "not finite" in str(fast.value)
