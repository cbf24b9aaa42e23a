"""A driven wheel: the motor shaft's motion, its encoder and its motor's telemetry, for any drive family.

:class:`Wheel` is what two drive families share ("the same wheel physics and
encoders"): the shaft lives in the drive's units (turns and turns/s of the
motor shaft) and in integer sub-step *ticks*; :meth:`Wheel.advance` moves it
over the ticks to the next event, in closed form
(:mod:`hil_sim.emulator.wheel_motion`; ``[emulator] integration =
"substeps"`` steps it instead, :mod:`hil_sim.emulator.wheel_stepped`). It
knows nothing of a protocol: a drive family (the ODrive axis,
:class:`hil_sim.emulator.odrive.axis.DriveAxis`) derives from it, says when
the motor is driven (:attr:`Wheel.driven`) and in which control
(:meth:`Wheel.set_control`), sets its inputs and limits, and answers an
overspeed (:meth:`~hil_sim.emulator.wheel_stepped.SteppedWheel._overspeed_fault`).
It never reads a clock.
"""

from __future__ import annotations

import math
import random

from hil_sim.emulator import wheel_motion
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.wheel_motion import Phase, Ramp, Segment
from hil_sim.emulator.wheel_stepped import SteppedWheel

__all__ = ["Wheel"]

_TWO_PI = math.tau  # random.TWOPI, of random.gauss


