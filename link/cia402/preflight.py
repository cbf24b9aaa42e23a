"""Pre-flight of CiA 402 drives before arming: each drive checked, each check named.

:func:`run_preflight` runs on the brought-up pair (wall time, before the
loop, well under two seconds): it listens to the heartbeats while sending a
SYNC every control period, then reads the objects below by SDO. The checks
(:data:`CHECKS`, one table of ``(name, check)``); the result types and the
refusal are every family's (:mod:`link.preflight_result`):

``identity``
    0x1000 is a CiA 402 device (profile 0x0192); 0x1018 read (vendor,
    product, revision, serial shown).
``mode``
    0x6502 lists profile velocity mode, and 0x6061 shows mode 3 (the
    bring-up set 0x6060).
``pdo_mapping``
    The drive's TPDO1/TPDO2/RPDO1 mapping entries (read back) are the ones
    the loop decodes and encodes, and both TPDOs answered the SYNCs.
``heartbeat``
    0x1017 holds ``heartbeat_period_s``; the measured period (median
    interval) is within 1.5 times it; and it is at most half of
    ``arm_timeout_s`` (arming is confirmed by a heartbeat after the request).
    A period below the control period is a warning (several per cycle).
``watchdog``
    RPDO1's deadline (0x1400 sub 5) is on, above two control periods (a late
    cycle must not trip it) and at most ``rpdo_deadline_s``;
    ``rpdo_deadline_s = none``: a warning.
``units``
    0x608F: encoder increments per motor revolution equal ``counts_per_rev``.
``errors``
    Not in FAULT, no EMCY active.
``node_ids``
    No second node answers with the id (heartbeats at more than 1.5 times the
    rate), no other master sends it RPDOs, no other SYNC producer.

Nothing here runs inside the control loop.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from link.cia402 import profile as p
from link.cia402.axis import Cia402Axis
from link.cia402.config import Cia402Setup
from link.cia402.feedback import DUPLICATE_WINDOW_PERIODS
from link.cia402.pair import Cia402Pair
from link.cia402.sdo_channel import SdoOutcome, SdoRequest
from link.preflight_result import Check, PreflightError, PreflightResult

__all__ = ["CHECKS", "Check", "PreflightError", "PreflightResult", "run_preflight"]

#: The objects read from each drive: (index, sub-index).
READS: tuple[tuple[int, int], ...] = (
    (p.DEVICE_TYPE, 0), (p.IDENTITY, 1), (p.IDENTITY, 2), (p.IDENTITY, 3), (p.IDENTITY, 4),
    (p.SUPPORTED_DRIVE_MODES, 0), (p.MODES_DISPLAY, 0), (p.PRODUCER_HEARTBEAT_TIME, 0), (p.RPDO1_COMM, 5),
    (p.POSITION_ENCODER_RESOLUTION, 1), (p.POSITION_ENCODER_RESOLUTION, 2),
    *((m, s) for m in (p.TPDO1_MAPPING, p.TPDO2_MAPPING, p.RPDO1_MAPPING) for s in range(0, 5)),
)
REPLY_TIMEOUT_S = 1.0


@dataclass(slots=True)
class Observed:
    """What the pre-flight learned of one drive."""

    side: str
    axis: Cia402Axis
    values: dict[tuple[int, int], int] = field(default_factory=dict)
    errors: dict[tuple[int, int], str] = field(default_factory=dict)
    heartbeats: list[float] = field(default_factory=list)
    tpdos_seen: set[int] = field(default_factory=set)

    def get(self, index: int, sub: int = 0) -> int | None:
        """An object read, or ``None``."""
        return self.values.get((index, sub))


@dataclass(frozen=True, slots=True)
class Context:
    """What every check reads."""

    cfg: Cia402Setup
    period_s: float


CheckFn = Callable[[Context, Observed], Check]


def _check(name: str, o: Observed, ok: bool, detail: str, *, warning: bool = False) -> Check:
    return Check(name, o.side, o.axis.node_id, ok, detail, warning)


def _missing(o: Observed, *keys: tuple[int, int]) -> str | None:
    for k in keys:
        if k not in o.values:
            return f"0x{k[0]:04X}:{k[1]:02X} unread ({o.errors.get(k, 'no reply')})"
    return None


def check_identity(ctx: Context, o: Observed) -> Check:
    """A 402 device, its identity shown."""
    miss = _missing(o, (p.DEVICE_TYPE, 0), (p.IDENTITY, 1), (p.IDENTITY, 2))
    if miss:
        return _check("identity", o, False, miss)
    dt = o.get(p.DEVICE_TYPE) or 0
    text = (f"vendor 0x{o.get(p.IDENTITY, 1) or 0:08X}, product 0x{o.get(p.IDENTITY, 2) or 0:08X}, "
            f"revision 0x{o.get(p.IDENTITY, 3) or 0:08X}, serial {o.get(p.IDENTITY, 4)}; device type 0x{dt:08X}")
    return _check("identity", o, dt & 0xFFFF == 0x0192, text if dt & 0xFFFF == 0x0192 else
                  f"not a CiA 402 device ({text})")


def check_mode(ctx: Context, o: Observed) -> Check:
    """Profile velocity supported and selected."""
    miss = _missing(o, (p.SUPPORTED_DRIVE_MODES, 0), (p.MODES_DISPLAY, 0))
    if miss:
        return _check("mode", o, False, miss)
    supported, shown = o.get(p.SUPPORTED_DRIVE_MODES) or 0, o.get(p.MODES_DISPLAY)
    if not supported & p.SUPPORTS_PROFILE_VELOCITY:
        return _check("mode", o, False, f"0x6502 = 0x{supported:08X}: profile velocity mode not supported")
    if shown != p.MODE_PROFILE_VELOCITY:
        return _check("mode", o, False, f"modes display 0x6061 = {shown}, not 3 (profile velocity)")
    return _check("mode", o, True, f"profile velocity (0x6502 = 0x{supported:08X})")


def _entries(o: Observed, index: int) -> list[int] | None:
    n = o.get(index, 0)
    if n is None:
        return None
    got = [o.get(index, s) for s in range(1, n + 1)]
    return None if any(e is None for e in got) else [e for e in got if e is not None]


def check_pdo_mapping(ctx: Context, o: Observed) -> Check:
    """The drive's mapping is the one in use, and both TPDOs answered the SYNCs."""
    maps = o.axis.maps
    want = {p.TPDO1_MAPPING + i: [v.index << 16 | v.subindex << 8 | v.length for v in m]
            for i, m in enumerate(maps.tpdos)}
    want[p.RPDO1_MAPPING] = [v.index << 16 | v.subindex << 8 | v.length for v in maps.rpdo]
    for index, entries in want.items():
        got = _entries(o, index)
        if got is None:
            return _check("pdo_mapping", o, False, f"0x{index:04X} unread")
        if got != entries:
            return _check("pdo_mapping", o, False, f"0x{index:04X} holds {[hex(e) for e in got]}, the loop uses "
                          f"{[hex(e) for e in entries]}")
    heard = sorted(o.tpdos_seen)
    need = sorted(m.cob_id or 0 for m in maps.tpdos)
    if heard != need:
        return _check("pdo_mapping", o, False, f"TPDOs heard on SYNC {[hex(c) for c in heard]}, expected "
                      f"{[hex(c) for c in need]}")
    return _check("pdo_mapping", o, True, f"TPDOs {[hex(c) for c in need]} on SYNC, RPDO 0x{maps.rpdo.cob_id:03X}")


