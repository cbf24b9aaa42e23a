"""Configuration of the CiA 402 drive family: TOML section ``[cia402]``, and what the family runs with.

``[drives] protocol = "cia402"`` selects the family. Its settings are in two
places, each key declared once (:mod:`firmware_model.schema`):

- ``[drives]``, the keys that mean the same for every family: ``gear_ratio``,
  ``direction_left`` / ``direction_right``, ``heartbeat_period_s`` (written
  to 0x1017 at bring-up), ``arm_timeout_s``, ``bus_voltage_request_period_s``
  (0x6079 by SDO), ``preflight``, ``bitrate``, ``bus_load_warn_fraction``;
- ``[cia402]`` (:class:`Cia402Config`), what only CANopen has: node ids
  (1..127; CANSimple's are 0..63), the units of position and velocity, the
  PDO mapping, the EDS, the RPDO deadline (the drives' comms watchdog), the
  bring-up's SDO time-outs, the synchronous window.

:class:`Cia402Setup` holds both for the family's code. Nothing here imports
``canopen``: the robot's configuration loads this module whatever the family.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from typing import ClassVar

from firmware_model.schema import Rule, Section, rule, setting
from link.cia402.profile import NODE_ID_MAX, NODE_ID_MIN
from link.cia402.units import VELOCITY_UNITS, DriveUnits
from link.drives_config import DrivesConfig

PDO_MAPPINGS = ("sdo", "configured")
SECTION = "cia402"


def default_eds() -> str:
    """The path of the project's own EDS (shipped in this package)."""
    return str(resources.files("link.cia402").joinpath("difftrack-drive.eds"))


@dataclass(frozen=True, slots=True)
class Cia402Config(Section):
    """The two CiA 402 drives of the wheels (left, right) on one CANopen network: what only CANopen has."""

    node_id_left: int = setting(
        1, lo=NODE_ID_MIN, hi=NODE_ID_MAX, doc="CANopen node id of the left drive (0 is the NMT broadcast).")
    node_id_right: int = setting(
        2, lo=NODE_ID_MIN, hi=NODE_ID_MAX, doc="CANopen node id of the right drive (not the left one's).")
    counts_per_rev: int = setting(
        8192, lo=1, hi=2**31 - 1,
        doc="Encoder increments per motor revolution: the unit of position actual (0x6064), and of velocity with "
            "`velocity_unit = \"counts_per_s\"`; the pre-flight compares it with the drive's 0x608F.")
    velocity_unit: str = setting(
        "counts_per_s", choices=VELOCITY_UNITS,
        doc="The unit of velocity actual (0x606C) and target velocity (0x60FF) at the motor: `counts_per_s` "
            "(increments/s, the profile's own), `rpm` or `deci_rpm` (0.1 rpm).")
    pdo_mapping: str = setting(
        "sdo", choices=PDO_MAPPINGS,
        doc="`sdo`: the bring-up writes the project's PDO mapping; `configured`: the mapping the drives already "
            "hold, as the EDS at `eds_path` describes it.",
        details="The project's mapping: RPDO1 controlword + target velocity (applied on reception); TPDO1 "
                "statusword + modes of operation display + error code and TPDO2 position + velocity actual, both "
                "on every SYNC. A configured mapping must carry the statusword, position and velocity actual in "
                "enabled TPDOs and the controlword with the target velocity in one enabled RPDO; the pre-flight "
                "reads it back.")
    eds_path: str = setting(
        "", doc="The drives' EDS (or DCF); \"\": the project's own, `link/cia402/difftrack-drive.eds`.")
    rpdo_deadline_s: float | None = setting(
        0.25, unit="s", lo=0.001, hi=65.535, none_means="not written (the drive's own setting)",
        doc="The drives' comms watchdog: RPDO1's event timer (0x1400 sub 5, deadline monitoring), written at "
            "bring-up; a drive that receives no RPDO for this long while enabled faults (EMCY 0x8250).",
        details="Keep it above two control periods (a late cycle must not trip it); the pre-flight checks it.")
    sdo_timeout_s: float = setting(
        0.3, unit="s", lo=0.0, hi=60.0, lo_open=True,
        doc="Reply time-out of one SDO request of the bring-up and the pre-flight (on the loop's clock).")
    sdo_retries: int = setting(
        2, lo=0, hi=10, doc="How many times a bring-up SDO request that timed out is sent again.")
    sync_window_s: float | None = setting(
        None, unit="s", lo=0.0, hi=0.1, lo_open=True, none_means="no wait: the previous SYNC's answers are used",
        doc="Wall time only: after its SYNC a cycle waits at most this long for both drives' TPDOs of that SYNC "
            "(a CiA 301 synchronous window), so the loop uses them at once.")
    restart_holdoff_s: float = setting(
        1.0, unit="s", lo=0.0, hi=60.0, lo_open=True,
        doc="A drive seen outside NMT OPERATIONAL after its bring-up (it rebooted, or was stopped) is brought up "
            "again at most once per this time; the loop re-arms it only on an operator's request.")
    max_profile_velocity_radps: float | None = setting(
        None, unit="rad/s", lo=0.0, lo_open=True, none_means="the drive's own setting",
        doc="Written to 0x607F at bring-up (at the wheel, converted): the drive's own velocity limit.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        rule("node_id_right", "must differ from node_id_left", lambda c: c.node_id_left != c.node_id_right,
             "node_id_left"),
    )


@dataclass(frozen=True, slots=True)
class Cia402Setup:
    """What the CiA 402 family runs with: the shared ``[drives]`` keys and the ``[cia402]`` section.

    Attributes
    ----------
    drives
        ``[drives]``: gear ratio, directions, heartbeat period, arming time-out, bus voltage period.
    cia402
        ``[cia402]``.
    """

    drives: DrivesConfig = field(default_factory=DrivesConfig)
    cia402: Cia402Config = field(default_factory=Cia402Config)

    @property
    def node_ids(self) -> tuple[int, int]:
        """(left, right) node ids."""
        return (self.cia402.node_id_left, self.cia402.node_id_right)

    def units(self, wheel: int) -> DriveUnits:
        """The units of drive ``wheel`` (0 left, 1 right)."""
        d, c = self.drives, self.cia402
        return DriveUnits(c.counts_per_rev, d.gear_ratio, d.directions[wheel], c.velocity_unit)

    @property
    def eds(self) -> str:
        """The drives' EDS: ``eds_path``, or the project's own."""
        return self.cia402.eds_path or default_eds()

    @property
    def heartbeat_period_ms(self) -> int:
        """0x1017's value: the heartbeat period in whole ms."""
        return max(1, round(self.drives.heartbeat_period_s * 1000.0))