class Wheel(SteppedWheel):
    """A driven wheel in motor turns and sub-step ticks (see the module docstring).

    Parameters
    ----------
    cfg
        The emulator configuration (limits, dynamics, encoder, motor model).
    rng
        The wheel's own random generator (encoder noise); seeded by the caller.
    vel_ramp_rate_turns_per_s2
        The velocity setpoint's slew rate when ramped; ``None`` =
        ``cfg.vel_ramp_rate_turns_per_s2``.

    Attributes
    ----------
    pos_turns, vel_turns_per_s, accel_turns_per_s2
        True motor shaft position, velocity and acceleration at the newest
        instant simulated (stepped: the acceleration over the newest sub-step).
    vel_setpoint_turns_per_s
        The velocity loop's setpoint now.
    input_vel_turns_per_s, vel_limit_turns_per_s, current_limit_a
        Velocity control's input, the velocity limit it is clamped to (and
        the overspeed check's base), and the current limit (torque target).
    pos_offset_turns
        ``pos_turns`` minus the reported position estimate.
    input_pos_turns, input_vel_ff_turns_per_s, pos_gain
        Position control: the target (in the reported frame), its velocity
        feed-forward, and the position gain ((turns/s)/turn).
    traj_vel_limit_turns_per_s, traj_accel_limit_turns_per_s2, traj_decel_limit_turns_per_s2
        The trapezoidal trajectory's limits.
    unsupported_mode_steps
        Sub-steps driven in a control mode not modelled (the wheel held at zero speed).
    """

    __slots__ = (
        "cfg", "rng", "input_vel_turns_per_s", "vel_limit_turns_per_s", "current_limit_a",
        "_h", "_alpha", "_accel_step", "_decel_step", "_ramp_step",
        "_target", "_driven", "_supported", "_pos_mode", "_vel_ramp", "_trap_traj",
        "pos_offset_turns", "input_pos_turns", "input_vel_ff_turns_per_s", "pos_gain",
        "traj_vel_limit_turns_per_s", "traj_accel_limit_turns_per_s2", "traj_decel_limit_turns_per_s2",
        "_exact", "_ramp_rate", "_dirty", "_clock", "_plan", "_phase_i", "_plan_start_s", "_ramp",
        "_motion", "_motion_phase", "_lag_band", "_own_gauss",
    )

    def __init__(self, cfg: EmulatorConfig, rng: random.Random, *,
                 vel_ramp_rate_turns_per_s2: float | None = None) -> None:
        self.cfg = cfg
        self.rng = rng
        # random.Random's own gauss (not a subclass's): encoder_estimates may draw its pair inline.
        self._own_gauss = type(rng).gauss is random.Random.gauss
        h = cfg.substep_s
        self._h = h
        # Exact discretisation of a first-order lag with the input held over the sub-step.
        self._alpha = 1.0 if cfg.vel_lag_tau_s is None else -math.expm1(-h / cfg.vel_lag_tau_s)
        self._accel_step = math.inf if cfg.accel_limit_turns_per_s2 is None else cfg.accel_limit_turns_per_s2 * h
        self._decel_step = math.inf if cfg.idle_decel_turns_per_s2 is None else cfg.idle_decel_turns_per_s2 * h
        ramp = cfg.vel_ramp_rate_turns_per_s2 if vel_ramp_rate_turns_per_s2 is None else vel_ramp_rate_turns_per_s2
        self._ramp_step = ramp * h
        self._ramp_rate = ramp
        self._exact = cfg.integration == "exact"
        self._dirty = True  # the plan must be (re)laid out before the wheel moves on
        # |setpoint - velocity| within which the lag is not acceleration-limited (A tau).
        self._lag_band = (math.inf if cfg.accel_limit_turns_per_s2 is None
                          else cfg.accel_limit_turns_per_s2 * (cfg.vel_lag_tau_s or 0.0))
        self._clock = 0  # sub-steps advanced (the drive's clock, for its plan and motion record)
        self._plan: list[Phase] = []
        self._phase_i = 0
        self._plan_start_s = 0.0
        self._ramp: Ramp | None = None
        self._motion: list[tuple[float, float, Phase]] = []
        self._motion_phase: Phase | None = None
        self._driven = False
        # Velocity control, the input passed through (set_control changes it).
        self._supported = True
        self._pos_mode = False
        self._vel_ramp = False
        self._trap_traj = False
        self.input_vel_turns_per_s = 0.0
        self.vel_setpoint_turns_per_s = 0.0
        self.vel_limit_turns_per_s = cfg.vel_limit_turns_per_s
        self.current_limit_a = cfg.current_limit_a
        self._target = 0.0
        self.pos_turns = 0.0
        self.vel_turns_per_s = 0.0
        self.accel_turns_per_s2 = 0.0
        self.unsupported_mode_steps = 0
        self.pos_offset_turns = 0.0
        self.input_pos_turns = 0.0
        self.input_vel_ff_turns_per_s = 0.0
        # The position loop's start values (ODrive's defaults: controller.config.pos_gain = 20).
        self.pos_gain = 20.0
        self.traj_vel_limit_turns_per_s = cfg.vel_limit_turns_per_s
        self.traj_accel_limit_turns_per_s2 = cfg.accel_limit_turns_per_s2 or 10.0
        self.traj_decel_limit_turns_per_s2 = cfg.accel_limit_turns_per_s2 or 10.0

    # ------------------------------------------------------------------ what the drive family sets

    @property
    def driven(self) -> bool:
        """The motor is driven (ODrive: CLOSED_LOOP_CONTROL); setting it has the motion planned anew."""
        return self._driven

    @driven.setter
    def driven(self, value: bool) -> None:
        self._driven = value
        self._dirty = True

    def set_control(self, *, supported: bool, position: bool, vel_ramp: bool, trap_traj: bool) -> None:
        """The control the drive runs: ``supported`` (else the wheel is held at zero speed), position
        control (else velocity), the velocity setpoint ramped (VEL_RAMP), a trapezoidal trajectory
        (TRAP_TRAJ) in position control."""
        self._supported = supported
        self._pos_mode = position
        self._vel_ramp = vel_ramp
        self._trap_traj = trap_traj
        self._update_target()

    @property
    def mode_supported(self) -> bool:
        """The current control mode is one the emulator models."""
        return self._supported

    def _update_target(self) -> None:
        """The clamped velocity input (0 in a mode not modelled): call after any change of the input
        or the limit."""
        self._dirty = True
        lim = self.vel_limit_turns_per_s
        u = self.input_vel_turns_per_s if self._supported else 0.0
        self._target = lim if u > lim else (-lim if u < -lim else u)

    # ------------------------------------------------------------------ physics

    @property
    def stepped(self) -> bool:
        """The wheel is integrated sub-step by sub-step now: ``integration = "substeps"``, or
        driven in position control (its setpoint depends on the position it moves)."""
        return not self._exact or (self._pos_mode and self._driven)

    def run(self, n: int) -> list[float]:
        """Advance the wheel by ``n`` sub-steps; return the mean velocity of each (turns/s).

        For callers that move the robot sub-step by sub-step themselves: the
        exact means of :meth:`advance`'s motion (which this takes), or,
        stepped, those of :meth:`_stepped`.
        """
        if not self._exact:
            return self._stepped(n)
        tick0 = self._clock
        self.advance(n)
        return wheel_motion.means(self.take_motion(), tick0, n, self._h, self.cfg.vel_lag_tau_s)

    def advance(self, n: int) -> None:
        """Advance the wheel by ``n`` sub-steps (to the next event), recording its motion.

        The wheel follows its plan, laid out in closed form whenever its
        inputs changed (:meth:`_replan`): driven in velocity control, the
        velocity lag towards the setpoint with the acceleration limit
        (:func:`hil_sim.emulator.wheel_motion.plan`); not driven, coasting. The
        position, velocity and acceleration are evaluated at the new time;
        what the wheel did meanwhile is recorded for the robot
        (:meth:`take_motion`). Stepped (:attr:`stepped`): :meth:`_stepped`,
        recorded as one constant-velocity phase per sub-step.
        """
        h = self._h
        t_from = self._clock * h
        self._clock += n
        t_end = self._clock * h
        if not self._exact or (self._pos_mode and self._driven):  # self.stepped, inline: every event
            self._dirty = True  # the plan, if any, is stale once stepped
            t = t_from
            p = self.pos_turns
            for j, m in enumerate(self._stepped(n)):
                t_next = (self._clock - n + j + 1) * h
                self._motion.append((t, t_next, (t, t_next, m, 0.0, 0.0, p)))
                p += m * h
                t = t_next
            self._motion_phase = None
            return
        if self._dirty:
            self._replan(t_from)
        if self._driven and not self._supported:
            self.unsupported_mode_steps += n
        phases = self._plan
        i = self._phase_i
        ph = phases[i]
        while True:
            stop = ph[1] if ph[1] < t_end else t_end
            if stop > t_from:
                motion = self._motion
                if self._motion_phase is ph and motion[-1][1] == t_from:
                    motion[-1] = (motion[-1][0], stop, ph)
                else:
                    motion.append((t_from, stop, ph))
                    self._motion_phase = ph
            if ph[1] >= t_end:
                break
            t_from = ph[1]
            i += 1
            ph = phases[i]
        self._phase_i = i
        dx, self.vel_turns_per_s, self.accel_turns_per_s2 = wheel_motion.at(
            ph[2], ph[3], ph[4], t_end - ph[0], self.cfg.vel_lag_tau_s)
        self.pos_turns = ph[5] + dx
        ramp = self._ramp
        if ramp is not None:  # Ramp.at, inline
            t_ramp = t_end - self._plan_start_s
            self.vel_setpoint_turns_per_s = ramp.target if t_ramp >= ramp.duration_s else ramp.sp0 + ramp.slope * t_ramp
        elif ph[2] != 0.0 and (self.vel_turns_per_s * ph[2] <= 0.0
                               or abs(self.vel_turns_per_s) <= 1e-12 * abs(ph[2])):
            self.vel_turns_per_s = self.accel_turns_per_s2 = 0.0  # coasting ends at rest, to rounding

    def _replan(self, t_s: float) -> None:
        """Lay out the wheel's motion from its state at ``t_s`` until its inputs change again.

        Driven: an overspeed (``|vel| > tolerance * vel_limit``) faults and
        stops driving at once (:meth:`_overspeed_fault`; the velocity never
        moves away from a setpoint inside the limit, so only a plan's start
        can find one); else the lag towards the setpoint (ramped at
        ``vel_ramp_rate`` in VEL_RAMP). Not driven: coasting at ``idle_decel``.
        """
        cfg = self.cfg
        v = self.vel_turns_per_s
        self._phase_i = 0
        self._plan_start_s = t_s
        self._dirty = False
        tau = cfg.vel_lag_tau_s
        target = self._target
        if (self._driven and tau is not None and self._lag_band >= abs(target - v)
                and not self._vel_ramp and self._overspeed_lim >= abs(v)):
            # The common case between two setpoints: one phase, the lag from v to the target.
            self._ramp = Ramp(target, 0.0, 0.0, target)
            self.vel_setpoint_turns_per_s = target
            self._plan = [(t_s, math.inf, target, 0.0, v - target, self.pos_turns)]
            return
        segments: list[Segment] = []
        self._ramp = None
        if self._driven:
            lim = self._overspeed_lim
            if v > lim or v < -lim:
                self._overspeed_fault()
            else:
                self._ramp = wheel_motion.plan(
                    v, self.vel_setpoint_turns_per_s, self._target,
                    ramp_rate=self._ramp_rate if self._vel_ramp else None,
                    tau_s=cfg.vel_lag_tau_s, accel_limit=cfg.accel_limit_turns_per_s2, out=segments)
                self.vel_setpoint_turns_per_s = self._ramp.sp0 if self._ramp.duration_s > 0.0 else self._target
        if self._ramp is None:
            wheel_motion.coast(v, cfg.idle_decel_turns_per_s2, segments)
        phases: list[Phase] = []
        start, p = t_s, self.pos_turns
        for seg in segments:
            end = start + seg[0]
            phases.append((start, end, seg[1], seg[2], seg[3], p))
            if seg[0] != math.inf:
                p += wheel_motion.segment_end(seg, tau)[0]
            start = end
        self._plan = phases

    @property
    def motion_records(self) -> list[tuple[float, float, Phase]]:
        """The motion recorded since :meth:`take_motion` last took it (read only)."""
        return self._motion

    def take_motion(self) -> list[tuple[float, float, Phase]]:
        """What the wheel did since the last call: ``(from_s, to_s, phase)`` on the drive's clock,
        contiguous, one per phase (a phase spanning several events is one record)."""
        out = self._motion
        self._motion = []
        self._motion_phase = None
        return out

    # ------------------------------------------------------------------ motor model (telemetry), encoder

    def torque_estimate_nm(self) -> float:
        """Shaft torque now: inertia times acceleration plus viscous friction; 0 when not driven."""
        if not self._driven:
            return 0.0
        cfg = self.cfg
        return (cfg.inertia_nm_per_turn_per_s2 * self.accel_turns_per_s2
                + cfg.friction_nm_per_turn_per_s * self.vel_turns_per_s)

    def torque_target_nm(self) -> float:
        """The torque the velocity loop asks for: the acceleration its lag demands, plus friction
        at the setpoint, within the current limit; 0 when not driven."""
        if not self._driven:
            return 0.0
        cfg = self.cfg
        demand = (self.vel_setpoint_turns_per_s - self.vel_turns_per_s) * self._alpha / self._h
        t = cfg.inertia_nm_per_turn_per_s2 * demand + cfg.friction_nm_per_turn_per_s * self.vel_setpoint_turns_per_s
        t_max = cfg.torque_constant_nm_per_a * self.current_limit_a
        return t_max if t > t_max else (-t_max if t < -t_max else t)

    def iq_a(self) -> tuple[float, float]:
        """(iq_setpoint, iq_measured) in A: the torques over the torque constant."""
        kt = self.cfg.torque_constant_nm_per_a
        return self.torque_target_nm() / kt, self.torque_estimate_nm() / kt

    @property
    def at_rest(self) -> bool:
        """Not driven and stopped: :meth:`advance` would change nothing."""
        return not self._driven and self.vel_turns_per_s == 0.0

    # ------------------------------------------------------------------ outputs

    def encoder_estimates(self) -> tuple[float, float]:
        """(pos_estimate turns, vel_estimate turns/s) as the drive reports them: with the
        configured noise, the position quantised to whole encoder counts."""
        cfg = self.cfg
        pos = self.pos_turns - self.pos_offset_turns
        vel = self.vel_turns_per_s
        cpr = cfg.counts_per_turn
        pos_noise = cfg.encoder_pos_noise_counts
        vel_noise = cfg.encoder_vel_noise_turns_per_s
        rng = self.rng
        if pos_noise and vel_noise and self._own_gauss and rng.gauss_next is None:  # type: ignore[attr-defined]
            # The two rng.gauss(0.0, sigma) below, inline: one Box-Muller pair, as
            # RobotBody._ground_speeds draws it (the same floats, gauss_next empty after).
            x2pi = rng.random() * _TWO_PI
            g2rad = math.sqrt(-2.0 * math.log(1.0 - rng.random()))
            pos += (0.0 + math.cos(x2pi) * g2rad * pos_noise) / (cpr or 1)
            vel += 0.0 + math.sin(x2pi) * g2rad * vel_noise
        else:
            if pos_noise:
                pos += rng.gauss(0.0, pos_noise) / (cpr or 1)
            if vel_noise:
                vel += rng.gauss(0.0, vel_noise)
        if cpr is not None:
            pos = round(pos * cpr) / cpr
        return pos, vel

    def bus_current_a(self) -> float:
        """This drive's draw from the DC bus: constant, plus speed and acceleration terms while driven."""
        cfg = self.cfg
        i = cfg.bus_current_idle_a
        if self._driven:
            i += (cfg.bus_current_per_turn_per_s_a * abs(self.vel_turns_per_s)
                  + cfg.bus_current_per_turn_per_s2_a * abs(self.accel_turns_per_s2))
        return i
