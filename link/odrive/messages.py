"""The project's CANSimple DBCs, compiled once per profile into one spec per frame id.

The DBCs (``link/dbc/odrive-0.6.dbc``, ``link/dbc/odrive-0.5.6.dbc``, rendered
by :mod:`link.dbcgen`) are the source of truth for layouts, DLCs, the lengths
a receiver takes (the ``MinDLC``/``MaxDLC`` attributes) and the legal values
of every enumeration. :func:`load_profile` reads one with cantools and
derives a :class:`FrameSpec` per frame id: direction, DLC, the signal names in
snake_case, which are real-valued, their legal sets and ranges, and a
``struct`` layout for every message whose signals are all byte-aligned (all
but the heartbeat's bit fields), so that :func:`decode_payload` decodes those
without cantools.

Fixed-layout decoders
    Each such layout also gets a decoder compiled once (:func:`value_decoder`,
    ``FrameSpec.values``): a payload of the frame's length to its values in
    DBC order, checked as :func:`check_values` checks them, with no
    dictionary, no name and no DBC lookup per frame. The drive client's and
    the emulator's receive paths decode the frames of every cycle with it
    (:meth:`link.odrive.codec.Codec.value_decoder`); the tests check it
    against cantools bit for bit.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Final, cast

import cantools
from cantools.database.can import Database as CanDatabase
from cantools.database.can import Message as DbcMessage

from link.errors import DecodeError, LinkError
from link.odrive.protocol import CMD_IDS, DEFAULT_PROFILE, PROFILES, Cmd, Decoded

#: Drive->host messages that do not answer an RTR request (the heartbeat is cyclic only;
#: TxSdo answers an RxSdo).
_NOT_REQUESTABLE: Final = frozenset({Cmd.HEARTBEAT, Cmd.TX_SDO})
#: Host->drive messages an RTR (or empty) frame asks for: Address, whose answer shares its id.
_HOST_REQUESTABLE: Final = frozenset({Cmd.ADDRESS})

#: The values of a request or a payload-less command.
EMPTY_VALUES: Final[Mapping[str, int | float]] = MappingProxyType({})

#: The largest finite float32: a range of at least +-this on a float32 signal holds every finite value.
FLOAT32_MAX: Final = 3.4028234663852886e38

ValueDecoder = Callable[[bytes | bytearray], tuple[int | float, ...]]
"""A fixed-layout payload to its checked values in DBC order (:func:`value_decoder`)."""


def dbc_path(profile: str = DEFAULT_PROFILE) -> Path:
    """Path of the project's DBC for ``profile`` (for cantools decode, plotting...)."""
    if profile not in PROFILES:
        raise LinkError(f"unknown CANSimple profile {profile!r} (known: {', '.join(PROFILES)})")
    return Path(__file__).resolve().parents[1] / "dbc" / f"{profile}.dbc"


def load_profile(profile: str) -> tuple[CanDatabase, dict[int, FrameSpec]]:
    """The compiled DBC of ``profile`` and its :class:`FrameSpec` by frame id."""
    db = cantools.database.load_file(str(dbc_path(profile)), strict=True)
    if not isinstance(db, CanDatabase):
        raise LinkError(f"{dbc_path(profile)} is not a CAN database")
    defaults = _dlc_defaults(db)
    return db, {msg.frame_id: frame_spec(msg, defaults) for msg in db.messages}


@dataclass(frozen=True, slots=True)
class FrameSpec:
    """Everything the codec needs about one frame id, derived from the DBC."""

    node_id: int
    cmd: Cmd
    dlc: int
    host_to_drive: bool
    requestable: bool
    message: DbcMessage
    names: tuple[tuple[str, str], ...]  # (dbc name, snake name)
    floats: frozenset[str]  # snake names of real-valued signals (float32, scaled integers)
    choices: Mapping[str, frozenset[int]]  # enumerations: legal set
    ranges: Mapping[str, tuple[float, float]]  # enforced [min, max]
    fast: struct.Struct | None = None  # whole-payload layout when every signal is byte-aligned
    snakes: tuple[str, ...] = ()  # the snake names alone, in DBC order
    # The checks of check_values for the keys that have any, in DBC order (decode's fast path):
    # (snake name, real-valued, legal set or None, [min, max] or None).
    checks: tuple[tuple[str, bool, frozenset[int] | None, tuple[float, float] | None], ...] = ()
    # The lengths a receiver takes (the DBC's MinDLC / MaxDLC; without them: the DLC alone).
    min_dlc: int = 0
    max_dlc: int = 8
    #: The fixed-layout decoder of a payload of exactly ``dlc`` bytes (:func:`value_decoder`);
    #: ``None`` without a layout.
    values: ValueDecoder | None = None


def _dlc_attribute(msg: DbcMessage, name: str, defaults: Mapping[str, int]) -> int:
    """The message's ``MinDLC``/``MaxDLC``: its own, the database's default, else its DLC."""
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    if name in attrs:
        return int(attrs[name].value)
    return defaults.get(name, msg.length)