def check_heartbeat(ctx: Context, o: Observed) -> Check:
    """0x1017 as configured, measured period within 1.5x, at most half the arming time-out."""
    miss = _missing(o, (p.PRODUCER_HEARTBEAT_TIME, 0))
    if miss:
        return _check("heartbeat", o, False, miss)
    ms, want = o.get(p.PRODUCER_HEARTBEAT_TIME), ctx.cfg.heartbeat_period_ms
    hb = o.heartbeats
    measured = statistics.median(b - a for a, b in zip(hb, hb[1:], strict=False)) if len(hb) >= 3 else None
    text = f"0x1017 = {ms} ms" + ("" if measured is None else f", measured {measured * 1e3:.1f} ms")
    period = ctx.cfg.drives.heartbeat_period_s
    if ms != want:
        return _check("heartbeat", o, False, f"{text}, configured {want} ms")
    if measured is None or measured > 1.5 * period:
        return _check("heartbeat", o, False, f"{text}: fewer than 3 heartbeats, or slower than 1.5x")
    arm_s = ctx.cfg.drives.arm_timeout_s
    if period > arm_s / 2:
        return _check("heartbeat", o, False, f"{text}: above half of arm_timeout_s ({arm_s:g} s)")
    if period < ctx.period_s:
        return _check("heartbeat", o, True, f"{text}: faster than the loop (T = {ctx.period_s:g} s)", warning=True)
    return _check("heartbeat", o, True, text)


def check_watchdog(ctx: Context, o: Observed) -> Check:
    """RPDO1's deadline on, in (2 T, rpdo_deadline_s]."""
    need = ctx.cfg.cia402.rpdo_deadline_s
    miss = _missing(o, (p.RPDO1_COMM, 5))
    if miss:
        return _check("watchdog", o, need is None, miss, warning=need is None)
    ms = o.get(p.RPDO1_COMM, 5) or 0
    text = f"RPDO1 deadline 0x1400:05 = {ms} ms"
    if need is None:
        return _check("watchdog", o, True, text + "; none required (rpdo_deadline_s = none)", warning=True)
    lo = 2.0 * ctx.period_s
    ok = ms > 0 and lo < ms / 1000.0 <= need + 1e-6
    return _check("watchdog", o, ok, text if ok else f"{text}: must be in ({lo:g}, {need:g}] s")


