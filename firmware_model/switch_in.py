"""What a ground station changes, built beside the loop and switched in between two cycles at O(1).

A mission (a new reference) or new configuration sections (new gains, new
wheel limits: a new controller) cost time that grows with the reference: the
mission's samples, and whatever the controller derives from a whole
reference before its first step on it
(:class:`~firmware_model.controller_api.PreparedReference`: time scaling's
rate caps, 0.24 s for a 160,000-step mission). None of that may happen in a
cycle with a deadline. So each change is two calls:

- a *build*, a pure function of values taken between two cycles
  (:func:`plan_mission`, :func:`build_reconfiguration`), which a caller with
  a deadline runs beside the loop (``link.runtime.offcycle``) and a lockstep
  run at once;
- a *switch-in* between two cycles (``FirmwareLoop.install_mission``,
  ``FirmwareLoop.switch_in``): attribute assignments, plus the controller's
  reset at the pose.

A build is made against a reference and a controller; if either has been
replaced by the time it is switched in, it no longer fits
(:meth:`Reconfiguration.fits`, :func:`~firmware_model.controller_api.fits`)
and the caller builds it again rather than let the next cycle derive it.
Nothing here does I/O or reads a clock.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from firmware_model.controller_api import (
    PreparedReference,
    TrackingController,
    adopt_reference,
    held_reference,
    make_controller,
    prepare_reference,
)
from firmware_model.controller_config import ControllerConfig
from firmware_model.errors import FirmwareModelError
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.missions import Mission, mission_reference
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig


@dataclass(frozen=True, slots=True, eq=False)
class PlannedMission:
    """A mission and what the loop's controller derives from its reference, ready to install.

    ``prepared`` is ``None`` for a controller that derives nothing.
    """

    mission: Mission
    prepared: PreparedReference | None


@dataclass(frozen=True, slots=True, eq=False)
class Reconfiguration:
    """New configuration sections and the controller built from them, ready to switch in.

    Attributes
    ----------
    robot, failsafe
        The new sections (``None``: not among the sections given).
    controller
        The controller of the new sections, holding what it derives from
        ``reference`` (``None``: no controller section, or a different period).
    reference
        The reference the controller was prepared for: the switch-in fits
        only while the loop still follows it.
    """

    robot: RobotConfig | None
    failsafe: FailsafeConfig | None
    controller: TrackingController | None
    reference: Reference

    def fits(self, reference: Reference) -> bool:
        """Whether it was built for the reference the loop follows now."""
        return self.reference is reference


def plan_mission(waypoints: tuple[tuple[float, float], ...], start_xy: tuple[float, float], *,
                 speed_mps: float, corner_radius_m: float, period_s: float,
                 controller: TrackingController) -> PlannedMission | str:
    """The mission through ``waypoints`` from ``start_xy``, prepared for ``controller``; or why not.

    Slow (it grows with the mission's length); reads only its arguments and
    the controller's settings, so it may run beside the loop.
    """
    try:
        mission = mission_reference(start_xy, waypoints, speed_mps=speed_mps, corner_radius_m=corner_radius_m,
                                    period_s=period_s)
    except FirmwareModelError as exc:
        return str(exc)
    return PlannedMission(mission, prepare_reference(controller, mission.reference))


def prepare_mission(mission: Mission, controller: TrackingController) -> PlannedMission:
    """``mission`` prepared for ``controller`` (O(n); reads only its settings, so it may run beside the loop)."""
    return PlannedMission(mission, prepare_reference(controller, mission.reference))


def build_reconfiguration(sections: Mapping[str, object], *, robot: RobotConfig, period_s: float,
                          controller: TrackingController, reference: Reference) -> Reconfiguration:
    """The parts of the new ``sections`` (``robot``, ``controller``, ``failsafe``), for ``reference``.

    ``robot`` is the loop's robot section now (used when ``sections`` has
    none); ``controller`` the loop's controller now: when the new one's
    settings derive the same from a reference (new gains, same limits), it
    takes the current one's derivation instead of making it again.

    Slow (a controller is built, and possibly prepared in O(n)); reads only
    its arguments, so it may run beside the loop.

    Raises
    ------
    ParameterError
        The new controller cannot be built (its own checks, beyond the sections').
    """
    new_robot = sections.get("robot")
    robot_now = new_robot if isinstance(new_robot, RobotConfig) else robot
    ctl = sections.get("controller")
    built: TrackingController | None = None
    if isinstance(ctl, ControllerConfig) and ctl.period_s == period_s:
        built = make_controller(ctl, robot_now)
        current = held_reference(controller)
        if not (current is not None and current.reference is reference and adopt_reference(built, current)):
            adopt_reference(built, prepare_reference(built, reference))
    fs = sections.get("failsafe")
    return Reconfiguration(new_robot if isinstance(new_robot, RobotConfig) else None,
                           fs if isinstance(fs, FailsafeConfig) else None, built, reference)
