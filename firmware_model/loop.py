"""The body of the fixed-step firmware loop: one call per control period.

The phases run in one fixed order every cycle (as PX4's ``Run()``):

1. take the newest inputs (drive feedback, operator requests), given by the
   caller, never waited for;
2. estimate: encoder odometry by exact arcs, from the newest encoder sample
   (:mod:`firmware_model.estimate`);
3. check staleness, finiteness, drive state: the supervisor
   (:mod:`firmware_model.supervisor`) decides state, drive action, motion;
4. reference: the step index advances by the number of periods elapsed
   while AUTO, so an overrun never replays the reference;
5. control law: the configured tracking controller (the paper's by default)
   on the AUTO reference, or in GUIDED the ground station's setpoint
   (:mod:`firmware_model.guided`);
6. limits: wheel speed and acceleration, curvature kept; the controller is
   told what was applied (the dynamic extension's ``xi2``);
7. wheel commands: the controller's (FOLLOW), a ramp to zero (HOLD,
   FAILSAFE), zero or none;
8. one frozen :class:`~firmware_model.status.StatusRecord` for the log.

Each phase after the first is one method of :class:`FirmwareLoop` or one component it holds (``estimate``,
``_supervise``, ``_track`` for 4.-6. with the ``guided_follower``, ``_command``, ``_status_record``); what
lives across cycles is in their named attributes. Time arrives as an argument (``now_s``): the same code
runs in lockstep simulated time and on the monotonic clock. Nothing here does I/O.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

from firmware_model.controller_api import TrackingController, adopt_reference, fits, make_controller, take_over
from firmware_model.controller_config import ControllerConfig
from firmware_model.estimate import EncoderEstimate, newest_encoder_time
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.fusion.config import LocalisationConfig
from firmware_model.fusion.filter import Geometry, PoseMeasurement
from firmware_model.fusion.gyro import YawRateSample
from firmware_model.guided import GuidedCommand, GuidedFollower
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.lag import LagCompensator
from firmware_model.latency import EstimatorConfig
from firmware_model.missions import Mission
from firmware_model.odometry import EncoderOdometry
from firmware_model.records import fast_init
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.status import StatusRecord
from firmware_model.supervisor import Supervisor
from firmware_model.supervisor_io import (
    CycleInputs,
    DriveAction,
    Event,
    Motion,
    State,
    SupervisorInput,
    SupervisorOutput,
)
from firmware_model.supervisor_motion import wheel_command
from firmware_model.switch_in import (
    PlannedMission,
    Reconfiguration,
    build_reconfiguration,
    plan_mission,
    prepare_mission,
)

_NAN = math.nan
Pose = tuple[float, float, float]


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class LoopInputs(CycleInputs):
    """Everything one cycle reads, taken without blocking by the caller.

    The fields of :class:`~firmware_model.supervisor_io.CycleInputs` (declared
    there once, shared with the supervisor's input), then ``guided``::

        LoopInputs(now_s, drives, consecutive_overruns=0, gcs_heartbeat_time_s=None,
                   guided_setpoint_time_s=None, requests=NO_REQUESTS, guided=None)

    Attributes
    ----------
    guided
        The newest GUIDED setpoint, ``None`` if none.
    external_poses
        The external poses (motion capture, visual odometry, GPS) that
        arrived since the last cycle, stamped on the robot's clock; fused when
        ``[localisation]`` is on, else ignored.
    yaw_rates
        The yaw-rate gyro's samples that arrived since the last cycle (robot
        clock); fused when ``[localisation] gyro`` is on, else ignored.
    """

    guided: GuidedCommand | None = None
    external_poses: tuple[PoseMeasurement, ...] = ()
    yaw_rates: tuple[YawRateSample, ...] = ()


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class LoopOutputs:
    """What the caller must do after the cycle: drive action, wheel command."""

    drive_action: DriveAction
    wheel_cmd_radps: tuple[float, float] | None
    status: StatusRecord
    events: tuple[Event, ...]


class _Tracking(NamedTuple):
    """What the track phase hands to the command and status phases, for one cycle.

    Frozen like the other records, but a ``NamedTuple``: it is built every following cycle, and a frozen
    dataclass's ``__init__`` costs about four times as much (1.3 vs 0.3 us here). Read by name only.

    ``law`` is ``"none"`` when nothing was tracked (:data:`_NOT_TRACKING`). ``ref_k`` is the reference step
    tracked (-1: not the AUTO reference); ``wheel_cmd_radps`` the controller's limited (left, right)
    command, used only in FOLLOW; ``u1_mps``, ``u2_radps`` its body speeds.
    """

    law: str
    ref_k: int
    ref_pose: Pose
    e1_full: float
    e2_full: float
    e1_comp: float
    u1_mps: float
    u2_radps: float
    wheel_cmd_radps: tuple[float, float]
    demanded_peak_radps: float
    saturated: bool
    fallback: bool


_NO_POSE: Pose = (_NAN, _NAN, _NAN)
#: The track phase's result when nothing follows (shared: no allocation while idle).
_NOT_TRACKING = _Tracking("none", -1, _NO_POSE, 0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, False, False)


class FirmwareLoop:
    """The firmware's fixed-step loop body.

    Parameters
    ----------
    robot, controller_cfg, failsafe_cfg
        Configuration sections.
    reference
        The reference followed in AUTO (step 0 = the cycle AUTO is entered).
    start_pose
        The pose odometry starts from ``(x1_m, x2_m, theta_rad)``.
    estimator_cfg
        The ``[estimator]`` section (:mod:`firmware_model.latency`):
        sample-to-actuation delay compensation (disabled: the controller
        gets the odometry pose at the sample) and ``reorigin_silence_s``,
        the drive silence after which the next encoder sample is a new
        odometry origin.
    scenario_cfg
        The ``[scenario]`` section: missions and GUIDED position targets are
        driven at its ``speed_mps`` with corners of ``corner_radius_m``.
    localisation_cfg, geometry
        The ``[localisation]`` section (default: off, the odometry alone) and
        the geometry the fusion starts from (a calibration; ``None``: the
        ``[robot]`` section's).

    Notes
    -----
    The first time AUTO is entered (and after a new or restarted mission) the
    reference starts at step 0; re-entering AUTO after a stop (HOLD, a
    failsafe, a re-arm) resumes it at the step the robot had tracked when it
    stopped. Each time, the controller is reset from the estimated pose at rest.
    When the reference's last step has been tracked, :attr:`reference_done`
    becomes true and the loop holds (decelerates to zero) from then on; so it
    does when a re-timed reference reaches three times its nominal length
    first, and :attr:`reference_time_capped` says so.
    """

    def __init__(self, robot: RobotConfig, controller_cfg: ControllerConfig,
                 failsafe_cfg: FailsafeConfig, reference: Reference,
                 start_pose: tuple[float, float, float], *,
                 estimator_cfg: EstimatorConfig, scenario_cfg: ScenarioConfig,
                 localisation_cfg: LocalisationConfig | None = None, geometry: Geometry | None = None) -> None:
        self.robot = robot
        self.period_s = controller_cfg.period_s
        self.reference = reference
        lag = estimator_cfg.actuator_lag_s
        self.lag = LagCompensator(lag, controller_cfg.period_s) if lag is not None else None
        self.controller: TrackingController = make_controller(controller_cfg, robot)
        self.supervisor = Supervisor(failsafe_cfg)
        self.limiter = WheelLimiter.from_robot(robot)
        #: The estimate phase (encoder odometry, its re-origins, the fusion, the delay predicted).
        self.estimate = EncoderEstimate(robot, start_pose, estimator_cfg, self.period_s, localisation_cfg, geometry)
        #: GUIDED: the follower of a ground station's setpoint.
        self.guided_follower = GuidedFollower(period_s=self.period_s, cruise_speed_mps=scenario_cfg.speed_mps,
                                              corner_radius_m=scenario_cfg.corner_radius_m)
        self._stop_decel = (failsafe_cfg.stop_decel_radps2 if failsafe_cfg.stop_decel_radps2 is not None
                            else robot.max_wheel_accel_radps2)
        self.cruise_speed_mps = scenario_cfg.speed_mps
        self.corner_radius_m = scenario_cfg.corner_radius_m
        # Across cycles, the loop: cycle count, previous time, state and wheel command.
        self._k = 0
        self._prev_now: float | None = None
        self._prev_state = State.DISARMED
        self._prev_cmd = (0.0, 0.0)
        # Across cycles, the track phase in AUTO: where on the reference, whether it is done.
        self._ref_k = -1
        self._tracked_prev = 0.0
        self._restart_path = True
        self.reference_done = False
        #: The reference ended at its time cap (3x its nominal length, re-timed) before its last step.
        self.reference_time_capped = False
        self.saturated_steps = 0
        self.auto_steps = 0
        #: A mission is being planned (off the cycle): AUTO holds still until it is installed.
        self.mission_pending = False
        self.mission: Mission | None = None

    def step(self, inp: LoopInputs) -> LoopOutputs:
        """Run one cycle at time ``inp.now_s``; never raises on bad data.

        The phases of the module docstring, in this order: :attr:`estimate`
        (:meth:`~firmware_model.estimate.EncoderEstimate.step`), :meth:`_supervise`,
        :meth:`_track` (reference, control law, limits; in GUIDED :attr:`guided_follower`),
        :meth:`_command`, :meth:`_status_record`. What lives
        across cycles is in attributes; what passes between phases within
        the cycle is in arguments (the track phase's is one :class:`_Tracking`).
        """
        # 1. the newest inputs are in inp; the newest encoder sample both wheels have:
        now = inp.now_s
        dt = self.period_s if self._prev_now is None else now - self._prev_now
        self._prev_now = now
        enc_t = newest_encoder_time(*inp.drives)
        # 2. estimate (the pose the controller gets).
        pose = self.estimate.step(inp.drives, enc_t, now, dt, self._prev_cmd, self.robot, inp.external_poses,
                                  inp.yaw_rates)
        sup = self._supervise(inp)
        # GUIDED follows the setpoint only while the supervisor says so (fresh, newer than the mode).
        track = self._track(sup.state, inp.guided if sup.motion is Motion.FOLLOW else None, pose, dt)
        self._prev_state = sup.state
        cmd = self._command(sup, track, dt)
        status = self._status_record(now, sup.state, pose, track, cmd, enc_t)
        self._k += 1
        return LoopOutputs(sup.drive_action, cmd, status, sup.events)

    # -- the phases, in cycle order ----------------------------------------------

    def _supervise(self, inp: LoopInputs) -> SupervisorOutput:
        """3. Supervisor: staleness, drive state, failsafes, operator requests."""
        guided = inp.guided
        pose_time_s, rejecting_since_s = self.estimate.pose_watch()
        return self.supervisor.step(SupervisorInput(
            inp.now_s, inp.drives, inp.consecutive_overruns, inp.gcs_heartbeat_time_s,
            inp.guided_setpoint_time_s, inp.requests, self._prev_cmd,
            guided is not None and guided.position_m is not None, pose_time_s, rejecting_since_s))

    def _track(self, state: State, guided: GuidedCommand | None, pose: Pose, dt: float) -> _Tracking:
        """4.-6. Reference, control law and limits, only while following (AUTO, GUIDED)."""
        if state is State.GUIDED and guided is not None:
            g = self.guided_follower.step(guided, pose, dt, controller=self.controller, limiter=self.limiter,
                                          robot=self.robot, prev_cmd=self._prev_cmd,
                                          stop_decel_radps2=self._stop_decel)
            u1, u2 = wheels_to_body(*g.wheel_cmd_radps, self.robot)
            # Tracked step -1: not the AUTO reference, so no AUTO tracking figures.
            return _Tracking(g.law, -1, g.ref_pose, 0.0, 0.0, 0.0, u1, u2, g.wheel_cmd_radps,
                             g.demanded_peak_radps, g.saturated, False)
        self.guided_follower.idle()  # out of GUIDED (or no setpoint): a later target is new
        if state is State.AUTO and not self.reference_done and not self.mission_pending:
            return self._track_reference(pose, dt)
        return _NOT_TRACKING

    def _track_reference(self, pose: Pose, dt: float) -> _Tracking:
        """4.-6. in AUTO: the reference step, the controller's command, the wheel limits."""
        x1, x2, th = pose
        # 4. reference: the step advances by the periods elapsed (an overrun never replays it).
        if self._prev_state is not State.AUTO:
            # Entering AUTO: a new path starts at step 0; an unfinished one
            # resumes where the robot was on it when it stopped (the
            # tracked, possibly re-timed, step), from rest.
            if self._restart_path:
                self._ref_k, self._tracked_prev = 0, 0.0
                self._restart_path = False
            else:
                self._ref_k = int(self._tracked_prev)
            self.controller.reset(x1, x2, th)
            self.limiter.reset(*self._prev_cmd)
        else:
            self._ref_k += max(1, round(dt / self.period_s))
        ref = self.reference
        # The reference ends when its own (possibly re-timed) clock has
        # reached its end, so a slowed reference is still driven to its end
        # (a mission to its last waypoint), at most 3x its nominal time.
        if self._tracked_prev >= ref.n_steps or self._ref_k >= 3 * ref.n_steps:
            self.reference_done = True
            self.reference_time_capped = self._tracked_prev < ref.n_steps
            return _NOT_TRACKING
        # 5. control law.
        out = self.controller.step(self._ref_k, x1, x2, th, ref)
        # 6. limits; the controller is told what was applied.
        wl, wr = body_to_wheels(out.u1_mps, out.u2_radps, self.robot)
        lag = self.lag
        if lag is not None:  # what is sent makes the period's mean speed the law's (firmware_model.lag)
            wl, wr = lag.command(wl, wr)
        lim = self.limiter.limit(wl, wr, dt)
        if lag is None:
            u1, u2 = wheels_to_body(lim.left_radps, lim.right_radps, self.robot)
        else:
            u1, u2 = wheels_to_body(*lag.mean(lim.left_radps, lim.right_radps), self.robot)
        self.controller.applied(u1, u2)
        # The reference this step stood for: with time scaling the
        # path's pose at the controller's (slower) clock, not step k's.
        ref_pose = ref.pose(self._ref_k) if out.reference_pose is None else out.reference_pose
        step = out.reference_step
        self._tracked_prev = step if step is not None else self._ref_k
        self.auto_steps += 1
        self.saturated_steps += lim.saturated
        return _Tracking(out.law, self._ref_k if step is None else int(step), ref_pose,
                         out.e1_full, out.e2_full, out.e1_comp, u1, u2, (lim.left_radps, lim.right_radps),
                         max(abs(wl), abs(wr)), lim.saturated, out.fallback)

    def _command(self, sup: SupervisorOutput, track: _Tracking, dt: float) -> tuple[float, float] | None:
        """7. Wheel commands: the controller's (FOLLOW), a ramp to zero (HOLD, FAILSAFE), zero or none."""
        if (self.reference_done or self.mission_pending) and sup.state is State.AUTO:
            # The path is done, or the mission to follow is still being planned: hold in place
            # (ramp to zero) without leaving AUTO.
            sup = SupervisorOutput(sup.state, sup.drive_action, Motion.DECELERATE, sup.triggers, sup.events)
        cmd = wheel_command(sup, track.wheel_cmd_radps, self._prev_cmd, dt, self._stop_decel)
        self._prev_cmd = (0.0, 0.0) if cmd is None else cmd
        if self.lag is not None:
            self.lag.advance(*self._prev_cmd)
        return cmd

    def _status_record(self, now: float, state: State, pose: Pose, track: _Tracking,
                cmd: tuple[float, float] | None, enc_t: float | None) -> StatusRecord:
        """8. The frozen status record of this cycle.

        ``u1_mps``, ``u2_radps``: the limited command tracked, or (nothing
        tracked) the body speeds of the wheel command streamed;
        ``sensor_age_s``: the age of the encoder sample at ``enc_t`` (NaN: none yet).
        """
        u1, u2 = track.u1_mps, track.u2_radps
        if cmd is None:
            cmd_l = cmd_r = _NAN
        else:
            cmd_l, cmd_r = cmd
            if track.law == "none":
                u1, u2 = wheels_to_body(cmd_l, cmd_r, self.robot)
        x1, x2, th = pose
        ref_pose = track.ref_pose
        sensor_age = _NAN if enc_t is None else now - enc_t
        est = self.estimate
        o1, o2, oth = est.odometry.pose
        if est.fusion is None:  # nothing fused: no uncertainty, no learnt geometry (NaN)
            sigma_pos = sigma_th = r_left = r_right = track_width = _NAN
        else:
            sigma_pos, sigma_th = est.uncertainty()
            g = est.fusion.geometry
            r_left, r_right, track_width = g.wheel_radius_left_m, g.wheel_radius_right_m, g.track_width_m
        return StatusRecord(
            self._k, now, state, track.law, track.ref_k, x1, x2, th, ref_pose[0], ref_pose[1], ref_pose[2],
            track.e1_full, track.e2_full, track.e1_comp, u1, u2, cmd_l, cmd_r, track.demanded_peak_radps,
            track.saturated, track.fallback, sensor_age, o1, o2, oth, sigma_pos, sigma_th, r_left, r_right,
            track_width)

    # -- missions and parameters, applied between two cycles ----------------------

    @property
    def cycles(self) -> int:
        """Cycles run so far."""
        return self._k

    @property
    def odometry(self) -> EncoderOdometry:
        """The encoder odometry (its ``pose``: the estimate at the newest encoder sample)."""
        return self.estimate.odometry

    @property
    def odometry_reorigins(self) -> int:
        """Encoder samples taken as a new odometry origin so far (a drive's silence, an implausible jump)."""
        return self.estimate.reorigins

    @property
    def has_mission(self) -> bool:
        """A mission was uploaded (and not cleared)."""
        return self.mission is not None

    def mission_job(self, waypoints: tuple[tuple[float, float], ...], *,
                    start_xy: tuple[float, float] | None = None) -> Callable[[], PlannedMission | str]:
        """Planning the mission through ``waypoints`` from ``start_xy`` (default: the robot's position), as
        a call that may run beside the loop (it holds what it needs, taken now, between two cycles); it
        returns the :class:`PlannedMission`, prepared for this controller, or why not. Slow: a caller with a
        deadline runs it off the cycle (``link.runtime.planner``), then :meth:`install_mission`."""
        x1, x2 = start_xy if start_xy is not None else self.estimate.pose[:2]
        return functools.partial(plan_mission, waypoints, (x1, x2), speed_mps=self.cruise_speed_mps,
                                 corner_radius_m=self.corner_radius_m, period_s=self.period_s,
                                 controller=self.controller)

    def preparation_job(self, mission: Mission) -> Callable[[], PlannedMission]:
        """:meth:`mission_job` for a mission planned already, whose controller was replaced meanwhile."""
        return functools.partial(prepare_mission, mission, self.controller)

    def expect_mission(self) -> None:
        """A mission is being planned: AUTO holds the robot still (never drives the old reference) until
        :meth:`install_mission` or :meth:`mission_refused`."""
        self.mission_pending = True

    def mission_refused(self) -> None:
        """The mission being planned could not be built: AUTO follows what it had."""
        self.mission_pending = False

    def fits(self, planned: PlannedMission) -> bool:
        """Whether ``planned`` was prepared for the controller in use (else: :meth:`preparation_job`)."""
        return fits(self.controller, planned.prepared)

    def install_mission(self, planned: PlannedMission | None) -> None:
        """Follow ``planned`` in AUTO (``None`` clears it) at O(1), between two cycles.

        In AUTO the new path starts at once, at its step 0 (from where the robot is: a path planned a moment
        ago is joined like any other). The controller adopts what was prepared for it (if it no longer
        :meth:`fits`, it derives it at its first step, in the cycle)."""
        self.mission_pending = False
        if planned is None:
            self.mission = None
            return
        self.mission = mission = planned.mission
        self.reference = mission.reference
        adopt_reference(self.controller, planned.prepared)
        self.reference_done = False
        self.reference_time_capped = False
        # Nothing of the new path is tracked yet: the old path's steps must not read as its progress.
        self._ref_k, self._tracked_prev = -1, 0.0
        self._prev_state = State.DISARMED
        self._restart_path = True  # the next AUTO cycle starts the path at step 0

    def set_mission(self, waypoints: tuple[tuple[float, float], ...]) -> str | None:
        """Plan and install at once (:meth:`mission_job`, :meth:`install_mission`); ``()`` clears. Returns
        why the mission cannot be built (the previous reference is kept), else ``None``."""
        planned = self.mission_job(waypoints)() if waypoints else None
        if isinstance(planned, str):
            return planned
        self.install_mission(planned)
        return None

    @property
    def mission_index(self) -> int | None:
        """Waypoint being approached in a running mission (None otherwise)."""
        if self.mission is None or self._ref_k < 0 or self.reference is not self.mission.reference:
            return None
        return self.mission.current_index(int(self._tracked_prev))

    @property
    def mission_reached_index(self) -> int | None:
        """Highest waypoint reached in the running mission (None otherwise): judged by the tracked step (the
        controller's, re-timed when the path is slowed), not the reference clock, which runs ahead of the
        robot whenever time scaling slows it."""
        if self.mission is None or self._ref_k < 0 or self.reference is not self.mission.reference:
            return None
        return self.mission.reached_index(int(self._tracked_prev))

    def reconfiguration_job(self, sections: Mapping[str, object]) -> Callable[[], Reconfiguration]:
        """Building the parts of new ``robot`` / ``controller`` / ``failsafe`` sections, as a call that may
        run beside the loop (it holds what it needs, taken now: call between two cycles); the result goes
        to :meth:`switch_in` (:func:`~firmware_model.switch_in.build_reconfiguration`)."""
        return functools.partial(build_reconfiguration, sections, robot=self.robot, period_s=self.period_s,
                                 controller=self.controller, reference=self.reference)

    def switch_in(self, new: Reconfiguration) -> bool:
        """Install new sections' parts between cycles at O(1); ``False`` (nothing changed) when built for
        another reference than the one followed now (build them again).

        New gains take effect at once: the new controller takes over the old one's running state
        (:class:`~firmware_model.controller_api.TakesOver`: its clock, plan, dynamic extension), or else
        starts from rest at the pose; the wheel limiter keeps its last output; the period cannot change.
        """
        if not new.fits(self.reference):
            return False
        if new.robot is not None:
            self.robot = new.robot
            prev = self.limiter.previous
            self.limiter = WheelLimiter.from_robot(new.robot)
            self.limiter.reset(*prev)
        if new.controller is not None:
            if not take_over(new.controller, self.controller):
                new.controller.reset(*self.estimate.pose)
            self.controller = new.controller
        fs = new.failsafe
        if fs is not None:
            self.supervisor.reconfigure(fs)
            self._stop_decel = (fs.stop_decel_radps2 if fs.stop_decel_radps2 is not None
                                else self.robot.max_wheel_accel_radps2)
        return True

    def reconfigure(self, sections: Mapping[str, object]) -> None:
        """Build and install new sections at once (:meth:`reconfiguration_job`, :meth:`switch_in`)."""
        self.switch_in(self.reconfiguration_job(sections)())
