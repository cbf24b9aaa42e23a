"""A yaw-rate gyro in the fusion: its samples, their integral, and the heading increment they measure.

The gyro measures ``omega_m = dtheta/dt + b + n``: the true yaw rate, a bias
``b`` that wanders slowly (a random walk of ``bias_walk``) and white noise
(``noise_density``). Each sample is the mean rate over the interval since the
previous one (what a MEMS gyro's decimation filter delivers at its output
rate), stamped at the interval's end on the robot's clock
(:class:`YawRateSample`). Integrated (:class:`GyroIntegrator`), the samples
give the angle turned between any two times they cover,
``Theta(t_b) - Theta(t_a)``, piecewise linear between samples.

The fusion (:class:`~firmware_model.fusion.filter.PoseFusion`) does not take
the rate as its process input (the wheels stay the process, so the track
width and radii stay observable); it fuses the *heading increment* as a
measurement over an interval ``[t_c, t_n]`` between two of its history's
nodes, by stochastic cloning (Roumeliotis and Burdick, ICRA 2002): the state
carries ``theta_c``, a copy of the heading at ``t_c``, beside the gyro bias
``b``. The state is then

    x = (x1, x2, theta, r_left, r_right, track, b, theta_c),

the first six those of :mod:`firmware_model.fusion.motion`. Over the wheel
increments ``b`` and ``theta_c`` stay as they are (``F`` is the identity in
their rows and columns); ``b`` gains ``bias_walk**2 dt`` of variance. At
``t_n`` the measurement is

    z = Theta(t_n) - Theta(t_c) = theta(t_n) - theta_c + b (t_n - t_c) + v,      (G1)
    h(x) = theta - theta_c + b dt,    H = e_theta + dt e_b - e_c,                 (G2)
    R = noise_density**2 dt,                                                      (G3)

(``dt = t_n - t_c``) and the update is the scalar Kalman update

    y = wrap(z - h(x)),   S = H P H^T + R,   K = P H^T / S,
    x+ = x + K y,         P+ = P - K S K^T,                                      (G4)

gated like a pose (``y^2 / S`` at most ``gate_chi2``). After it the clone is
re-taken at ``t_n`` (``theta_c := theta``, its row and column of ``P`` those of
``theta``), which starts the next interval:

    x+[c] = x+[theta],   P+[c, :] = P+[theta, :],   P+[:, c] = P+[:, theta].     (G5)

The rate a sample reports is the mean over its interval, so (G1) holds
exactly (up to the noise) whatever the motion within the interval.

Notes
-----
What tells the bias from a wheel error: standing still, the wheels say the
robot does not turn, so what the gyro reads is its bias. Driving at a
constant speed, a bias and a difference of the two radii turn the heading
alike (by a constant rate): there the bias's prior (``initial_bias_sigma``:
a board that calibrated its gyro at rest at boot) and the times the speed
changed tell them apart. A track width error turns the heading in
proportion to the turn rate and is learnt as the track width (relative to
the radii; the scale needs a position). Without geometry learning every
systematic wheel error can only be read as process noise or bias: the
filter then follows the wheels' turn rate, and the gyro mostly estimates a
bias that is not there (``learn_geometry`` belongs with a gyro).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

#: Index of the gyro bias and of the cloned heading in the fusion's state.
BIAS = 6
CLONE = 7


@dataclass(frozen=True, slots=True)
class YawRateSample:
    """The mean yaw rate over the interval that ends at ``t_s`` (robot clock), as the gyro reports it."""

    t_s: float
    yaw_rate_radps: float


@dataclass(frozen=True, slots=True)
class HeadingIncrement:
    """The measurement (G1): the gyro's angle ``z_rad`` over ``dt_s`` ending at the node it is fused at.

    ``z_rad`` ``None``: no measurement, the clone is only re-taken there (the
    interval restarts after a gap).
    """

    z_rad: float | None
    dt_s: float
    var_rad2: float


class GyroIntegrator:
    """The integral ``Theta(t)`` of the samples, over the newest run of samples without a gap.

    Parameters
    ----------
    max_gap_s
        Samples further apart than this (or not after the previous one)
        start a new run: nothing is known across a gap.
    """

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self._t: list[float] = []
        self._angle: list[float] = []
        self.samples = 0
        self.refused = 0
        self.gaps = 0

    @property
    def start_s(self) -> float | None:
        """Where the run of samples begins (``None``: no samples yet)."""
        return self._t[0] if self._t else None

    @property
    def end_s(self) -> float | None:
        """The newest sample's time (``None``: no samples yet)."""
        return self._t[-1] if self._t else None

    def add(self, sample: YawRateSample) -> None:
        """Take one sample (time order); a non-finite one is refused and counted, and makes a gap."""
        t, w = sample.t_s, sample.yaw_rate_radps
        if not (math.isfinite(t) and math.isfinite(w)):
            self.refused += 1
            self._t.clear()
            self._angle.clear()
            return
        self.samples += 1
        ts = self._t
        if ts and 0.0 < t - ts[-1] <= self.max_gap_s:
            self._angle.append(self._angle[-1] + w * (t - ts[-1]))
            ts.append(t)
            return
        if ts:
            self.gaps += 1
        # The first sample of a run: its rate belongs to an interval whose start is not known.
        self._t[:] = [t]
        self._angle[:] = [0.0]

    def covers(self, t_s: float) -> bool:
        """Whether ``t_s`` lies within the run of samples."""
        ts = self._t
        return bool(ts) and ts[0] <= t_s <= ts[-1]

    def angle_at(self, t_s: float) -> float:
        """``Theta(t_s)`` (linear between samples); ``t_s`` must be covered (:meth:`covers`)."""
        ts, a = self._t, self._angle
        j = bisect.bisect_left(ts, t_s)
        if j < len(ts) and ts[j] == t_s:
            return a[j]
        f = (t_s - ts[j - 1]) / (ts[j] - ts[j - 1])
        return a[j - 1] + f * (a[j] - a[j - 1])

    def trim(self, before_s: float) -> None:
        """Forget the samples older than the newest one at or before ``before_s``."""
        j = bisect.bisect_right(self._t, before_s) - 1
        if j > 0:
            del self._t[:j]
            del self._angle[:j]
