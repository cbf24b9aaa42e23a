"""The MAVLink side of the fuzz runs: hostile datagrams into the endpoint, with signing off and on.

``mavlink_endpoint``
    :class:`link.mavlink.MavlinkEndpoint` over an in-memory transport:
    random bytes, valid packets of random messages with random field values
    (addressed to us most of the time), truncated, bit-flipped and joined
    packets, and PARAM_SET with NaN, infinities, out-of-range values, wrong
    types and wrong parameter types. Nothing may escape ``service``, no
    handler may fail internally, and every parameter set that is not
    finite, out of range or of the wrong kind is refused with the old value
    kept (judged here from the parameter's declared range, not by the code
    under test).
``mavlink_signing``
    The endpoint with signing on, fed arming, disarming, mode, mission start,
    parameter and mission messages that are unsigned, signed with another
    key, or replayed (signed with the right key, sent a second time). None
    may produce a request for the loop, change a parameter or the mission,
    or be answered; each must be counted as a signing refusal.
"""

from __future__ import annotations

import math
import random
import struct
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil_sim.bench.fuzz_result import SPECIAL_FLOATS, escaped, fail, finish, new_result

if TYPE_CHECKING:
    from hil_sim.campaign.hooks import MemoryTransport
    from link.mavlink import MavlinkEndpoint, ParameterTable, SectionStore, VehicleStatus

#: The message ids the endpoint handles (most random packets are of these).
HANDLED_IDS = (0, 20, 21, 23, 76, 75, 11, 41, 44, 39, 73, 43, 51, 45, 47, 84, 110, 111, 256)
#: The endpoint's counters a fuzz result reports.
ENDPOINT_COUNTERS = ("rx_bytes", "rx_packets", "rx_bad", "rx_unknown", "rx_not_for_us", "rx_ignored",
                     "param_sets_accepted", "param_sets_refused", "handler_errors", "internal_errors", "tx_packets")
#: The endpoint's wall clock in these runs: 1.7e9 s (2023) plus the simulated time.
WALL_EPOCH_S = 1.7e9


def _random_value(rng: random.Random, ftype: str) -> Any:
    if ftype in ("float", "double"):
        return rng.choice((*SPECIAL_FLOATS, rng.uniform(-1e6, 1e6), rng.uniform(-2, 2)))
    bits = {"int8_t": 8, "uint8_t": 8, "int16_t": 16, "uint16_t": 16, "int32_t": 32, "uint32_t": 32,
            "int64_t": 64, "uint64_t": 64}.get(ftype.replace("_mavlink_version", ""), 8)
    if ftype.startswith("u") or ftype == "uint8_t_mavlink_version":
        return rng.randrange(1 << bits)
    return rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1))


def random_mavlink_message(rng: random.Random, msg_cls: Any, *, target: int) -> Any:
    """A message of ``msg_cls`` with random field values; ``target_system`` = ``target`` when it has one."""
    lengths = dict(zip(msg_cls.ordered_fieldnames, msg_cls.array_lengths, strict=True))
    args: list[Any] = []
    for name, ftype in zip(msg_cls.fieldnames, msg_cls.fieldtypes, strict=True):
        n = lengths.get(name, 0)
        if name == "target_system":
            args.append(target)
        elif name == "target_component":
            args.append(rng.choice((0, 1, 1, 1, rng.randrange(256))))
        elif ftype == "char":
            args.append(rng.randbytes(n or 1).rstrip(b"\0"))
        elif n:
            args.append([_random_value(rng, ftype) for _ in range(n)])
        else:
            args.append(_random_value(rng, ftype))
    return msg_cls(*args)


def _must_refuse(spec: Any, wire: float, param_type: int) -> bool:
    """Independent judgement: a PARAM_SET that must be refused (not finite, out of range, wrong kind)."""
    if not 1 <= param_type <= 10 or spec.read_only or not math.isfinite(wire):
        return True
    if spec.none_value is not None and wire == spec.none_value:
        return False
    f32: float = struct.unpack("<f", struct.pack("<f", wire))[0]
    if spec.kind == "float":
        # 1e-6 relative slack: a value within float32 rounding of a limit may go either way.
        lo: float = spec.minimum
        hi: float = spec.maximum
        return f32 < lo - 1e-6 * abs(lo) or f32 > hi + 1e-6 * abs(hi)
    if abs(wire - round(wire)) > 1e-2:
        return True
    if spec.kind == "bool":
        return round(wire) not in (0, 1)
    if spec.kind == "choice":
        return not 0 <= round(wire) < len(spec.choices)
    return not spec.minimum <= round(wire) <= spec.maximum


