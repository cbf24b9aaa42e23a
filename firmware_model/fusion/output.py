"""What the controller is handed: the fused pose with each correction blended in, not stepped.

A fused measurement moves the estimate at once (a few millimetres in steady
state, centimetres after an outage or at start). Handed to the tracking law
as it is, that step in the pose is a step in the output errors of (10), and
the laws answer it with a step in the wheel commands. :class:`BlendedPose`
keeps the correction aside as an offset and lets it in smoothly, as
ArduPilot's EKF does with its output predictor, in three ways that each
measured to matter (``difftrack run`` at 10 Hz / 2 cm, the wheel command's
second difference; ``bench/localisation.md``):

- the offset decays as a critically damped second-order system of time
  constant ``tau``, ``o(t) = (o0 + (r0 + o0 / tau) t) exp(-t / tau)``: the
  pose the controller sees is continuous *and so is its rate*, where a
  first-order lag would step the rate by ``correction / tau`` at every
  measurement (the paper's laws, whose gain near the switching surface is
  ``1 / (T eps)``, turn such steps into wheel-command steps);
- the estimate's motion is applied to the controller's pose in the
  controller's own heading (:meth:`BlendedPose.move`): a heading correction
  turns the direction the estimate moves in at once, and would otherwise
  turn the controller's at once too (a lateral rate of ``v dtheta``);
- ``tau`` (``[localisation] blend_tau_s``, 3 s) is long against the
  measurement period: each correction is a few millimetres, and the pose
  the controller tracks follows the world over seconds, not per pose.

``tau = None`` hands the estimate over as it is.
"""

from __future__ import annotations

import math

Pose = tuple[float, float, float]


class BlendedPose:
    """The estimate minus a correction offset that decays, critically damped, with time constant ``tau_s``.

    Parameters
    ----------
    tau_s
        Time constant of the blend (s); ``None``: no blending.
    """

    def __init__(self, tau_s: float | None) -> None:
        self.tau_s = tau_s
        self._offset: Pose = (0.0, 0.0, 0.0)
        self._rate: Pose = (0.0, 0.0, 0.0)

    @property
    def offset(self) -> Pose:
        """The part of the corrections not yet handed to the controller."""
        return self._offset

    def clear(self) -> None:
        """Forget any correction still pending (a reset of the pose)."""
        self._offset = (0.0, 0.0, 0.0)
        self._rate = (0.0, 0.0, 0.0)

    def correct(self, delta: Pose) -> None:
        """A fusion moved the estimate by ``delta``: hold that step back."""
        if self.tau_s is None:
            return
        o = self._offset
        self._offset = (o[0] + delta[0], o[1] + delta[1], o[2] + delta[2])

    def move(self, before: Pose, after: Pose) -> None:
        """The estimate moved from ``before`` to ``after`` (odometry, no correction): the controller's pose
        moves the same way in its own heading.

        The offset's position part turns with the pending heading
        correction: the motion ``d`` of the estimate is ``R(-o_theta) d`` for
        the controller, whose heading is ``o_theta`` behind.
        """
        if self.tau_s is None:
            return
        o = self._offset
        if o[2] == 0.0:
            return
        dx, dy = after[0] - before[0], after[1] - before[1]
        c, s = math.cos(o[2]), math.sin(o[2])
        # o += d - R(-o_theta) d
        self._offset = (o[0] + dx - (c * dx + s * dy), o[1] + dy - (-s * dx + c * dy), o[2])

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` of the pending correction in (the exact step of ``o'' = -2 o' / tau - o / tau^2``)."""
        if self.tau_s is None or dt_s <= 0.0:
            return
        tau = self.tau_s
        k = math.exp(-dt_s / tau)
        o, r = self._offset, self._rate
        a, b = k * (1.0 + dt_s / tau), k * dt_s
        c, d = -k * dt_s / (tau * tau), k * (1.0 - dt_s / tau)
        self._offset = (a * o[0] + b * r[0], a * o[1] + b * r[1], a * o[2] + b * r[2])
        self._rate = (c * o[0] + d * r[0], c * o[1] + d * r[1], c * o[2] + d * r[2])

    def pose(self, estimate: Pose) -> Pose:
        """The pose for the controller: ``estimate`` less the pending correction."""
        o = self._offset
        return estimate[0] - o[0], estimate[1] - o[1], estimate[2] - o[2]