def _dlc_defaults(db: CanDatabase) -> dict[str, int]:
    """The database's defaults of ``MinDLC`` and ``MaxDLC`` (none: the DLC alone is taken)."""
    defs = db.dbc.attribute_definitions if db.dbc is not None else {}
    out: dict[str, int] = {}
    for k in ("MinDLC", "MaxDLC"):
        default = defs[k].default_value if k in defs else None
        if default is not None:
            out[k] = int(float(default))
    return out


def frame_spec(msg: DbcMessage, defaults: Mapping[str, int] | None = None) -> FrameSpec:
    """The spec of one DBC message (its name ``AxisN_<Cmd>`` and id must follow the id rule);
    ``defaults``: the database's ``MinDLC``/``MaxDLC`` defaults."""
    defaults = {} if defaults is None else defaults
    prefix, _, name = msg.name.partition("_")
    node_id = int(prefix.removeprefix("Axis"))
    cmd = Cmd(name)
    if msg.frame_id != (node_id << 5 | CMD_IDS[cmd]):  # the DBC must follow the id rule
        raise LinkError(f"DBC message {msg.name} has id {msg.frame_id:#x}, expected "
                        f"{node_id << 5 | CMD_IDS[cmd]:#x}")
    host_to_drive = list(msg.senders) == ["Master"]
    names = tuple((s.name, s.name.lower()) for s in msg.signals)
    # Real-valued fields: float32, and scaled integers (Set_Input_Pos's feed-forwards in 0.001).
    floats = frozenset(s.name.lower() for s in msg.signals if s.is_float or s.scale != 1)
    choices, ranges = _legal_values(msg)
    snakes = tuple(snake for _, snake in names)
    checks = tuple((k, k in floats, choices.get(k), ranges.get(k)) for k in snakes
                   if k in floats or k in choices or k in ranges)
    requestable = cmd in _HOST_REQUESTABLE if host_to_drive else cmd not in _NOT_REQUESTABLE
    min_dlc, max_dlc = (_dlc_attribute(msg, "MinDLC", defaults), _dlc_attribute(msg, "MaxDLC", defaults))
    layout = _fast_layout(msg)
    f32 = frozenset(s.name.lower() for s in msg.signals if s.is_float and s.length == 32)
    return FrameSpec(node_id, cmd, msg.length, host_to_drive, requestable, msg, names, floats,
                     MappingProxyType(choices), MappingProxyType(ranges), layout, snakes, checks,
                     min_dlc, max_dlc, None if layout is None else value_decoder(cmd, layout, snakes, checks, f32))


def _legal_values(msg: DbcMessage) -> tuple[dict[str, frozenset[int]], dict[str, tuple[float, float]]]:
    """The legal set of each enumeration and the enforced [min, max] of each other bounded signal."""
    choices: dict[str, frozenset[int]] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for s in msg.signals:
        if s.choices:
            choices[s.name.lower()] = frozenset(int(k) for k in s.choices)
        elif s.minimum is not None and s.maximum is not None:
            ranges[s.name.lower()] = (float(s.minimum), float(s.maximum))
    return choices, ranges


_INT_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
              (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}
_FLOAT_CODES = {32: "f", 64: "d"}


