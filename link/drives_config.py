"""Configuration section of the wheel drives: TOML table ``[drives]``.

``protocol`` says which drive family is on the bus: ODrive CANSimple (the
default) or CiA 402 servo drives over CANopen. The keys that mean the same
for both (gear ratio, directions, heartbeat period, arming time-out, bus
voltage period, pre-flight, bit rate) are here; the ODrive family's own keys
are here too, the CiA 402 family's in ``[cia402]`` (:mod:`link.cia402.config`).

Declared like every section (:mod:`firmware_model.schema`: a frozen
dataclass, every violation named by its key, "disabled" is ``None``). Build
it from TOML with ``firmware_model.schema_toml.section_from_mapping(DrivesConfig, table, "drives")``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting

PROTOCOLS = ("odrive", "cia402")
PROFILES = ("odrive-0.6", "odrive-0.5.6")
INPUT_MODES = ("passthrough", "vel_ramp")
SECTION = "drives"


@dataclass(frozen=True, slots=True)
class DrivesConfig(Section):
    """The two drives of the wheels (left, right): their family, and the keys every family shares."""

    protocol: str = setting(
        "odrive", choices=PROTOCOLS,
        doc="The drive family on the bus: `odrive` (ODrive CANSimple) or `cia402` (CiA 402 servo drives over "
            "CANopen, configured in `[cia402]`).",
        details="`cia402` needs the `canopen` package (`pip install 'difftrack[cia402]'`). The keys below marked "
                "\"ODrive\" are the ODrive family's only; the others apply to both families.")
    profile: str = setting(
        "odrive-0.6", choices=PROFILES,
        doc="ODrive: CANSimple protocol profile, `odrive-0.6` (Pro/S1/Micro) or `odrive-0.5.6` (v3.x).")
    node_id_left: int = setting(0, lo=0, hi=63, doc="ODrive: CAN node id of the left drive.")
    node_id_right: int = setting(1, lo=0, hi=63, doc="ODrive: CAN node id of the right drive (not the left one's).")
    # Hub motors are 1:1, geared wheel drives up to ~100:1; outside [0.01, 1000] a wheel speed in
    # motor turns/s is no longer a float32 the drive can hold with any precision (5e-324 made NaN).
    gear_ratio: float = setting(
        1.0, lo=0.01, hi=1000.0,
        doc="Motor turns per wheel turn; encoder estimates are at the motor (wheel rad/s x gear_ratio / (2 pi) = "
            "motor turns/s).")
    direction_left: int = setting(
        1, choices=(1, -1),
        doc="Sign from \"wheel forward\" to \"motor positive\" on the left (mirrored motors on a diff-drive need "
            "-1 on one side).")
    direction_right: int = setting(
        1, choices=(1, -1), doc="Sign from \"wheel forward\" to \"motor positive\" on the right.")
    input_mode: str = setting(
        "passthrough", choices=INPUT_MODES,
        doc="ODrive: `passthrough` (our own limiter shapes the setpoint) or `vel_ramp` (the drive also ramps, as a "
            "second line).")
    vel_ramp_rate_radps2: float | None = setting(
        None, unit="rad/s²", lo=0.0, lo_open=True, none_means="the drive's own setting",
        doc="ODrive: the drive's vel_ramp_rate at the wheel, for `vel_ramp`.",
        details="CANSimple 0.5.6 cannot set it (USB only), so the link does not send it: it configures the emulator "
                "and documents what the real drive must be set to.")
    current_limit_a: float = setting(
        10.0, unit="A", lo=0.0, lo_open=True, doc="ODrive: motor current limit sent with Set_Limits at arming.")
    arm_timeout_s: float = setting(
        1.0, unit="s", lo=0.0, lo_open=True,
        doc="How long arming may wait for a heartbeat showing CLOSED_LOOP_CONTROL (CiA 402: a statusword showing "
            "OPERATION ENABLED) before the drive reports ARM_TIMEOUT.")
    watchdog_timeout_s: float | None = setting(
        0.25, unit="s", lo=0.0, lo_open=True, none_means="no watchdog required; the pre-flight warns instead",
        doc="ODrive: the largest comms watchdog timeout the pre-flight accepts (the drive's watchdog enabled, its "
            "timeout above two control periods and at most this), and what `difftrack drives configure --watchdog` "
            "writes.",
        details="The drive keeps its own setting (a factory drive ships with the watchdog off); on 0.5.6 it cannot "
                "be read over CAN and the pre-flight only warns. Keep it above the control period and at least "
                "twice the heartbeat period so arming can be confirmed before it fires.")
    heartbeat_period_s: float = setting(
        0.1, unit="s", lo=0.0, hi=60.0, lo_open=True,
        doc="The drives' heartbeat period (ODrive: `heartbeat_msg_rate_ms`, 100 ms by default; CiA 402: written to "
            "0x1017 at bring-up, in whole ms).",
        details="Heartbeats of one node id at more than 1.5 times this rate mean two drives answer with that id (a "
                "failsafe trigger, `[failsafe] duplicate_node_window_s`).")
    preflight: bool = setting(
        True, doc="Before arming, `difftrack controller` checks each drive and refuses to run, naming the check.",
        details="ODrive: firmware matches `profile`, encoder stream at least once per control period, watchdog "
                "(`watchdog_timeout_s`), bus voltage within the two limits below, no latched errors, one drive per "
                "node id. CiA 402: identity (a 402 device), profile velocity mode, the PDO mapping, the heartbeat "
                "against the control period, the RPDO deadline, the encoder resolution, no fault, the node ids "
                "(docs/deploy.md).")
    preflight_min_bus_voltage_v: float = setting(
        12.0, unit="V", lo=0.0, lo_open=True, doc="The lowest bus voltage the pre-flight accepts.")
    preflight_max_bus_voltage_v: float = setting(
        56.0, unit="V", lo=0.0, lo_open=True, doc="The highest bus voltage the pre-flight accepts.")
    endpoints_path: str = setting(
        "", doc="ODrive: a `flat_endpoints.json` from ODrive for the drives' firmware and hardware, for SDO (0.6); "
                "\"\": the tables shipped in `link/endpoints/`.")
    bitrate: int = setting(
        1_000_000, unit="bit/s", lo=10_000, hi=1_000_000,
        doc="The CAN bus bit rate, for the run's bus load (`timing.bus_load`); classic CAN.")
    bus_load_warn_fraction: float = setting(
        0.7, lo=0.0, hi=1.0, lo_open=True,
        doc="The run warns when the bus load it generated exceeds this fraction of `bitrate` (worst-case bit "
            "stuffing; leave room for arbitration, retransmissions and error frames).")
    bus_voltage_request_period_s: float | None = setting(
        1.0, unit="s", lo=0.0, lo_open=True, none_means="never ask",
        doc="Ask a drive for its bus voltage this often at most (ODrive: Get_Bus_Voltage_Current by RTR when none "
            "arrived for this long, as a stock ODrive does not stream it; CiA 402: 0x6079 by SDO).")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("node_id_right", "must differ from node_id_left (duplicate node ids crash the bus)",
             lambda c: c.node_id_left != c.node_id_right, "node_id_left"),
        rule("preflight_max_bus_voltage_v", "must be above preflight_min_bus_voltage_v",
             lambda c: c.preflight_max_bus_voltage_v > c.preflight_min_bus_voltage_v, "preflight_min_bus_voltage_v"),
    )

    @property
    def node_ids(self) -> tuple[int, int]:
        """(left, right) node ids."""
        return (self.node_id_left, self.node_id_right)

    @property
    def directions(self) -> tuple[int, int]:
        """(left, right) direction signs."""
        return (self.direction_left, self.direction_right)

