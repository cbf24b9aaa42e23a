"""Pre-flight before arming on a real bus: each drive checked, each check named.

:func:`run_preflight` runs on the drive client (:class:`~link.odrive.pair.DrivePair`)
before the loop starts, blocking for well under a second: it listens to the
streams, asks each drive for its version and bus voltage, and reads its
watchdog by SDO. The checks (:data:`CHECKS`, one table of ``(name, check)``):

``firmware``
    0.6: Get_Version answers and its firmware is 0.6.x (the profile's line).
    0.5.6 has no Get_Version: a warning that it cannot be checked.
``encoder_stream``
    The measured period of Get_Encoder_Estimates (median interval over the
    listening window) is at most the control period (+10 % for jitter): the
    loop needs a fresh sample every cycle. On 0.6 the configured
    ``encoder_msg_rate_ms`` is read by SDO and shown.
``watchdog``
    0.6, by SDO: the drive's watchdog is enabled with a timeout above two
    control periods (a late cycle must not trip it) and at most
    ``[drives] watchdog_timeout_s`` (how long the wheels may run on if this
    process dies). 0.5.6 (USB only): a warning that it cannot be checked.
    ``watchdog_timeout_s = none``: a warning, not required.
``bus_voltage``
    Get_Bus_Voltage_Current answers within
    ``[preflight_min_bus_voltage_v, preflight_max_bus_voltage_v]``.
``errors``
    The heartbeat's error word is 0 (nothing latched; ``difftrack drives
    clear-errors`` clears it once the cause is known).
``node_ids``
    No second drive answers with the node id (heartbeats at more than 1.5x
    ``heartbeat_period_s``) and no other host sends it motion commands.

A refusal (:class:`PreflightError`) names every failed check; a warning
passes. Nothing here runs inside the control loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from link.drives_config import DrivesConfig
from link.odrive.client import DUPLICATE_WINDOW_PERIODS, DriveClient
from link.odrive.pair import DrivePair
from link.odrive.protocol import Cmd
from link.odrive.sdo import (
    ENCODER_RATE_MS,
    WATCHDOG_ENABLE,
    WATCHDOG_TIMEOUT,
    EndpointTable,
    SdoClient,
    SdoError,
    Value,
    find_table,
    load_endpoint_table,
    version_string,
)
from link.preflight_result import Check, PreflightResult

#: How much longer than the control period the measured encoder period may be (jitter).
ENCODER_PERIOD_SLACK = 1.10
#: Reply timeout of one request (version, bus voltage) and of one SDO read.
REPLY_TIMEOUT_S = 0.3


@dataclass(slots=True)
class Observed:
    """What the pre-flight learned of one drive (filled by :func:`observe`)."""

    side: str
    client: DriveClient
    version: dict[str, int] | None = None
    bus_voltage_v: float | None = None
    sdo: dict[str, Value] = field(default_factory=dict)
    sdo_error: str | None = None


@dataclass(frozen=True, slots=True)
class Context:
    """What every check reads: the configuration and the observations."""

    drives: DrivesConfig
    period_s: float
    table_note: str


CheckFn = Callable[[Context, Observed], Check]


def _check(name: str, o: Observed, ok: bool, detail: str, *, warning: bool = False) -> Check:
    return Check(name, o.side, o.client.node_id, ok, detail, warning)


def check_firmware(ctx: Context, o: Observed) -> Check:
    """0.6: Get_Version answered, firmware 0.6.x; 0.5.6: cannot be read (warning)."""
    if ctx.drives.profile != "odrive-0.6":
        return _check("firmware", o, True, "0.5.6 has no Get_Version: the firmware cannot be checked over CAN",
                      warning=True)
    v = o.version
    if v is None:
        return _check("firmware", o, False, "no Get_Version reply (a 0.5.x drive under profile odrive-0.6?)")
    fw = (v["fw_version_major"], v["fw_version_minor"], v["fw_version_revision"])
    hw = (v["hw_version_major"], v["hw_version_minor"], v["hw_version_variant"])
    text = f"firmware {version_string(*fw)} on hardware {version_string(*hw)}"
    if fw[:2] != (0, 6):
        return _check("firmware", o, False, f"{text} does not match profile {ctx.drives.profile}")
    return _check("firmware", o, True, text)


def check_encoder_stream(ctx: Context, o: Observed) -> Check:
    """Measured encoder period at most the control period (+ slack)."""
    measured = o.client.stream_period_s(Cmd.GET_ENCODER_ESTIMATES)
    configured = o.sdo.get(ENCODER_RATE_MS)
    note = "" if configured is None else f" (encoder_msg_rate_ms = {configured})"
    if measured is None:
        return _check("encoder_stream", o, False, f"fewer than 3 Get_Encoder_Estimates heard{note}")
    limit = ctx.period_s * ENCODER_PERIOD_SLACK
    text = f"period {measured * 1e3:.1f} ms{note}, the loop needs at most {ctx.period_s * 1e3:g} ms"
    return _check("encoder_stream", o, measured <= limit, text)


def check_watchdog(ctx: Context, o: Observed) -> Check:
    """0.6 by SDO: enabled, 2 T < timeout <= ``watchdog_timeout_s``; otherwise a warning."""
    need = ctx.drives.watchdog_timeout_s
    if ctx.drives.profile != "odrive-0.6":
        return _check("watchdog", o, True, "cannot be read on 0.5.6 (USB only): set enable_watchdog and "
                      f"watchdog_timeout on the drive ({need} s)", warning=True)
    if o.sdo_error is not None:
        return _check("watchdog", o, need is None, f"cannot be read: {o.sdo_error}", warning=need is None)
    enabled = o.sdo.get(WATCHDOG_ENABLE)
    timeout = o.sdo.get(WATCHDOG_TIMEOUT)
    text = f"enable_watchdog = {enabled}, watchdog_timeout = {timeout} s ({ctx.table_note})"
    if need is None:
        return _check("watchdog", o, True, text + "; none required (drives.watchdog_timeout_s = none)",
                      warning=True)
    if not enabled:
        return _check("watchdog", o, False, f"watchdog disabled ({text})")
    lo = 2.0 * ctx.period_s
    if not (isinstance(timeout, float) and lo < timeout <= need + 1e-6):
        return _check("watchdog", o, False, f"timeout must be in ({lo:g}, {need:g}] s ({text})")
    return _check("watchdog", o, True, text)


def check_bus_voltage(ctx: Context, o: Observed) -> Check:
    """Get_Bus_Voltage_Current within the configured range."""
    lo, hi = ctx.drives.preflight_min_bus_voltage_v, ctx.drives.preflight_max_bus_voltage_v
    v = o.bus_voltage_v
    if v is None:
        return _check("bus_voltage", o, False, "no Get_Bus_Voltage_Current reply")
    return _check("bus_voltage", o, lo <= v <= hi, f"{v:.2f} V (accepted {lo:g}..{hi:g} V)")


def check_errors(ctx: Context, o: Observed) -> Check:
    """The heartbeat's error word is zero."""
    fb = o.client.feedback()
    if fb.heartbeat_time_s is None:
        return _check("errors", o, False, "no heartbeat")
    if fb.axis_error:
        return _check("errors", o, False, f"error 0x{fb.axis_error:X} latched (find the cause, then "
                      "'difftrack drives clear-errors')")
    return _check("errors", o, True, f"none (axis state {fb.axis_state})")


