"""What the ground station is told of the loop: the vehicle status and the cycle's STATUSTEXTs.

:class:`StatusBuilder` turns the last cycle's outputs and the drives'
feedback into the :class:`~link.mavlink.records.VehicleStatus` the endpoint
streams (built only when the endpoint has something to send);
:class:`CycleAnnouncer` says what the cycle brought: transitions and notices,
the path's end (once), a change of law.
"""

from __future__ import annotations

import math

from firmware_model.feedback import DriveFeedback
from firmware_model.loop import FirmwareLoop, LoopOutputs
from firmware_model.status import StatusRecord
from firmware_model.supervisor_io import ARMED_STATES, Mode, State, SupervisorInput
from firmware_model.supervisor_triggers import prearm_failures
from link.mavlink import MODE_AUTO, MODE_GUIDED, MODE_HOLD, Severity, StatusEvent, VehicleStatus
from link.mavlink.records import EstimatorHealth

#: Shortest time between two evaluations of the pre-arm checks for SYS_STATUS (s).
PREARM_REFRESH_S = 0.5
#: The test ratio's denominator without a gate: 4 sigma on the pose's three components.
_GATE_4_SIGMA = 16.0

MODE_OF_STATE = {State.AUTO: MODE_AUTO, State.GUIDED: MODE_GUIDED, State.HOLD: MODE_HOLD,
                 State.FAILSAFE: MODE_HOLD, State.ESTOP: MODE_HOLD}
MODE_NUMBERS = {Mode.HOLD: MODE_HOLD, Mode.AUTO: MODE_AUTO, Mode.GUIDED: MODE_GUIDED}


class StatusBuilder:
    """The :class:`VehicleStatus` of a cycle, for the loop ``loop``.

    Keeps what spans cycles: the wheel angles at the first encoder reading
    (WHEEL_DISTANCE counts from there) and the pre-arm verdict, refreshed
    at most every :data:`PREARM_REFRESH_S`.
    """

    def __init__(self, loop: FirmwareLoop) -> None:
        self.loop = loop
        self._angle0: tuple[float, float] | None = None
        self._prearm: bool | None = None
        self._prearm_time_s = -math.inf

    def build(self, out: LoopOutputs | None, drives: tuple[DriveFeedback, DriveFeedback],
              mission: tuple[int | None, int | None], gcs_heartbeat_time_s: float | None) -> VehicleStatus:
        """The status after cycle ``out`` (``None``: before the first), ``mission`` = (current, reached)."""
        if out is None:
            return VehicleStatus()
        st = out.status
        state = st.state
        left, right = drives
        if self._angle0 is None and left.encoder_time_s is not None and right.encoder_time_s is not None:
            self._angle0 = (left.wheel_angle_rad, right.wheel_angle_rad)
        r = self.loop.robot.wheel_radius_m
        a0 = self._angle0 or (left.wheel_angle_rad, right.wheel_angle_rad)
        mode = MODE_OF_STATE.get(state, MODE_NUMBERS[self.loop.supervisor.selected_mode])
        tracking = st.ref_k >= 0
        index, reached = mission
        return VehicleStatus(
            armed=state in ARMED_STATES, mode=mode, booting=False,
            failsafe=state is State.FAILSAFE, estop=state is State.ESTOP,
            x1_m=_finite(st.x1_est_m), x2_m=_finite(st.x2_est_m), theta_rad=_finite(st.theta_est_rad),
            speed_mps=_finite(st.u1_mps), yaw_rate_radps=_finite(st.u2_radps),
            cross_track_error_m=_lateral_error(st) if tracking else None,
            law_error=(st.e1_comp if st.law == "complementary" else st.e1_full) if tracking else None,
            reference_heading_rad=st.thetad_rad if tracking else None,
            target_x1_m=None, target_x2_m=None,
            wheel_distance_m=((left.wheel_angle_rad - a0[0]) * r, (right.wheel_angle_rad - a0[1]) * r),
            battery_voltage_v=_battery_voltage(left, right), battery_current_a=_sum_current(left, right),
            mission_index=index, mission_reached_index=reached,
            prearm_ok=self._prearm_ok(st.t_s, drives, gcs_heartbeat_time_s),
            estimator=self._estimator(st.t_s))

    def _estimator(self, t_s: float) -> EstimatorHealth | None:
        """The fusion's health (``None`` without fusion): EKF_STATUS_REPORT and SYS_STATUS's vision bit."""
        est = self.loop.estimate
        fusion = est.fusion
        if fusion is None:
            return None
        sigma_pos, sigma_th = est.uncertainty()
        gate = est.localisation.gate_chi2
        nis = est.last_nis
        ratio = math.sqrt(nis / (gate if gate is not None else _GATE_4_SIGMA)) if nis >= 0.0 else 0.0
        timeout = self.loop.supervisor.config.pose_timeout_s
        last = fusion.last_fused_s
        absolute = last is not None and (timeout is None or t_s - last <= timeout + est.localisation.horizon_s)
        return EstimatorHealth(sigma_pos, sigma_th, ratio, absolute, est.rejecting_since_s is not None)

    def _prearm_ok(self, t_s: float, drives: tuple[DriveFeedback, DriveFeedback],
                   gcs_heartbeat_time_s: float | None) -> bool:
        """The pre-arm checks as they stand (SYS_STATUS PREARM_CHECK), refreshed at most every 0.5 s."""
        if t_s - self._prearm_time_s >= PREARM_REFRESH_S or self._prearm is None:
            pose_time_s, rejecting_since_s = self.loop.estimate.pose_watch()
            probe = SupervisorInput(t_s, drives, 0, gcs_heartbeat_time_s, pose_time_s=pose_time_s,
                                    pose_rejecting_since_s=rejecting_since_s)
            self._prearm = not prearm_failures(self.loop.supervisor.config, probe)
            self._prearm_time_s = t_s
        return self._prearm


