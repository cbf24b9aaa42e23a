"""The robot the two drives move: its true pose, from the actual wheel speeds.

The pose follows the wheels' actual angular speeds (not the commands, not
the reported estimates), with the *true* geometry, which may differ from the
nominal one the controller uses (``wheel_radius_scale``,
``track_width_scale``), and optional longitudinal slip. :meth:`RobotBody.move`
takes the wheels' closed-form motion between two events and moves the robot
along the path it describes (:mod:`hil_sim.emulator.path`: exact);
:meth:`RobotBody.run` takes one speed pair per sub-step, held constant over
it, and moves the unicycle along the exact circular arc of each (the error
is that of holding the speeds; slip noise, drawn per sub-step, needs it).
"""

from __future__ import annotations

import math
import random

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator import path
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.wheel_motion import Phase

#: Below this heading change per sub-step the arc's chord factor
#: sin(d/2)/(d/2) is taken from its series 1 - d^2/24 (error < d^4/1920).
_SMALL_TURN_RAD = 1e-2

_TWO_PI = math.tau  # random.TWOPI, of random.gauss


class RobotBody:
    """True planar pose of a differential-drive robot.

    Parameters
    ----------
    robot_cfg
        The nominal geometry (what the controller believes).
    emulator_cfg
        The true-geometry scales and the slip model.
    rng
        Generator for the slip noise (seeded by the caller; unused when
        ``slip_noise`` is 0).
    initial_pose
        (x_m, y_m, theta_rad) at time 0.

    Attributes
    ----------
    x_m, y_m, theta_rad
        The true pose; theta is continuous (never wrapped).
    speed_mps, yaw_rate_radps
        Body twist at the newest instant simulated (:meth:`run`: over the
        newest sub-step).
    distance_m
        Path length travelled (the sum of ``|ds|`` over the pieces moved: exact
        where the speed keeps its sign over each).
    """

    __slots__ = ("x_m", "y_m", "theta_rad", "speed_mps", "yaw_rate_radps", "distance_m",
                 "wheel_radius_m", "track_width_m", "_k", "_slip", "_slip_noise", "_inv_b", "_rng",
                 "_own_gauss")

    def __init__(self, robot_cfg: RobotConfig, emulator_cfg: EmulatorConfig, rng: random.Random,
                 initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        r = robot_cfg.wheel_radius_m
        sl, sr = emulator_cfg.wheel_radius_scale
        #: True wheel radii (left, right) and track width.
        self.wheel_radius_m = (r * sl, r * sr)
        self.track_width_m = robot_cfg.track_width_m * emulator_cfg.track_width_scale
        self._slip = emulator_cfg.slip_ratio
        self._slip_noise = emulator_cfg.slip_noise
        # Ground speed per wheel rad/s with the mean slip folded in.
        self._k = (self.wheel_radius_m[0] * (1.0 - self._slip[0]), self.wheel_radius_m[1] * (1.0 - self._slip[1]))
        self._inv_b = 1.0 / self.track_width_m
        self._rng = rng
        # random.Random's own gauss (not a subclass's): _ground_speeds may do its draws inline.
        self._own_gauss = type(rng).gauss is random.Random.gauss
        self.x_m, self.y_m, self.theta_rad = (float(c) for c in initial_pose)
        self.speed_mps = 0.0
        self.yaw_rate_radps = 0.0
        self.distance_m = 0.0

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x_m, y_m, theta_rad)."""
        return (self.x_m, self.y_m, self.theta_rad)

    def move(self, left: list[tuple[float, float, Phase]], right: list[tuple[float, float, Phase]], *,
             scale: tuple[float, float], tau_s: float | None) -> None:
        """Move along the path of the two wheels' motion over one interval (no slip noise).

        Parameters
        ----------
        left, right
            Each wheel's motion (:meth:`hil_sim.emulator.wheel.Wheel.take_motion`).
        scale
            Wheel rad/s per unit of the phases' velocities, (left, right)
            (the emulator's motor turns/s -> wheel rad/s).
        tau_s
            Time constant of the phases' exponentials.
        """
        st = path.PathState(self.x_m, self.y_m, self.theta_rad)
        path.move(st, left, right, k_left=self._k[0] * scale[0], k_right=self._k[1] * scale[1],
                  inv_track_m=self._inv_b, tau_s=tau_s)
        self.x_m, self.y_m, self.theta_rad = st.x, st.y, st.th
        self.speed_mps, self.yaw_rate_radps = st.v, st.w
        self.distance_m += st.dist

    def run(self, omega_left_radps: list[float], omega_right_radps: list[float], h_s: float, *,
            scale: tuple[float, float] = (1.0, 1.0)) -> None:
        """Move along the exact arc of each sub-step of constant wheel speeds, one pair per sub-step.

        Parameters
        ----------
        omega_left_radps, omega_right_radps
            Actual wheel angular speeds over each sub-step (rad/s at the
            wheel, after ``scale``).
        h_s
            Sub-step length.
        scale
            Multiplies the (left, right) inputs first (the emulator passes
            motor turns/s and the turns -> wheel rad/s factors).

        Notes
        -----
        Unicycle kinematics: ``v = (v_r + v_l) / 2``, ``w = (v_r - v_l) / b``;
        over ``h`` the heading turns by ``d = w h`` and the robot moves by the
        chord ``v h sin(d/2)/(d/2)`` in the direction ``theta + d/2``. The
        loop works on locals: this is the emulator's hot path. The wheels'
        ground speeds (the slip model) come first, for every sub-step
        (:meth:`_ground_speeds`).
        """
        vls, vrs = self._ground_speeds(omega_left_radps, omega_right_radps, scale)
        x = self.x_m
        y = self.y_m
        th = self.theta_rad
        dist = 0.0
        inv_b = self._inv_b
        cos = math.cos
        sin = math.sin
        small = _SMALL_TURN_RAD
        v = w = 0.0
        for vl, vr in zip(vls, vrs, strict=True):
            v = 0.5 * (vl + vr)
            w = (vr - vl) * inv_b
            d = w * h_s
            ds = v * h_s
            if -small < d < small:
                chord = ds * (1.0 - d * d / 24.0)
            else:
                chord = ds * sin(0.5 * d) / (0.5 * d)
            m = th + 0.5 * d
            x += chord * cos(m)
            y += chord * sin(m)
            th += d
            dist += abs(ds)
        self.x_m = x
        self.y_m = y
        self.theta_rad = th
        self.speed_mps = v
        self.yaw_rate_radps = w
        self.distance_m += dist

    def _ground_speeds(self, omega_left_radps: list[float], omega_right_radps: list[float],
                       scale: tuple[float, float]) -> tuple[list[float], list[float]]:
        """The (left, right) wheels' ground speeds over each sub-step (m/s): ``omega r (1 - s)``.

        The slip ``s`` is the wheel's mean slip plus, with ``slip_noise``, a
        draw of ``rng.gauss(0.0, slip_noise)`` per wheel and sub-step, left
        then right.
        """
        k0 = self._k[0] * scale[0]
        k1 = self._k[1] * scale[1]
        noise = self._slip_noise
        if not noise:
            return [wl * k0 for wl in omega_left_radps], [wr * k1 for wr in omega_right_radps]
        r0 = self.wheel_radius_m[0] * scale[0]
        r1 = self.wheel_radius_m[1] * scale[1]
        s0, s1 = self._slip
        rng = self._rng
        vls: list[float] = []
        vrs: list[float] = []
        # gauss_next: random.Random's own, not in typeshed. A draw left over (another user), a subclass: one by one.
        if rng.gauss_next is not None or not self._own_gauss:  # type: ignore[attr-defined]
            g = rng.gauss
            for wl, wr in zip(omega_left_radps, omega_right_radps, strict=True):
                vls.append(wl * r0 * (1.0 - (s0 + g(0.0, noise))))
                vrs.append(wr * r1 * (1.0 - (s1 + g(0.0, noise))))
            return vls, vrs
        # The same draws, inline (a Python call per draw is much of the emulator's cost). CPython's
        # random.gauss (3.11 to 3.13), gauss_next empty, draws u1 = rng.random(), u2 = rng.random(),
        # returns mu + z sigma for z = cos(2 pi u1) sqrt(-2 log(1 - u2)) and keeps the pair's twin,
        # sin(2 pi u1) sqrt(-2 log(1 - u2)), in gauss_next; the next call returns mu + twin sigma and
        # empties it. A sub-step's two draws are one pair: its operations in its order (mu = 0.0),
        # so the same floats, and gauss_next empty after.
        uniform = rng.random
        cos, sin, log, sqrt = math.cos, math.sin, math.log, math.sqrt
        for wl, wr in zip(omega_left_radps, omega_right_radps, strict=True):
            x2pi = uniform() * _TWO_PI
            g2rad = sqrt(-2.0 * log(1.0 - uniform()))
            vls.append(wl * r0 * (1.0 - (s0 + (0.0 + cos(x2pi) * g2rad * noise))))
            vrs.append(wr * r1 * (1.0 - (s1 + (0.0 + sin(x2pi) * g2rad * noise))))
        return vls, vrs