def check_node_ids(ctx: Context, o: Observed) -> Check:
    """No duplicate drive on the node id, no other master commanding it."""
    fb = o.client.feedback()
    if fb.duplicate_node_time_s is not None:
        return _check("node_ids", o, False, "two drives answer with this node id (heartbeats at more than 1.5x "
                      f"the {ctx.drives.heartbeat_period_s:g} s period)")
    if fb.foreign_command_time_s is not None:
        return _check("node_ids", o, False, "another host sends this drive motion commands (a second master)")
    return _check("node_ids", o, True, "one drive, no other master")


#: The checks, in the order they are reported.
CHECKS: tuple[tuple[str, CheckFn], ...] = (
    ("firmware", check_firmware),
    ("encoder_stream", check_encoder_stream),
    ("watchdog", check_watchdog),
    ("bus_voltage", check_bus_voltage),
    ("errors", check_errors),
    ("node_ids", check_node_ids),
)


def _wait(pair: DrivePair, until: Callable[[], bool], timeout_s: float, clock: Callable[[], float],
          sleep: Callable[[float], None]) -> bool:
    deadline = clock() + timeout_s
    while True:
        pair.poll(clock())
        if until():
            return True
        if clock() > deadline:
            return False
        sleep(0.005)


def observe(pair: DrivePair, drives: DrivesConfig, *, listen_s: float, clock: Callable[[], float] = time.monotonic,
            sleep: Callable[[float], None] = time.sleep) -> tuple[list[Observed], str]:
    """Listen ``listen_s``, then ask for versions and bus voltages, then read the watchdog by SDO.

    Returns the observations (left, right) and which endpoint table was used.
    """
    obs = [Observed(side, c) for side, c in zip(("left", "right"), pair.clients, strict=True)]
    for o in obs:
        o.client.clear_streams()
    end = clock() + listen_s
    _wait(pair, lambda: clock() >= end, listen_s + 1.0, clock, sleep)
    requests = [Cmd.GET_BUS_VOLTAGE_CURRENT]
    if drives.profile == "odrive-0.6":
        requests.append(Cmd.GET_VERSION)
    asked = clock()
    for cmd in requests:
        for o in obs:
            pair.send_frame(pair.codec.request(o.client.node_id, cmd), clock())

    def answered() -> bool:
        return all(_bus_voltage_since(o.client, asked)
                   and (drives.profile != "odrive-0.6" or o.client.latest(Cmd.GET_VERSION) is not None)
                   for o in obs)

    _wait(pair, answered, REPLY_TIMEOUT_S, clock, sleep)
    for o in obs:
        version = o.client.latest(Cmd.GET_VERSION)
        o.version = None if version is None else {k: int(v) for k, v in version.values.items()}
        o.bus_voltage_v = o.client.feedback().bus_voltage_v
    note = "no SDO on 0.5.6"
    if drives.profile == "odrive-0.6":
        note = _read_sdo(pair, drives, obs, clock, sleep)
    return obs, note