def _default_status() -> VehicleStatus:
    from link.mavlink import VehicleStatus

    return VehicleStatus()


@dataclass
class _Bench:
    """An endpoint over an in-memory transport, its parameters from the default sections, and its clock."""

    endpoint: MavlinkEndpoint
    transport: MemoryTransport
    store: SectionStore
    now: list[float]
    status: VehicleStatus = field(default_factory=_default_status)

    @property
    def table(self) -> ParameterTable:
        """The endpoint's parameter table."""
        return self.endpoint.params

    def service(self, res: dict[str, Any], requests: list[Any] | None = None) -> None:
        """One ``service`` call (what escapes it counted), then 50 ms on."""
        try:
            got = self.endpoint.service(self.now[0], self.status)
            if requests is not None:
                requests.extend(got)
        except Exception:  # noqa: BLE001 - counted: what the fuzz run looks for
            escaped(res, "MavlinkEndpoint.service")
        self.now[0] += 0.05


def _bench(*, signing_key: bytes | None = None) -> _Bench:
    """The endpoint under test (signing on with ``signing_key``)."""
    from firmware_model.controller_config import ControllerConfig
    from firmware_model.failsafe_config import FailsafeConfig
    from firmware_model.robot_config import RobotConfig
    from hil_sim.campaign.hooks import MemoryTransport
    from link.mavlink import MavlinkConfig, MavlinkEndpoint, ParameterTable, SectionStore

    sections = {"controller": ControllerConfig(), "robot": RobotConfig(), "failsafe": FailsafeConfig()}
    store = SectionStore(sections)
    transport = MemoryTransport()
    now = [0.0]
    with tempfile.TemporaryDirectory() as tmp:
        config = MavlinkConfig()
        if signing_key is not None:
            key_path = Path(tmp) / "key.hex"
            key_path.write_text(signing_key.hex())
            config = MavlinkConfig(signing_key_path=str(key_path))
        endpoint = MavlinkEndpoint(config, ParameterTable.from_sections(sections), apply_params=store.apply,
                                   transport=transport, wall_clock=lambda: WALL_EPOCH_S + now[0])
    return _Bench(endpoint, transport, store, now)


@dataclass(frozen=True, slots=True)
class _ParamSet:
    """A hostile PARAM_SET sent: the parameter, its value before, the value and type on the wire."""

    index: int
    old: float
    wire: float
    param_type: int


def _hostile_param_set(rng: random.Random, table: ParameterTable, gcs: Any, mavlink2: Any) -> tuple[bytes, _ParamSet]:
    """A PARAM_SET of a random parameter: NaN, infinities, out of range, fractional, or in range; any type."""
    spec_i = rng.randrange(len(table))
    spec = table.specs[spec_i]
    wire = rng.choice((math.nan, math.inf, -math.inf, spec.maximum * 10 + 1 if math.isfinite(
        spec.maximum) else 1e30, spec.minimum - 1 if math.isfinite(spec.minimum) else -1e30,
        0.5, 1.5, -1.0, rng.uniform(spec.minimum if math.isfinite(spec.minimum) else -10,
                                    spec.maximum if math.isfinite(spec.maximum) else 10)))
    ptype = rng.choice((9, 9, 6, 0, 11, 255))
    msg = mavlink2.MAVLink_param_set_message(1, 1, spec.name.encode(), wire, ptype)
    return msg.pack(gcs), _ParamSet(spec_i, table.wire_value(spec_i), wire, ptype)


def _truncated(rng: random.Random, data: bytes) -> bytes:
    return data[:rng.randrange(1, len(data))] if len(data) > 1 else data


