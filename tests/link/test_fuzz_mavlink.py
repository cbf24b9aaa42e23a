"""The MAVLink endpoint fed random, malformed and hostile input; signing refusals under fuzzing.

- Random bytes, valid packets of the handled messages with random field
  values, truncated, bit-flipped and joined packets: ``service`` never
  raises and no handler fails inside it (``handler_errors``,
  ``internal_errors`` stay 0).
- PARAM_SET with NaN, infinities, out-of-range values, non-integers for
  integer, boolean and choice parameters, or a bad ``param_type``: refused,
  counted, the old value kept, and the PARAM_VALUE sent back shows it.
- With signing on: unsigned, wrongly signed and replayed arming, mode,
  parameter and mission messages change nothing, and each is counted.
"""

from __future__ import annotations

import math
import struct
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from memory_transport import MemoryTransport
from pymavlink.dialects.v20 import all as M

from firmware_model.controller_config import ControllerConfig
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.robot_config import RobotConfig
from hil_sim.bench.fuzz_mavlink import loop_changing_messages
from link.mavlink import MavlinkConfig, MavlinkEndpoint, ParameterTable, SectionStore, VehicleStatus
from link.mavlink.signing import signing_timestamp

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
WALL0 = 1.7e9


class Vehicle:
    """An endpoint on a memory transport, serviced in simulated time, with the loop's real validator."""

    def __init__(self, *, key_path: str | None = None) -> None:
        sections = {"controller": ControllerConfig(), "robot": RobotConfig(), "failsafe": FailsafeConfig()}
        self.store = SectionStore(sections)
        self.transport = MemoryTransport()
        self.now_s = 0.0
        cfg = MavlinkConfig(signing_key_path=key_path)
        self.endpoint = MavlinkEndpoint(cfg, ParameterTable.from_sections(sections), apply_params=self.store.apply,
                                        transport=self.transport, wall_clock=lambda: WALL0 + self.now_s)
        self.requests: list[Any] = []

    def feed(self, *datagrams: bytes, steps: int = 2) -> None:
        self.transport.inbox.extend(datagrams)
        for _ in range(steps):
            self.requests.extend(self.endpoint.service(self.now_s, VehicleStatus()))
            self.now_s += 0.05

    def sent(self, kind: str, key: bytes | None = None) -> list[Any]:
        parser = M.MAVLink(None, 255, 190)
        parser.robust_parsing = True
        if key is not None:
            parser.signing.secret_key = key
        out = []
        for buf in self.transport.outbox:
            for msg in parser.parse_buffer(buf) or []:
                if msg.get_type() == kind:
                    out.append(msg)
        return out

    @property
    def internal_errors(self) -> int:
        c = self.endpoint.counters
        return c.get("handler_errors", 0) + c.get("internal_errors", 0)


def gcs(key: bytes | None = None, timestamp: int | None = None) -> Any:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 0
        mav.signing.timestamp = timestamp if timestamp is not None else signing_timestamp(WALL0)
    return mav


def pack(mav: Any, msg: Any) -> bytes:
    buf: bytes = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


# ---------------------------------------------------------------- random messages

HANDLED = [M.mavlink_map[i] for i in (0, 20, 21, 23, 76, 75, 11, 41, 44, 39, 73, 43, 51, 45, 47, 84, 110, 111, 256)]
ANY_FLOAT = st.one_of(st.floats(width=32), st.sampled_from((math.nan, math.inf, -math.inf, 3.4e38)))