class CycleAnnouncer:
    """The cycle's STATUSTEXTs: transitions and notices, the path's end (once), a change of law."""

    def __init__(self, loop: FirmwareLoop) -> None:
        self.loop = loop
        self._done_said = False
        self._last_law = "none"

    def _done(self, out: LoopOutputs) -> bool:
        return self.loop.reference_done and out.status.state is State.AUTO

    def due(self, out: LoopOutputs) -> bool:
        """Cycle ``out`` has something to say (most cycles: nothing)."""
        return bool(out.events) or self._done(out) != self._done_said or out.status.law != self._last_law

    def events(self, out: LoopOutputs) -> list[StatusEvent]:
        """What cycle ``out`` says; the path's end and the law are remembered, so each is said once."""
        st = out.status
        events = [StatusEvent(e.reason, Severity.WARNING if e.to_state in (State.FAILSAFE, State.ESTOP)
                              or "timed out" in e.reason else Severity.INFO) for e in out.events]
        done = self._done(out)
        if done and not self._done_said:
            what = "mission" if self.loop.has_mission else "path"
            events.append(StatusEvent(f"{what} stopped at its time cap (3x its nominal time), not complete",
                                      Severity.WARNING) if self.loop.reference_time_capped
                          else StatusEvent(f"{what} complete", Severity.INFO))
        self._done_said = done
        if st.law != self._last_law and st.law != "none":
            events.append(StatusEvent(f"law {st.law}", Severity.DEBUG))
        self._last_law = st.law
        return events


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def _lateral_error(st: StatusRecord) -> float:
    """Signed distance of the estimated pose from the reference pose's heading line (m).

    The cross-track error to first order (the reference pose tracked is the
    path's point nearest the robot while it tracks well), positive towards
    ``thetad + pi/2``; a few operations instead of the path search that
    :meth:`~firmware_model.reference.Reference.cross_track_error` does, since
    telemetry is built inside the control cycle.
    """
    dx, dy, th = st.x1_est_m - st.x1d_m, st.x2_est_m - st.x2d_m, st.thetad_rad
    lateral = -dx * math.sin(th) + dy * math.cos(th)
    return lateral if math.isfinite(lateral) else 0.0


def _battery_voltage(left: DriveFeedback, right: DriveFeedback) -> float | None:
    """The lower bus voltage the drives report (one shared battery), ``None`` when neither does."""
    known = [v for v in (left.bus_voltage_v, right.bus_voltage_v) if v is not None and math.isfinite(v)]
    return min(known) if known else None


def _sum_current(left: DriveFeedback, right: DriveFeedback) -> float | None:
    if left.bus_current_a is None or right.bus_current_a is None:
        return None
    return left.bus_current_a + right.bus_current_a
