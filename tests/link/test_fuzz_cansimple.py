"""CANSimple decoder fuzzed with malformed, truncated, oversized and random frames (both profiles).

Only :class:`link.errors.DecodeError` may come out of ``Codec.decode``; a
frame it accepts never carries a non-finite float; a frame on an id that is
not a CANSimple message of the profile is ``None``, never an error.
"""

from __future__ import annotations

import math
import struct

import can
from hypothesis import given, settings
from hypothesis import strategies as st

from link.errors import DecodeError
from link.odrive import CMD_IDS, PROFILES, Cmd, get_codec

profiles = st.sampled_from(PROFILES)
cmd_ids = st.sampled_from(sorted(set(CMD_IDS.values())))
nodes = st.integers(0, 63)


@st.composite
def hostile_frames(draw: st.DrawFn) -> can.Message:
    """Any standard/extended frame: data of any classic length, RTR with any DLC, FD, error frames."""
    kind = draw(st.sampled_from(("data", "rtr", "fd", "error", "ext")))
    known = draw(st.booleans())
    arb = (draw(nodes) << 5 | draw(cmd_ids)) if known else draw(st.integers(0, 0x7FF))
    if kind == "rtr":
        return can.Message(arbitration_id=arb, is_extended_id=False, is_remote_frame=True,
                           dlc=draw(st.integers(0, 8)))
    if kind == "fd":
        return can.Message(arbitration_id=arb, is_extended_id=False, is_fd=True,
                           data=draw(st.binary(min_size=0, max_size=64)))
    if kind == "error":
        return can.Message(arbitration_id=arb, is_extended_id=False, is_error_frame=True)
    if kind == "ext":
        return can.Message(arbitration_id=draw(st.integers(0, 2**29 - 1)), is_extended_id=True,
                           data=draw(st.binary(max_size=8)))
    return can.Message(arbitration_id=arb, is_extended_id=False, data=draw(st.binary(max_size=8)))


def _decode(profile: str, msg: can.Message) -> object:
    try:
        return get_codec(profile).decode(msg)
    except DecodeError:
        return DecodeError


@settings(max_examples=400, deadline=None)
@given(profile=profiles, msg=hostile_frames())
def test_decode_of_any_frame_returns_or_raises_decode_error_only(profile: str, msg: can.Message) -> None:
    out = _decode(profile, msg)  # anything but DecodeError propagates and fails the test
    if out is not None and out is not DecodeError:
        assert all(math.isfinite(v) for v in out.values.values())  # type: ignore[attr-defined]


@settings(max_examples=200, deadline=None)
@given(profile=profiles, node=nodes, length=st.integers(0, 8), data=st.binary(min_size=8, max_size=8))
def test_frame_of_the_wrong_length_on_a_drive_message_is_rejected(profile: str, node: int, length: int,
                                                                   data: bytes) -> None:
    # A drive->host message is taken at its DLC only; a host->drive command at any length (a drive
    # reads what it needs: test_cansimple_props.py), so none of those is here.
    codec = get_codec(profile)
    for cmd in sorted(codec.commands):
        want = codec.dlc(cmd)
        if codec.is_host_to_drive(cmd) or length == want or (
                length == 0 and cmd not in (Cmd.HEARTBEAT, Cmd.TX_SDO)):
            continue  # a command, the right length, or an empty frame on a requestable id (a request)
        if cmd is Cmd.TX_SDO and 4 <= length < want:
            continue  # TxSdo may leave out the unused tail of the value field
        msg = can.Message(arbitration_id=codec.frame_id(node, cmd), is_extended_id=False, data=data[:length])
        assert _decode(profile, msg) is DecodeError, (cmd, length)


@settings(max_examples=200, deadline=None)
@given(profile=profiles, node=nodes, data=st.binary(min_size=9, max_size=64))
def test_oversized_can_fd_frame_on_a_known_id_is_rejected(profile: str, node: int, data: bytes) -> None:
    codec = get_codec(profile)
    msg = can.Message(arbitration_id=codec.frame_id(node, Cmd.SET_INPUT_VEL), is_extended_id=False,
                      is_fd=True, data=data)
    assert _decode(profile, msg) is DecodeError


NON_FINITE = st.sampled_from((math.nan, math.inf, -math.inf))


@settings(max_examples=100, deadline=None)
@given(profile=profiles, node=nodes, bad=NON_FINITE, good=st.floats(-1e3, 1e3), first=st.booleans())
def test_non_finite_float_in_any_float_message_is_rejected(profile: str, node: int, bad: float, good: float,
                                                             first: bool) -> None:
    codec = get_codec(profile)
    pair = (bad, good) if first else (good, bad)
    for cmd in (Cmd.SET_INPUT_VEL, Cmd.GET_ENCODER_ESTIMATES, Cmd.SET_LIMITS, Cmd.GET_BUS_VOLTAGE_CURRENT):
        msg = can.Message(arbitration_id=codec.frame_id(node, cmd), is_extended_id=False,
                          data=struct.pack("<ff", *pair))
        assert _decode(profile, msg) is DecodeError, cmd


@settings(max_examples=300, deadline=None)
@given(profile=profiles, arb=st.integers(0, 0x7FF), data=st.binary(max_size=8))
def test_unknown_id_decodes_to_none_and_known_id_never_to_none(profile: str, arb: int, data: bytes) -> None:
    codec = get_codec(profile)
    out = _decode(profile, can.Message(arbitration_id=arb, is_extended_id=False, data=data))
    known = (arb & 0x1F) in {CMD_IDS[c] for c in codec.commands}
    # Every node id 0..63 has every message of the profile in the DBC, so only the command decides.
    assert (out is None) == (not known)