def _field(ftype: str, length: int) -> st.SearchStrategy[Any]:
    if ftype == "char":
        return st.binary(max_size=max(1, length)).map(lambda b: b.rstrip(b"\0"))
    if ftype in ("float", "double"):
        base: st.SearchStrategy[Any] = ANY_FLOAT
    else:
        bits = int("".join(ch for ch in ftype if ch.isdigit()) or 8)
        signed = not ftype.startswith("u")
        base = st.integers(-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else st.integers(0, (1 << bits) - 1)
    return st.lists(base, min_size=length, max_size=length) if length else base


@st.composite
def random_messages(draw: st.DrawFn) -> Any:
    cls = draw(st.sampled_from(HANDLED))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        if name == "target_system":
            args.append(draw(st.sampled_from((1, 1, 0, 2))))
        elif name == "target_component":
            args.append(draw(st.sampled_from((1, 0, 5))))
        else:
            args.append(draw(_field(ftype.replace("_mavlink_version", ""), lengths.get(name, 0))))
    return cls(*args)


@st.composite
def hostile_datagrams(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(("bytes", "valid", "cut", "flip", "joined")))
    if kind == "bytes":
        return draw(st.binary(min_size=1, max_size=300))
    try:
        data = pack(gcs(), draw(random_messages()))
    except Exception:  # noqa: BLE001 - pymavlink refuses some random values (struct range): not our input
        return draw(st.binary(min_size=1, max_size=64))
    if kind == "cut":
        return data[:draw(st.integers(1, max(1, len(data) - 1)))]
    if kind == "flip":
        i = draw(st.integers(0, 8 * len(data) - 1))
        b = bytearray(data)
        b[i // 8] ^= 1 << (i % 8)
        return bytes(b)
    if kind == "joined":
        return data + data
    return data


@settings(max_examples=150, deadline=None)
@given(datagrams=st.lists(hostile_datagrams(), min_size=1, max_size=40))
def test_hostile_datagrams_never_raise_nor_fail_a_handler(datagrams: list[bytes]) -> None:
    v = Vehicle()
    v.feed(*datagrams, steps=3)  # an exception out of service() fails the test here
    assert v.internal_errors == 0
    assert v.endpoint.counters["rx_bytes"] == sum(len(d) for d in datagrams)  # every byte was looked at


# ---------------------------------------------------------------- parameters


def _invalid_wire(spec: Any) -> st.SearchStrategy[float]:
    """Values the parameter must refuse: never finite-in-range-of-the-right-kind."""
    options: list[st.SearchStrategy[float]] = [st.sampled_from((math.nan, math.inf, -math.inf))]
    if math.isfinite(spec.maximum):
        options.append(st.floats(spec.maximum * 1.01 + 1.0, 1e30))
    if math.isfinite(spec.minimum):
        options.append(st.floats(-1e30, spec.minimum - 1.0 - abs(spec.minimum) * 0.01))
    if spec.kind in ("int", "bool", "choice"):
        options.append(st.integers(0, 5).map(lambda i: i + 0.5))
    if spec.kind == "bool":
        options.append(st.sampled_from((2.0, -1.0, 7.0)))
    if spec.kind == "choice":
        options.append(st.sampled_from((float(len(spec.choices)), -2.0)))
    none_value = spec.none_value
    return st.one_of(options).filter(lambda w: none_value is None or w != none_value)


_SETTABLE = [s for s in ParameterTable.from_sections(
    {"controller": ControllerConfig(), "robot": RobotConfig(), "failsafe": FailsafeConfig()}).specs]


@st.composite
def invalid_param_sets(draw: st.DrawFn) -> tuple[Any, float, int]:
    spec = draw(st.sampled_from(_SETTABLE))
    if spec.read_only or draw(st.integers(0, 4)) == 0:
        # read-only, or a valid-looking value with a param_type outside MAV_PARAM_TYPE 1..10
        wire = draw(st.floats(0.0, 1.0))
        return spec, wire, (draw(st.sampled_from((0, 11, 200))) if not spec.read_only else M.MAV_PARAM_TYPE_REAL32)
    return spec, draw(_invalid_wire(spec)), draw(st.sampled_from((M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32)))


@settings(max_examples=200, deadline=None)
@given(case=invalid_param_sets())
def test_param_set_out_of_range_nan_or_wrong_type_is_refused_counted_and_old_value_kept(
        case: tuple[Any, float, int]) -> None:
    spec, wire, ptype = case
    v = Vehicle()
    table = v.endpoint.params
    index = table.index_of(spec.name)
    assert index is not None
    before = table.wire_value(index)
    sections_before = v.store.sections
    v.feed(pack(gcs(), M.MAVLink_param_set_message(1, 1, spec.name.encode(), wire, ptype)))
    assert table.wire_value(index) == before
    assert v.store.sections == sections_before  # nothing reached the loop's configuration
    assert v.endpoint.counters.get("param_sets_refused", 0) == 1
    echoed = [m for m in v.sent("PARAM_VALUE") if m.param_id == spec.name]
    kept_f32 = struct.unpack("<f", struct.pack("<f", before))[0]  # PARAM_VALUE carries a float32
    assert echoed and echoed[-1].param_value == kept_f32  # the ground station is told the value kept


# ---------------------------------------------------------------- signing


LOOP_MESSAGES = loop_changing_messages()


@settings(max_examples=120, deadline=None)
@given(indices=st.lists(st.integers(0, len(LOOP_MESSAGES) - 1), min_size=1, max_size=6),
       how=st.sampled_from(("unsigned", "wrong key", "replayed")))
def test_unsigned_wrongly_signed_or_replayed_commands_change_nothing_and_are_counted(
        indices: list[int], how: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        key_path = Path(tmp) / "key.hex"
        key_path.write_text(KEY.hex())
        v = Vehicle(key_path=str(key_path))
    params_before = [v.endpoint.params.wire_value(i) for i in range(len(v.endpoint.params))]
    sections_before = v.store.sections
    packets: list[bytes] = []
    if how == "replayed":
        good = gcs(KEY)
        originals = [pack(good, LOOP_MESSAGES[i]) for i in indices]
        # Accepted once, by design. Three rounds: a command may wait a round behind the parameter sets
        # (at most max_rx_bulk a round, arrival order kept on a signed link), and its IN_PROGRESS
        # is due the round after it is taken; all of it is answered before the replay.
        v.feed(*originals, steps=3)
        v.requests.clear()
        params_before = [v.endpoint.params.wire_value(i) for i in range(len(v.endpoint.params))]
        sections_before = v.store.sections
        waypoints_before = v.endpoint.waypoints
        rejected_before = v.endpoint.counters["signing_rejected"]
        packets = originals
    else:
        sender = gcs() if how == "unsigned" else gcs(OTHER_KEY)
        packets = [pack(sender, LOOP_MESSAGES[i]) for i in indices]
        waypoints_before = v.endpoint.waypoints
        rejected_before = v.endpoint.counters["signing_rejected"]
    v.transport.outbox.clear()
    v.feed(*packets)
    assert v.requests == []
    assert [v.endpoint.params.wire_value(i) for i in range(len(v.endpoint.params))] == params_before
    assert v.store.sections == sections_before
    assert v.endpoint.waypoints == waypoints_before
    assert not v.sent("MISSION_REQUEST_INT", KEY) and not v.sent("MISSION_REQUEST", KEY)
    assert not v.sent("COMMAND_ACK", KEY)  # a refused packet gets no answer at all
    assert v.endpoint.counters["signing_rejected"] - rejected_before == len(packets)
    assert v.internal_errors == 0