def _fast_layout(msg: DbcMessage) -> struct.Struct | None:
    """A ``struct`` layout decoding the whole payload to the signals in DBC order.

    Only when every signal is little-endian, byte-aligned, 8/16/32/64 bits,
    unscaled (scale 1, offset 0) and the signals do not overlap; then
    ``unpack`` gives exactly what cantools' ``decode(scaling=True,
    decode_choices=False)`` gives (the same integers, the same IEEE floats),
    compiled once instead of per frame. Otherwise (bit fields such as the
    heartbeat's flag) ``None``: cantools decodes.
    """
    sigs = list(msg.signals)
    if not sigs:
        return None
    order = sorted(range(len(sigs)), key=lambda i: sigs[i].start)
    if order != list(range(len(sigs))):
        return None  # values must come out in DBC order
    fmt, pos = "<", 0
    for sig in sigs:
        if (sig.byte_order != "little_endian" or sig.start % 8 or sig.start < pos
                or sig.scale != 1 or sig.offset != 0 or sig.is_multiplexer or sig.multiplexer_ids):
            return None
        code = (_FLOAT_CODES.get(sig.length) if sig.is_float
                else _INT_CODES.get((sig.length, bool(sig.is_signed))))
        if code is None:
            return None
        fmt += "x" * ((sig.start - pos) // 8) + code
        pos = sig.start + sig.length
    if pos > 8 * msg.length:
        return None
    fmt += "x" * ((8 * msg.length - pos) // 8)
    layout = struct.Struct(fmt)
    return layout if layout.size == msg.length else None


def value_decoder(cmd: Cmd, layout: struct.Struct, snakes: tuple[str, ...],
                  checks: tuple[tuple[str, bool, frozenset[int] | None, tuple[float, float] | None], ...],
                  float32: frozenset[str] = frozenset()) -> ValueDecoder:
    """The decoder of one fixed layout: ``unpack``, then the checks of :func:`check_values`, compiled once.

    ``snakes`` are the layout's fields in DBC order, ``checks`` their checks
    (``FrameSpec.checks``), ``float32`` the fields that are float32. A range
    of at least +-:data:`FLOAT32_MAX` on a float32 field cannot fail once the
    value is finite (every finite float32 is inside), so only its finiteness
    is checked; when that is every check and every field is such a float
    (encoder estimates, setpoints), one ``all(map(isfinite, ...))``. A value
    that fails is reported as :func:`check_values` reports it (the first
    failing field in DBC order), and raised.

    Raises (the decoder)
    --------------------
    DecodeError
        A value the protocol does not allow.
    """
    unpack = layout.unpack
    index = {k: i for i, k in enumerate(snakes)}
    live = tuple((index[k], real, allowed,
                  None if rng is not None and k in float32 and rng[0] <= -FLOAT32_MAX and rng[1] >= FLOAT32_MAX
                  else rng) for k, real, allowed, rng in checks)

    def refuse(values: tuple[int | float, ...]) -> DecodeError:
        why = check_values_in_order(cmd, snakes, values, checks)
        return DecodeError(why or f"{cmd}: refused")

    if len(live) == len(snakes) and all(real and allowed is None and rng is None for _, real, allowed, rng in live):
        isfinite = math.isfinite
        if len(snakes) == 2:  # encoder estimates, setpoints: two floats, two calls (no map, no all)

            def decode_finite_pair(data: bytes | bytearray) -> tuple[int | float, ...]:
                values: tuple[int | float, ...] = unpack(data)
                if isfinite(values[0]) and isfinite(values[1]):
                    return values
                raise refuse(values)

            return decode_finite_pair

        def decode_finite(data: bytes | bytearray) -> tuple[int | float, ...]:
            values: tuple[int | float, ...] = unpack(data)
            if all(map(isfinite, values)):
                return values
            raise refuse(values)

        return decode_finite
    if not live:
        return unpack  # struct's unpack: a tuple of the layout's numbers

    def decode_checked(data: bytes | bytearray) -> tuple[int | float, ...]:
        values: tuple[int | float, ...] = unpack(data)
        for i, real, allowed, rng in live:
            v = values[i]
            if ((real and not math.isfinite(v)) or (allowed is not None and v not in allowed)
                    or (rng is not None and not rng[0] <= v <= rng[1])):
                raise refuse(values)
        return values

    return decode_checked


def check_values_in_order(cmd: Cmd, snakes: tuple[str, ...], values: tuple[int | float, ...],
                          checks: tuple[tuple[str, bool, frozenset[int] | None, tuple[float, float] | None], ...]
                          ) -> str | None:
    """Why the values of a layout (in DBC order) are illegal, or None: :func:`check_values`'s answer."""
    by_name = dict(zip(snakes, values, strict=True))
    for key, real, allowed, rng in checks:
        why = violation(cmd, key, by_name[key], real, allowed, rng)
        if why is not None:
            return why
    return None


def check_values(spec: FrameSpec, values: Mapping[str, int | float]) -> str | None:
    """Return why ``values`` are illegal for ``spec``, or None if they are fine."""
    for key, val in values.items():
        why = violation(spec.cmd, key, val, key in spec.floats, spec.choices.get(key), spec.ranges.get(key))
        if why is not None:
            return why
    return None


def violation(cmd: Cmd, key: str, val: int | float, real: bool, allowed: frozenset[int] | None,
              rng: tuple[float, float] | None) -> str | None:
    """Why one value is illegal (not finite, not a legal value, out of range), or None."""
    if real and not math.isfinite(val):
        return f"{cmd}.{key} is not finite ({val!r})"
    if allowed is not None and val not in allowed:
        return f"{cmd}.{key} = {val!r} is not a legal value"
    if rng is not None and not rng[0] <= val <= rng[1]:
        return f"{cmd}.{key} = {val!r} outside [{rng[0]:g}, {rng[1]:g}]"
    return None


def decode_payload(spec: FrameSpec, data: bytes) -> Decoded:
    """Decode a data frame of the right length: the layout, else cantools; then the value checks.

    Raises
    ------
    DecodeError
        A value the protocol does not allow (not finite, not a legal value, out of range).
    """
    if not spec.names:
        return Decoded(spec.node_id, spec.cmd, EMPTY_VALUES, False)
    decode = spec.values
    if decode is not None:  # the fixed layout: unpack and its checks, compiled once
        return Decoded(spec.node_id, spec.cmd, MappingProxyType(dict(zip(spec.snakes, decode(data), strict=True))),
                       False)
    raw = spec.message.decode(data, decode_choices=False, scaling=True)
    assert isinstance(raw, Mapping)  # not a container message (none in our DBCs)
    numbers = cast(Mapping[str, int | float], raw)  # decode_choices=False: numbers only
    values = {snake: numbers[dbc] for dbc, snake in spec.names}
    why = check_values(spec, values)
    if why is not None:
        raise DecodeError(why)
    return Decoded(spec.node_id, spec.cmd, MappingProxyType(values), False)
