"""The body of the fixed-step firmware loop: one call per control period.

The phases run in one fixed order every cycle (as PX4's ``Run()``):

1. take the newest inputs (drive feedback, operator requests), given by the
   caller, never waited for;
2. estimate: encoder odometry by exact arcs, from the newest encoder sample;
3. check staleness, finiteness, drive state: the supervisor
   (:mod:`firmware_model.supervisor`) decides state, drive action, motion;
4. reference: the step index advances by the number of periods elapsed
   while AUTO, so an overrun never replays the reference;
5. control law: the configured tracking controller (the paper's by default);
6. limits: wheel speed and acceleration, curvature kept; the controller is
   told what was applied (the dynamic extension's ``xi2``);
7. wheel commands: the controller's (FOLLOW), a ramp to zero (HOLD,
   FAILSAFE), zero or none;
8. one frozen :class:`StatusRecord` for the log.

Time arrives as an argument (``now_s``): the same code runs in lockstep
simulated time and on the monotonic clock. Nothing here does I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_model.controller_api import TrackingController, make_controller
from firmware_model.feedback import DriveFeedback
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.latency import EstimatorConfig, LatencyCompensator
from firmware_model.odometry import EncoderOdometry
from firmware_model.params import ControllerConfig, RobotConfig
from firmware_model.reference import Reference
from firmware_model.supervisor import (
    NO_REQUESTS,
    DriveAction,
    Event,
    Motion,
    OperatorRequests,
    State,
    Supervisor,
    SupervisorInput,
    SupervisorOutput,
    wheel_command,
)
from firmware_model.supervisor_params import FailsafeConfig

_NAN = math.nan


@dataclass(frozen=True, slots=True)
class LoopInputs:
    """Everything one cycle reads, taken without blocking by the caller."""

    now_s: float
    drives: tuple[DriveFeedback, DriveFeedback]
    consecutive_overruns: int = 0
    gcs_heartbeat_time_s: float | None = None
    guided_setpoint_time_s: float | None = None
    requests: OperatorRequests = NO_REQUESTS


@dataclass(frozen=True, slots=True)
class StatusRecord:
    """The frozen state of one cycle, for the trace, telemetry and report.

    ``ref_k`` is the reference step tracked this cycle (-1 before AUTO);
    ``x1d_m`` ... are the reference at that step. ``wheel_*_cmd_radps`` is
    what was streamed (NaN when no setpoint was sent).
    """

    k: int
    t_s: float
    state: State
    law: str
    ref_k: int
    x1_est_m: float
    x2_est_m: float
    theta_est_rad: float
    x1d_m: float
    x2d_m: float
    thetad_rad: float
    e1_full: float
    e2_full: float
    e1_comp: float
    u1_mps: float
    u2_radps: float
    wheel_left_cmd_radps: float
    wheel_right_cmd_radps: float
    demanded_peak_radps: float
    saturated: bool
    fallback: bool
    sensor_age_s: float


@dataclass(frozen=True, slots=True)
class LoopOutputs:
    """What the caller must do after the cycle: drive action, wheel command."""

    drive_action: DriveAction
    wheel_cmd_radps: tuple[float, float] | None
    status: StatusRecord
    events: tuple[Event, ...]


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
        Sample-to-actuation delay compensation (``[estimator]``,
        :mod:`firmware_model.latency`); ``None`` or disabled: the controller
        gets the odometry pose at the sample.

    Notes
    -----
    The reference restarts at step 0 each time AUTO is entered from another
    state, and the controller is reset then from the estimated pose at rest.
    When the reference's last step has been tracked, :attr:`reference_done`
    becomes true and the loop holds (decelerates to zero) from then on.
    """

    def __init__(self, robot: RobotConfig, controller_cfg: ControllerConfig,
                 failsafe_cfg: FailsafeConfig, reference: Reference,
                 start_pose: tuple[float, float, float], *,
                 estimator_cfg: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.period_s = controller_cfg.period_s
        self.reference = reference
        self.controller: TrackingController = make_controller(controller_cfg, robot)
        self.supervisor = Supervisor(failsafe_cfg)
        self.limiter = WheelLimiter.from_robot(robot)
        self.odometry = EncoderOdometry(robot.wheel_radius_m, robot.track_width_m)
        self.odometry.reset(*start_pose)
        self.latency = (LatencyCompensator(estimator_cfg, self.period_s)
                        if estimator_cfg is not None and estimator_cfg.enabled else None)
        self._last_encoder_time: float | None = None
        self._k = 0
        self._ref_k = -1
        self._prev_now: float | None = None
        self._prev_cmd = (0.0, 0.0)
        self._prev_state = State.DISARMED
        self.reference_done = False
        self.saturated_steps = 0
        self.auto_steps = 0

    def step(self, inp: LoopInputs) -> LoopOutputs:
        """Run one cycle at time ``inp.now_s``; never raises on bad data."""
        now = inp.now_s
        period = self.period_s
        dt = period if self._prev_now is None else now - self._prev_now
        self._prev_now = now
        left, right = inp.drives

        # 2. estimate: odometry from the newest encoder sample (both wheels).
        enc_t = _newest_encoder_time(left, right)
        if enc_t is not None and enc_t != self._last_encoder_time:
            self._last_encoder_time = enc_t
            self.odometry.update(left.wheel_angle_rad, right.wheel_angle_rad)
        x1, x2, th = self.odometry.pose
        sensor_age = _NAN if enc_t is None else now - enc_t
        if self.latency is not None:
            # Latency compensation: the pose when this cycle's command will act,
            # the commands in flight integrated with (6) from the sample.
            if self._k > 0:
                self.latency.note_command(now - dt, *wheels_to_body(*self._prev_cmd, self.robot))
            if enc_t is not None:
                x1, x2, th = self.latency.predict((x1, x2, th), enc_t, now)

        # 3. supervisor: staleness, drive state, failsafes, operator requests.
        sup = self.supervisor.step(SupervisorInput(
            now, inp.drives, inp.consecutive_overruns, inp.gcs_heartbeat_time_s,
            inp.guided_setpoint_time_s, inp.requests))
        state = sup.state

        # 4.-6. reference, control law and limits, only while following.
        law = "none"
        e1f = e2f = e1c = 0.0
        u1 = u2 = 0.0
        demanded = 0.0
        saturated = fallback = False
        ref_pose = (_NAN, _NAN, _NAN)
        controller_cmd = (0.0, 0.0)
        tracked_k = self._ref_k
        if state is State.AUTO and not self.reference_done:
            if self._prev_state is not State.AUTO:
                self._ref_k = 0
                self.controller.reset(x1, x2, th)
                self.limiter.reset(*self._prev_cmd)
            else:
                self._ref_k += max(1, round(dt / period))
            tracked_k = self._ref_k
            ref = self.reference
            if self._ref_k >= ref.n_steps:
                self.reference_done = True
            else:
                out = self.controller.step(self._ref_k, x1, x2, th, ref)
                law, fallback = out.law, out.fallback
                e1f, e2f, e1c = out.e1_full, out.e2_full, out.e1_comp
                wl, wr = body_to_wheels(out.u1_mps, out.u2_radps, self.robot)
                demanded = max(abs(wl), abs(wr))
                lim = self.limiter.limit(wl, wr, dt)
                saturated = lim.saturated
                controller_cmd = (lim.left_radps, lim.right_radps)
                u1, u2 = wheels_to_body(lim.left_radps, lim.right_radps, self.robot)
                self.controller.applied(u1, u2)
                # The reference this step stood for: with time scaling the
                # path's pose at the controller's (slower) clock, not step k's.
                ref_pose = ref.pose(self._ref_k) if out.reference_pose is None else out.reference_pose
                if out.reference_step is not None:
                    tracked_k = int(out.reference_step)
                self.auto_steps += 1
                self.saturated_steps += saturated
        if self.reference_done and state is State.AUTO:
            # The path is done: hold in place (ramp to zero) without leaving AUTO.
            sup = SupervisorOutput(state, sup.drive_action, Motion.DECELERATE, sup.triggers, sup.events)

        # 7. wheel commands.
        cmd = wheel_command(sup, controller_cmd, self._prev_cmd, dt, self.robot.max_wheel_accel_radps2)
        if cmd is None:
            self._prev_cmd = (0.0, 0.0)
            cmd_l = cmd_r = _NAN
        else:
            self._prev_cmd = cmd
            cmd_l, cmd_r = cmd
            if law == "none":
                u1, u2 = wheels_to_body(cmd_l, cmd_r, self.robot)
        self._prev_state = state

        # 8. the frozen status record.
        status = StatusRecord(
            self._k, now, state, law, tracked_k if law != "none" else -1,
            x1, x2, th, ref_pose[0], ref_pose[1], ref_pose[2], e1f, e2f, e1c, u1, u2,
            cmd_l, cmd_r, demanded, saturated, fallback, sensor_age)
        self._k += 1
        return LoopOutputs(sup.drive_action, cmd, status, sup.events)


def _newest_encoder_time(left: DriveFeedback, right: DriveFeedback) -> float | None:
    """Time of the newest encoder sample that both wheels have (the older of the two)."""
    tl, tr = left.encoder_time_s, right.encoder_time_s
    if tl is None or tr is None:
        return None
    return tl if tl < tr else tr