def check_units(ctx: Context, o: Observed) -> Check:
    """0x608F increments per revolution as configured."""
    miss = _missing(o, (p.POSITION_ENCODER_RESOLUTION, 1), (p.POSITION_ENCODER_RESOLUTION, 2))
    if miss:
        return _check("units", o, False, miss)
    inc, rev = o.get(p.POSITION_ENCODER_RESOLUTION, 1) or 0, o.get(p.POSITION_ENCODER_RESOLUTION, 2) or 0
    per_rev = inc / rev if rev else 0.0
    text = f"0x608F = {inc} increments per {rev} revolution(s); counts_per_rev = {ctx.cfg.cia402.counts_per_rev}"
    return _check("units", o, per_rev == ctx.cfg.cia402.counts_per_rev, text)


def check_errors(ctx: Context, o: Observed) -> Check:
    """Not faulted, no EMCY active."""
    v = o.axis.view
    if v.statusword is None:
        return _check("errors", o, False, "no statusword (no TPDO1 on SYNC)")
    if v.axis_error:
        return _check("errors", o, False, f"error 0x{v.axis_error:04X} in state {v.state and v.state.value} (find the "
                      "cause, then 'difftrack drives clear-errors')")
    return _check("errors", o, True, f"none ({v.state and v.state.value})")


def check_node_ids(ctx: Context, o: Observed) -> Check:
    """One node on the id, one master on the bus."""
    v = o.axis.view
    if v.duplicate_time_s is not None:
        return _check("node_ids", o, False, "two nodes answer with this id (heartbeats at more than 1.5x the rate)")
    if v.foreign_time_s is not None:
        return _check("node_ids", o, False, "another master sends this drive RPDOs")
    return _check("node_ids", o, True, "one node, no other master")


#: The checks, in the order they are reported.
CHECKS: tuple[tuple[str, CheckFn], ...] = (
    ("identity", check_identity), ("mode", check_mode), ("pdo_mapping", check_pdo_mapping),
    ("heartbeat", check_heartbeat), ("watchdog", check_watchdog), ("units", check_units),
    ("errors", check_errors), ("node_ids", check_node_ids),
)


def _listen(pair: Cia402Pair, obs: list[Observed], listen_s: float, period_s: float,
            clock: Callable[[], float], sleep: Callable[[float], None]) -> None:
    """Poll for ``listen_s``, a SYNC every ``period_s``; record heartbeats and the TPDOs that answered."""
    end = clock() + listen_s
    next_sync = clock()
    last_hb = [o.axis.view.hb_seq for o in obs]
    last_tpdo = [{m.cob_id: m.timestamp for m in o.axis.maps.tpdos} for o in obs]
    while (now := clock()) < end:
        if now >= next_sync:
            pair.sync(now)
            next_sync += period_s
        pair.poll(now)
        pair.service(now)
        for i, o in enumerate(obs):
            v = o.axis.view
            if v.hb_seq != last_hb[i] and v.hb_time_s is not None:
                last_hb[i] = v.hb_seq
                o.heartbeats.append(v.hb_time_s)
            for m in o.axis.maps.tpdos:
                if m.timestamp is not None and m.timestamp != last_tpdo[i].get(m.cob_id):
                    o.tpdos_seen.add(m.cob_id or 0)
        sleep(0.002)


def _read_all(pair: Cia402Pair, obs: list[Observed], clock: Callable[[], float],
              sleep: Callable[[float], None]) -> None:
    """Queue every read of :data:`READS` on each drive and poll until all answered or the time-out."""
    pending = [0]

    def reader(o: Observed, key: tuple[int, int]) -> Callable[[SdoOutcome], None]:
        def got(out: SdoOutcome) -> None:
            pending[0] -= 1
            if out.ok and 1 <= len(out.value) <= 4:
                o.values[key] = int.from_bytes(out.value, "little")  # unsigned; every check reads it so
            else:
                o.errors[key] = out.detail or f"{len(out.value)} bytes"
        return got

    for o in obs:
        for key in READS:
            pending[0] += 1
            o.axis.read(SdoRequest(key[0], key[1], None, "pre-flight"), reader(o, key))
    deadline = clock() + REPLY_TIMEOUT_S + len(READS) * pair.cfg.cia402.sdo_timeout_s
    while pending[0] > 0 and clock() < deadline:
        now = clock()
        pair.poll(now)
        pair.service(now)
        sleep(0.001)


def run_preflight(pair: Cia402Pair, cfg: Cia402Setup, *, period_s: float, listen_s: float | None = None,
                  clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> PreflightResult:
    """Observe both drives and run every check of :data:`CHECKS` on each.

    ``listen_s`` defaults to 1.1 x the duplicate-node window (11 heartbeat
    periods): long enough for that count to see two nodes on one id.
    """
    listen = 1.1 * DUPLICATE_WINDOW_PERIODS * cfg.drives.heartbeat_period_s if listen_s is None else listen_s
    obs = [Observed(side, a) for side, a in zip(("left", "right"), pair.axes, strict=True)]
    _listen(pair, obs, listen, period_s, clock, sleep)
    _read_all(pair, obs, clock, sleep)
    ctx = Context(cfg, period_s)
    return PreflightResult(tuple(fn(ctx, o) for _, fn in CHECKS for o in obs))
