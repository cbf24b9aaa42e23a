"""What crosses the seam between the firmware loop and the MAVLink endpoint.

The loop passes its :class:`VehicleStatus` (or a function that builds one,
called only when the endpoint needs it) to
:meth:`~link.mavlink.endpoint.MavlinkEndpoint.service`; the endpoint returns
the ground station's requests as frozen records (:data:`GcsRequest`). Records
carrying a ``token`` are commands the loop decides on: it answers each one,
now or cycles later, with
:meth:`~link.mavlink.endpoint.MavlinkEndpoint.complete_command`.

Frames
------
The paper's plane ``(x1, x2)`` with heading ``theta`` measured from the x1
axis towards the x2 axis is MAVLink's local NED frame seen from above:
``x`` (north) = ``x1``, ``y`` (east) = ``x2``, ``yaw`` = ``theta``, ``z`` = 0.
No sign flips anywhere. (A plot with x1 to the right and x2 up is therefore
a mirror image of a map.) Waypoints are ``(x1_m, x2_m)`` pairs in this frame.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

#: ArduRover custom-mode numbers (pymavlink ``mode_mapping_rover``): the
#: vehicle is an ArduPilot-compatible rover, and ground stations name its
#: modes from these.
MODE_MANUAL = 0
MODE_HOLD = 4
MODE_AUTO = 10
MODE_GUIDED = 15

#: Names of the ArduRover modes the endpoint can announce.
MODE_NAMES: dict[int, str] = {
    MODE_MANUAL: "MANUAL", 1: "ACRO", 3: "STEERING", MODE_HOLD: "HOLD", 5: "LOITER",
    6: "FOLLOW", 7: "SIMPLE", 8: "DOCK", 9: "CIRCLE", MODE_AUTO: "AUTO", 11: "RTL",
    12: "SMART_RTL", MODE_GUIDED: "GUIDED", 16: "INITIALISING",
}


class Severity(enum.IntEnum):
    """MAV_SEVERITY of a STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class CommandResult(enum.IntEnum):
    """MAV_RESULT values the loop may answer a command with."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


@dataclass(frozen=True, slots=True)
class StatusEvent:
    """One event to announce as a STATUSTEXT (at most 50 characters are sent)."""

    text: str
    severity: Severity = Severity.INFO


class EstimatorHealth(NamedTuple):
    """The fusion's health as a ground station is shown it (EKF_STATUS_REPORT, SYS_STATUS's vision bit).

    Attributes
    ----------
    position_sigma_m, heading_sigma_rad
        The fused pose's standard deviations (the position's along its worst direction).
    test_ratio
        ``sqrt(NIS / gate)`` of the newest external pose judged: below 1 it
        passed the gate (ArduPilot's innovation test ratio, which ground
        stations colour green below 0.5 and red above 1); 0 before any.
    absolute
        An external pose was fused within the pose timeout: the position is
        tied to the world, not only to the start (``POS_HORIZ_ABS``).
    rejecting
        Every external pose since some time was refused (``GPS_GLITCHING``,
        ArduPilot's flag for a rejected position source).
    """

    position_sigma_m: float
    heading_sigma_rad: float
    test_ratio: float
    absolute: bool
    rejecting: bool


class VehicleStatus(NamedTuple):
    """What the loop knows this cycle, as the endpoint reports it.

    Frozen like the other records, but a ``NamedTuple``: the bridge builds
    one every time the endpoint has telemetry due, and a frozen dataclass of
    this many fields costs about 4 us to build here, a named tuple under 1
    (the endpoint's whole budget is a few microseconds per cycle). Built and
    read by name only.

    Attributes
    ----------
    armed
        Drives armed (HEARTBEAT SAFETY_ARMED).
    mode
        ArduRover custom-mode number (:data:`MODE_HOLD`, ...).
    booting, failsafe, estop
        System state: BOOT while booting; EMERGENCY in an e-stop; CRITICAL in
        a failsafe; otherwise ACTIVE when armed, STANDBY when not.
    x1_m, x2_m, theta_rad
        Estimated pose (north, east, heading from north towards east).
    speed_mps, yaw_rate_radps
        Forward speed ``u1`` and turn rate ``u2``.
    cross_track_error_m, law_error
        Cross-track error and the active law's tracking error (e1 of the law
        in use), ``None`` when not tracking.
    reference_heading_rad
        Heading of the reference at this step, ``None`` when not tracking.
    target_x1_m, target_x2_m
        The waypoint being approached, ``None`` when there is none.
    wheel_distance_m
        Cumulative distance travelled by each wheel (left, right).
    battery_voltage_v, battery_current_a
        From the drives' bus readings, ``None`` when unknown.
    mission_index
        Index into the uploaded waypoint list of the waypoint being
        approached (or to be approached when AUTO starts), ``None`` when
        there is no mission.
    mission_reached_index
        Highest waypoint index reached so far in the running mission.
    events
        Events of this cycle, sent as STATUSTEXT (rate-limited).
    prearm_ok
        The pre-arm checks pass now (SYS_STATUS PREARM_CHECK health bit, what
        MAVSDK's ``is_armable`` reads); ``None`` when not known.
    estimator
        The fusion's health (``[localisation]`` on), ``None`` without fusion.
    """

    armed: bool = False
    mode: int = MODE_HOLD
    booting: bool = False
    failsafe: bool = False
    estop: bool = False
    x1_m: float = 0.0
    x2_m: float = 0.0
    theta_rad: float = 0.0
    speed_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    cross_track_error_m: float | None = None
    law_error: float | None = None
    reference_heading_rad: float | None = None
    target_x1_m: float | None = None
    target_x2_m: float | None = None
    wheel_distance_m: tuple[float, float] = (0.0, 0.0)
    battery_voltage_v: float | None = None
    battery_current_a: float | None = None
    mission_index: int | None = None
    mission_reached_index: int | None = None
    events: tuple[StatusEvent, ...] = ()
    prearm_ok: bool | None = None
    estimator: EstimatorHealth | None = None


class ExternalPose(NamedTuple):
    """An external pose as a link received it (ODOMETRY, VISION_POSITION_ESTIMATE), in the paper's frame.

    Decoded by :mod:`link.mavlink.pose_handlers`: the message's frame is
    converted (``x1`` north, ``x2`` east, ``theta`` from north towards east),
    its clock is not (that is the runtime pose source's, which knows how the
    source's clock relates to the robot's).

    Attributes
    ----------
    received_s
        Loop time of receipt.
    time_usec
        The source's stamp (its own clock), 0: none.
    x1_m, x2_m, theta_rad
        The pose; ``theta_rad`` ``None`` when the message carries no heading.
    var_x1_m2, cov_x1x2_m2, var_x2_m2, var_theta_rad2
        The covariance; NaN: unknown (the fusion then takes its configured one).
    reset_counter
        The source's frame number (MAVLink's ``reset_counter``; it changes when
        the source restarts in a new frame).
    quality
        ODOMETRY's 0..100 quality (0 unknown); 0 for VISION_POSITION_ESTIMATE.
    source
        ``(system id, component id)`` of the sender.
    """

    received_s: float
    time_usec: int
    x1_m: float
    x2_m: float
    theta_rad: float | None
    var_x1_m2: float
    cov_x1x2_m2: float
    var_x2_m2: float
    var_theta_rad2: float
    reset_counter: int
    quality: int
    source: tuple[int, int]


# --- requests that need an answer (complete_command) ----------------------


@dataclass(frozen=True, slots=True)
class ArmDisarm:
    """Arm (through the drive-arming sequence) or disarm.

    ``force`` is MAV_CMD_COMPONENT_ARM_DISARM's param2 = 21196 (ArduPilot's
    2989 is not taken as force).
    """

    token: int
    arm: bool
    force: bool = False


@dataclass(frozen=True, slots=True)
class SetMode:
    """Switch to ArduRover custom mode ``mode`` (one the loop offers)."""

    token: int
    mode: int


@dataclass(frozen=True, slots=True)
class MissionStart:
    """Start the uploaded mission in AUTO at waypoint ``first_index``.

    ``first_index`` is ``None`` for "from the current item" (MISSION_START
    param1 = 0, ArduPilot's meaning: after a set-current the mission runs
    from there); ``last_index`` is ``None`` for "to the end".
    """

    token: int
    first_index: int | None = None
    last_index: int | None = None


@dataclass(frozen=True, slots=True)
class MissionSetCurrent:
    """Make waypoint ``index`` of the uploaded mission the current one."""

    token: int
    index: int


@dataclass(frozen=True, slots=True)
class Estop:
    """Emergency stop (MAV_CMD_DO_FLIGHTTERMINATION, param1 >= 0.5)."""

    token: int


@dataclass(frozen=True, slots=True)
class EstopReset:
    """Release a latched e-stop (MAV_CMD_DO_FLIGHTTERMINATION, param1 < 0.5)."""

    token: int


# --- notifications (no answer expected) -------------------------------------


@dataclass(frozen=True, slots=True)
class GuidedSetpoint:
    """A GUIDED setpoint, already converted to the paper's world frame.

    Accepted only while armed in GUIDED. Either ``position_m`` is set (drive
    to that point; position wins over velocity, as in ArduPilot Rover) or
    ``speed_mps`` is (forward speed, with ``yaw_rate_radps`` or
    ``heading_rad`` when given). ``received_s`` is the loop time at receipt;
    the supervisor's guided timeout runs from it.
    """

    received_s: float
    position_m: tuple[float, float] | None = None
    speed_mps: float | None = None
    yaw_rate_radps: float | None = None
    heading_rad: float | None = None


@dataclass(frozen=True, slots=True)
class MissionUploaded:
    """A mission upload completed (already acknowledged to the ground station).

    ``waypoints`` are ``(x1_m, x2_m)`` points, mission items 1..n (item 0 is
    home and is not part of the path). An empty tuple means the mission was
    cleared.
    """

    waypoints: tuple[tuple[float, float], ...]


CommandRequest = ArmDisarm | SetMode | MissionStart | MissionSetCurrent | Estop | EstopReset
GcsRequest = CommandRequest | GuidedSetpoint | MissionUploaded