def _bit_flipped(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    j = rng.randrange(len(b))
    b[j] ^= 1 << rng.randrange(8)
    return bytes(b)


def _doubled(_rng: random.Random, data: bytes) -> bytes:
    return data + data


#: (upper end of the draw, what is done to a packet): truncated, one bit flipped, sent twice joined; else intact.
_MANGLES: tuple[tuple[float, Callable[[random.Random, bytes], bytes]], ...] = (
    (0.1, _truncated), (0.2, _bit_flipped), (0.25, _doubled))


def _random_packet(rng: random.Random, gcs: Any, classes: list[Any]) -> bytes:
    """A packet of a random message of ``classes`` with random fields, mangled a quarter of the time."""
    cls = rng.choice(classes)
    try:
        msg = random_mavlink_message(rng, cls, target=rng.choice((1, 1, 1, 0, rng.randrange(256))))
        data: bytes = msg.pack(gcs)
    except Exception:  # noqa: BLE001 - pymavlink cannot pack some random values: not our input
        data = rng.randbytes(rng.randrange(1, 64))
    cut = rng.random()
    for end, mangle in _MANGLES:
        if cut < end:
            return mangle(rng, data)
    return data


@dataclass
class _ParamTally:
    """The hostile PARAM_SETs that had to be refused, and those of them that changed a value anyway."""

    must_refuse: int = 0
    wrong_sets: int = 0


def _check_param_set(bench: _Bench, sent: _ParamSet, tally: _ParamTally, res: dict[str, Any]) -> None:
    """Judge a PARAM_SET after the endpoint served it: one that had to be refused keeps the old value."""
    spec = bench.table.specs[sent.index]
    if not _must_refuse(spec, sent.wire, sent.param_type):
        return
    tally.must_refuse += 1
    new = bench.table.wire_value(sent.index)
    if new != sent.old:
        tally.wrong_sets += 1
        fail(res, f"{spec.name} took {new!r} from PARAM_SET {sent.wire!r} type {sent.param_type}")


def fuzz_mavlink(n: int, seed: int) -> dict[str, Any]:
    """The MAVLink endpoint fed ``n`` hostile datagrams (see the module docstring)."""
    from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

    res = new_result("mavlink_endpoint", n)
    rng = random.Random(f"{seed}:mavlink")
    bench = _bench()
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    handled = [mavlink2.mavlink_map[i] for i in HANDLED_IDS]
    everything = list(mavlink2.mavlink_map.values())
    tally = _ParamTally()
    try:
        for i in range(n):
            kind = rng.random()
            sent: _ParamSet | None = None
            if kind < 0.15:
                data = rng.randbytes(rng.randrange(1, 300))
            elif kind < 0.35:  # PARAM_SET with hostile values
                data, sent = _hostile_param_set(rng, bench.table, gcs, mavlink2)
            else:
                data = _random_packet(rng, gcs, handled if kind < 0.75 else everything)
            gcs.seq = (gcs.seq + 1) % 256
            bench.transport.push(data)
            if sent is not None or i % 16 == 15:
                bench.service(res)
            if sent is not None:
                _check_param_set(bench, sent, tally, res)
        bench.endpoint.service(bench.now[0], bench.status)
    finally:
        bench.endpoint.close()
    _tally_endpoint(res, bench.endpoint.counters, tally)
    return finish(res)


def _tally_endpoint(res: dict[str, Any], c: dict[str, int], tally: _ParamTally) -> None:
    """The endpoint's counters into the result, and the checks on them."""
    res["counters"] = {k: c.get(k, 0) for k in ENDPOINT_COUNTERS}
    res["counters"]["param_sets_that_must_be_refused"] = tally.must_refuse
    res["rejected"] = c.get("rx_bad", 0) + c.get("rx_unknown", 0) + c.get("param_sets_refused", 0)
    res["accepted"] = c.get("rx_packets", 0)
    res["unknown"] = c.get("rx_unknown", 0)
    internal = c.get("handler_errors", 0) + c.get("internal_errors", 0)
    checks = (
        (not tally.wrong_sets, f"{tally.wrong_sets} invalid PARAM_SETs changed a value"),
        (not internal, f"{internal} exceptions caught inside the endpoint (handler/internal errors)"),
        (c.get("param_sets_refused", 0) >= tally.must_refuse,
         f"param_sets_refused {c.get('param_sets_refused', 0)} < {tally.must_refuse} invalid sets sent"),
    )
    res["failures"] += [why for holds, why in checks if not holds]


def loop_changing_messages() -> list[Any]:
    """Messages that would change the loop (arm, disarm, mode, mission, parameters) if accepted."""
    from pymavlink.dialects.v20 import all as M

    return [
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0),
        M.MAVLink_set_mode_message(1, 1, 10),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_param_set_message(1, 1, b"CTL_EPS", 0.02, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_param_set_message(1, 1, b"FS_ACTION", 2.0, M.MAV_PARAM_TYPE_INT32),
        M.MAVLink_mission_count_message(1, 1, 3, 0),
        M.MAVLink_mission_clear_all_message(1, 1, 0),
    ]


def _sender(key: bytes | None, link: int) -> Any:
    """A ground station's MAVLink, signing with ``key`` on ``link`` (``None``: unsigned)."""
    from pymavlink.dialects.v20 import all as M

    from link.mavlink.signing import signing_timestamp

    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, link
        mav.signing.timestamp = signing_timestamp(WALL_EPOCH_S)
    return mav


@dataclass(frozen=True, slots=True)
class _Snapshot:
    """What a refused packet must not change: the parameters, the sections, the mission."""

    wire: list[float]
    sections: Any
    waypoints: Any

    @classmethod
    def of(cls, bench: _Bench) -> _Snapshot:
        return cls([bench.table.wire_value(i) for i in range(len(bench.table))], bench.store.sections,
                   bench.endpoint.waypoints)


def fuzz_signing(n: int, seed: int) -> dict[str, Any]:
    """``n`` refused packets (unsigned / wrong key / replayed) to an endpoint with signing on."""
    res = new_result("mavlink_signing", n)
    rng = random.Random(f"{seed}:signing")
    key, other = bytes(range(1, 33)), bytes(range(101, 133))
    bench = _bench(signing_key=key)
    messages = loop_changing_messages()
    good, unsigned, forger = _sender(key, 0), _sender(None, 0), _sender(other, 1)
    requests: list[Any] = []
    # The replayed packets: sent once with the right key (accepted, by design) before the count starts.
    originals = []
    for msg in messages:
        originals.append(msg.pack(good))
        good.seq = (good.seq + 1) % 256
    bench.transport.inbox.extend(originals)
    first = bench.endpoint.service(bench.now[0], bench.status)
    bench.now[0] += 0.05
    if bench.endpoint.mav.signing.goodsig_count != len(messages) or not first:
        res["failures"].append("the packets to be replayed were not accepted the first time")
    before = _Snapshot.of(bench)
    refused_before = bench.endpoint.mav.signing.reject_count
    sent_before = bench.transport.sent_packets
    kinds = {"unsigned": 0, "wrong key": 0, "replayed": 0}
    try:
        for i in range(n):
            how = rng.choice(tuple(kinds))
            kinds[how] += 1
            j = rng.randrange(len(messages))
            if how == "replayed":
                data = originals[j]
            else:
                mav = unsigned if how == "unsigned" else forger
                data = messages[j].pack(mav)
                mav.seq = (mav.seq + 1) % 256
            bench.transport.push(data)
            if i % 16 == 15 or i == n - 1:
                bench.service(res, requests)
        # What the per-call budget for parameter and mission messages deferred is handled by the next
        # calls (mavlink.max_rx_bulk): serviced until none waits, as a running loop would.
        for _ in range(n):
            if not bench.endpoint.counters.get("rx_backlog"):
                break
            bench.service(res, requests)
    finally:
        bench.endpoint.close()
    refused = bench.endpoint.mav.signing.reject_count - refused_before
    res["rejected"] = refused
    res["accepted"] = len(requests)
    res["counters"] = {"signing_rejected": refused, **kinds, "requests": len(requests),
                       "accepted_before_replay": len(first),
                       "telemetry_packets_sent": bench.transport.sent_packets - sent_before}
    after = _Snapshot.of(bench)
    checks = (
        (not requests, f"{len(requests)} requests reached the loop"),
        (after.wire == before.wire and after.sections == before.sections, "a parameter changed"),
        (after.waypoints == before.waypoints, "the mission changed"),
        (refused == n, f"{refused} signing refusals counted for {n} packets"),
    )
    res["failures"] += [why for holds, why in checks if not holds]
    return finish(res)