def _bus_voltage_since(client: DriveClient, since_s: float) -> bool:
    """A Get_Bus_Voltage_Current received after ``since_s`` (1 ms allowed for the stamp)."""
    t = client.feedback().bus_time_s
    return t is not None and t >= since_s - 1e-3


def _read_sdo(pair: DrivePair, drives: DrivesConfig, obs: Sequence[Observed], clock: Callable[[], float],
              sleep: Callable[[float], None]) -> str:
    """Read the watchdog and encoder rate of each drive that answered Get_Version; the table used."""
    extra: EndpointTable | None = None
    if drives.endpoints_path:
        try:
            extra = load_endpoint_table(drives.endpoints_path)
        except SdoError as exc:
            for o in obs:
                o.sdo_error = str(exc)
            return "no table"
    note = "no table"
    for o in obs:
        if o.version is None:
            o.sdo_error = "no Get_Version reply, so no endpoint table can be chosen"
            continue
        v = o.version
        fw = version_string(v["fw_version_major"], v["fw_version_minor"], v["fw_version_revision"])
        hw = version_string(v["hw_version_major"], v["hw_version_minor"], v["hw_version_variant"])
        table = find_table(fw, hw, extra=extra)
        if table is None:
            o.sdo_error = (f"no endpoint table for firmware {fw} on hardware {hw} (set drives.endpoints_path "
                           "to ODrive's flat_endpoints.json for them)")
            continue
        note = f"endpoints of {table.fw_version} / {table.hw_version}"
        client = SdoClient(pair, table, timeout_s=REPLY_TIMEOUT_S, clock=clock, sleep=sleep)
        try:
            for path in (WATCHDOG_ENABLE, WATCHDOG_TIMEOUT, ENCODER_RATE_MS):
                o.sdo[path] = client.read(o.client.node_id, path)
        except SdoError as exc:
            o.sdo_error = str(exc)
    return note


def run_preflight(pair: DrivePair, drives: DrivesConfig, *, period_s: float, listen_s: float | None = None,
                  clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> PreflightResult:
    """Observe both drives and run every check of :data:`CHECKS` on each.

    ``listen_s`` defaults to 1.1 x the duplicate-node window (11 heartbeat
    periods, 1.1 s at 100 ms): long enough for that count to see two drives
    on one id, and for three frames of any encoder stream slower than a loop
    period worth running.
    """
    listen = 1.1 * DUPLICATE_WINDOW_PERIODS * drives.heartbeat_period_s if listen_s is None else listen_s
    obs, note = observe(pair, drives, listen_s=listen, clock=clock, sleep=sleep)
    ctx = Context(drives, period_s, note)
    return PreflightResult(tuple(fn(ctx, o) for _, fn in CHECKS for o in obs))
