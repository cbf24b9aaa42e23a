"""Configuration of the MAVLink endpoint (TOML ``[mavlink]``).

Build it from a TOML table with
``firmware_model.schema_toml.section_from_mapping(MavlinkConfig, table, "mavlink")``;
every violation names its key. A rate of ``None`` ("none" in TOML) disables
that stream until a ground station asks for it with SET_MESSAGE_INTERVAL.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from firmware_model.errors import ParameterError
from firmware_model.schema import Rule, Section, rule, setting

SCHEMES = ("udpout", "tcpin")
DEFAULT_PORTS = {"udpout": 14550, "tcpin": 5760}


def parse_url(url: str) -> tuple[str, str, int]:
    """Split ``udpout:HOST[:PORT]`` or ``tcpin:HOST[:PORT]``.

    The port defaults to 14550 (the ground station's UDP port) for
    ``udpout`` and 5760 (ArduPilot SITL's SERIAL0) for ``tcpin``.

    Raises
    ------
    ParameterError
        Under the key ``url`` when the text is not of that form.
    """
    parts = url.split(":") if isinstance(url, str) else []
    if len(parts) not in (2, 3) or parts[0] not in SCHEMES or not parts[1]:
        raise ParameterError([("url", f"expected udpout:HOST:PORT or tcpin:HOST:PORT, got {url!r}")])
    scheme, host = parts[0], parts[1]
    if len(parts) == 2:
        return scheme, host, DEFAULT_PORTS[scheme]
    try:
        port = int(parts[2])
    except ValueError:
        port = -1
    lowest = 0 if scheme == "tcpin" else 1  # tcpin port 0: any free port (tests)
    if not lowest <= port <= 65535:
        raise ParameterError([("url", f"port must be {lowest}..65535, got {parts[2]!r}")])
    return scheme, host, port


def _url_problem(cfg: Any) -> str | None:
    try:
        parse_url(cfg.url)
    except ParameterError as exc:
        return "; ".join(message for _, message in exc.violations)
    return None


def _companion_url_problem(cfg: Any) -> str | None:
    if cfg.companion_url is None:
        return None
    try:
        parse_url(cfg.companion_url)
    except ParameterError as exc:
        return "; ".join(message for _, message in exc.violations)
    return None


#: What ``pose_frame`` may say the source's first frame is.
POSE_FRAMES = ("world", "own")


def _rate(default: float, doc: str) -> Any:
    """A stream rate: at most 1000 Hz, ``None`` for off (until a ground station asks)."""
    return setting(default, unit="Hz", lo=0.0, hi=1000.0, lo_open=True, none_means="off", doc=doc)


@dataclass(frozen=True, slots=True)
class MavlinkConfig(Section):
    """The endpoint: where it talks, who it is, how fast it streams."""

    url: str = setting(
        "udpout:127.0.0.1:14550",
        doc="`udpout:HOST:PORT` (send to a ground station listening there, the default; replies come back to our "
            "ephemeral port) or `tcpin:HOST:PORT` (listen for one ground station at a time).",
        details="The port defaults to 14550 (the ground station's UDP port) for udpout and 5760 (ArduPilot SITL's "
                "SERIAL0) for tcpin; tcpin port 0 takes any free port.")
    system_id: int = setting(
        1, lo=1, hi=254,
        doc="MAVLink system id (255 is the ground stations' own); the component id is always 1 "
            "(MAV_COMP_ID_AUTOPILOT1).")
    position_rate_hz: float | None = _rate(5.0, "Rate of LOCAL_POSITION_NED and ATTITUDE.")
    nav_rate_hz: float | None = _rate(5.0, "Rate of NAV_CONTROLLER_OUTPUT, and POSITION_TARGET_LOCAL_NED in GUIDED.")
    wheel_rate_hz: float | None = _rate(5.0, "Rate of WHEEL_DISTANCE.")
    status_rate_hz: float | None = _rate(
        1.0, "Rate of SYS_STATUS, SYSTEM_TIME, MISSION_CURRENT and, with `[localisation]` on, EKF_STATUS_REPORT "
             "(HEARTBEAT is always 1 Hz).")
    param_rate_hz: float = setting(
        200.0, unit="Hz", lo=0.0, lo_open=True, doc="PARAM_VALUE messages per second while answering "
                                                       "PARAM_REQUEST_LIST.")
    statustext_rate_hz: float = setting(
        2.0, unit="Hz", lo=0.0, lo_open=True,
        doc="Sustained rate of the STATUSTEXT token bucket; events beyond it are dropped, counted and summarised.")
    statustext_burst: int = setting(5, lo=1, doc="Burst size of the STATUSTEXT token bucket.")
    command_timeout_s: float = setting(
        3.0, unit="s", lo=0.0, lo_open=True,
        doc="A command the loop has not answered within this time gets COMMAND_ACK FAILED (longer than the arming "
            "timeout).")
    mission_item_timeout_s: float = setting(
        0.25, unit="s", lo=0.0, lo_open=True, doc="Mission upload: how long to wait for each requested item.")
    mission_retries: int = setting(
        5, lo=0, doc="Mission upload: how many times an item is requested again before the upload is cancelled.")
    mission_max_items: int = setting(200, lo=1, doc="Largest mission accepted, home (item 0) included.")
    mission_max_range_m: float = setting(
        1000.0, unit="m", lo=0.0, lo_open=True,
        doc="Waypoints farther than this from the origin are refused (a plan made for somewhere else on Earth).")
    # ArduPilot SITL's CMAC field.
    origin_lat_deg: float = setting(
        -35.363262, unit="deg", lo=-85.0, hi=85.0, lo_open=True, hi_open=True,
        doc="Latitude of the local frame's origin, published as HOME_POSITION and used to convert global mission "
            "frames.")
    origin_lon_deg: float = setting(
        149.165237, unit="deg", lo=-180.0, hi=180.0, doc="Longitude of the local frame's origin.")
    origin_alt_m: float = setting(584.0, unit="m", doc="Altitude (AMSL) of the local frame's origin.")
    signing_key_path: str | None = setting(
        None, none_means="signing off",
        doc="File holding the MAVLink 2 signing key (32 raw bytes, or 64 hex digits as text).")
    max_rx_messages: int = setting(
        64, lo=1, doc="Incoming messages handled per service() call (a datagram that completes no message counts "
                      "as one); the rest wait.")
    max_rx_bytes: int = setting(
        8192, unit="B", lo=280,
        doc="Incoming bytes taken per service() call (at most one datagram more); the rest wait. With "
            "`max_rx_messages` this bounds the work any input can cause in one cycle.")
    # 8: at 100 Hz 800/s, above a 500/s flood, whose sets are then all answered while it lasts (4 a cycle, 400/s,
    # left 1000 waiting at its end). A set checks its key and its section's rules only (about 40 us); 8 a cycle
    # made 9 ms cycles (p90) while each validated its whole section.
    max_rx_bulk: int = setting(
        8, lo=1,
        doc="Parameter and mission messages (PARAM_SET, PARAM_REQUEST_*, MISSION_*) handled per service() call, "
            "within `max_rx_messages`; the rest wait in the backlog, behind nothing: heartbeats, commands and "
            "mode changes are handled first.")
    rx_backlog: int = setting(
        1024, lo=1,
        doc="Datagrams held read but not yet handled (udpout): each call drains the socket into it (up to twice "
            "this many reads), so a flood of bulk messages never fills the socket buffer and hides the station's "
            "heartbeats; when it is full the oldest bulk datagram makes room, counted (`rx_bulk_dropped`).")
    input_rate_hz: float = setting(
        10.0, unit="Hz", lo=0.0, hi=1000.0, lo_open=True,
        doc="How often the link is polled for input when nothing else is due (every round with other work polls "
            "too): a command waits at most 1 / rate.")

    # The external pose (ODOMETRY, VISION_POSITION_ESTIMATE), fused with [localisation] on: docs/mavlink.md.
    companion_url: str | None = setting(
        None, none_means="the companion's poses come over the ground-station link only",
        doc="A link of its own for a companion computer (visual odometry, motion capture): `udpout:HOST:PORT` "
            "(the vehicle's HEARTBEAT goes there once a second and the companion answers to the port it came "
            "from, as pymavlink's `udpin` does) or `tcpin:HOST:PORT`; it takes ODOMETRY and "
            "VISION_POSITION_ESTIMATE, as the ground-station link does.")
    pose_system_id: int | None = setting(
        None, lo=1, hi=254, none_means="the vehicle's own `system_id` (a companion computer's usual one)",
        doc="The system id external poses must come from; poses from any other are refused and counted.")
    pose_component_id: int | None = setting(
        197, lo=1, hi=255, none_means="any component of that system",
        doc="The component id external poses must come from (197: MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY; 191: "
            "ONBOARD_COMPUTER); others refused and counted.")
    pose_min_quality: int = setting(
        0, lo=0, hi=100,
        doc="ODOMETRY whose `quality` is below this is refused (0: unknown quality accepted; -1, a failed "
            "odometry, is always refused), as ArduPilot's VISO_QUALITY_MIN.")
    pose_clock_offset_s: float | None = setting(
        None, unit="s", none_means="estimated from the arrival times (ArduPilot's jitter correction)",
        doc="Robot time minus the source's time stamp, for clocks kept in step (one computer, PTP, chrony).")
    pose_delay_s: float = setting(
        0.0, unit="s", lo=0.0, hi=1.0,
        doc="The source's lag beyond its fastest delivery (its processing before the message leaves; ArduPilot's "
            "VISO_DELAY_MS), taken off the estimated clock offset.")
    pose_frame: str = setting(
        "world", choices=POSE_FRAMES,
        doc="`world`: the source's first frame is the robot's (motion capture, a map); `own`: it is the source's "
            "own (a visual odometry started where the robot stood) and is aligned onto the estimate on its first "
            "poses. Either way a new frame (`reset_counter` changed) is re-aligned, not fused.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        Rule("url", "must be udpout:HOST[:PORT] or tcpin:HOST[:PORT] (port 1..65535; tcpin 0: any free port)",
             _url_problem),
        Rule("companion_url", "must be udpout:HOST[:PORT] or tcpin:HOST[:PORT]", _companion_url_problem),
        rule("signing_key_path", "must be a file path, not empty", lambda c: c.signing_key_path != ""),
    )
