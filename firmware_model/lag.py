"""The drives' velocity lag in the discrete model: a first-order actuator, pre-compensated.

The exact discretisation (6) behind the paper's laws holds the body speeds
``(u1, u2)`` constant over each period. A drive does not step its speed: it
follows a command ``c`` as a first-order lag of time constant ``tau`` (the
emulator's ``vel_lag_tau_s``, an ODrive's velocity loop). From the speed
``w0`` at the start of the period the wheel runs ``w(t) = c + (w0 - c)
exp(-t / tau)``, so over the period it turns by ``T (c + beta (w0 - c))``
with ``beta = (tau / T) (1 - exp(-T / tau))``: the same as a constant speed
``beta w0 + (1 - beta) c``. Sending

    c = (w - beta w0) / (1 - beta)

for the law's wheel speed ``w`` makes each wheel turn by exactly ``T w``
over the period, so the heading change and the distance the laws planned are
met; what remains is the second-order shape of the arc (the chord's
direction) over the period. ``w0`` is the model's own wheel speed, advanced
each cycle with the command sent (``w0 <- c + (w0 - c) exp(-T / tau)``), so
nothing measured (noisy, aged) enters it.

At T = 0.05 s and tau = 10 ms, ``beta = 0.2``: a change of the wheels'
speed asks 1.25 times the step of the drive; the wheel limiter still limits
what is sent, and the controller is told the period's *mean* speed of the
command it limited.

Configuration: ``[estimator] actuator_lag_s`` (``"none"``: off). Time
arrives as arguments; nothing here reads a clock.
"""

from __future__ import annotations

import math

Wheels = tuple[float, float]


def lag_share(tau_s: float, period_s: float) -> float:
    """``beta = (tau / T) (1 - exp(-T / tau))``: the share of the start speed in the period's mean."""
    if tau_s <= 0.0:
        return 0.0
    return tau_s / period_s * -math.expm1(-period_s / tau_s)


class LagCompensator:
    """Wheel commands for a first-order drive so each period's mean speed is the law's.

    Parameters
    ----------
    tau_s
        The drives' velocity lag time constant (s), > 0.
    period_s
        The loop period T.
    """

    def __init__(self, tau_s: float, period_s: float) -> None:
        self.tau_s = tau_s
        self.period_s = period_s
        self.beta = lag_share(tau_s, period_s)
        self._decay = math.exp(-period_s / tau_s)
        self._w0: Wheels = (0.0, 0.0)

    def reset(self, wheels: Wheels = (0.0, 0.0)) -> None:
        """Set the modelled wheel speeds (rad/s) at the start of the next period."""
        self._w0 = wheels

    @property
    def wheels(self) -> Wheels:
        """The modelled wheel speeds at the start of the coming period."""
        return self._w0

    def command(self, left_radps: float, right_radps: float) -> Wheels:
        """What to send so the period's mean wheel speeds are ``(left, right)``."""
        b = self.beta
        k = 1.0 / (1.0 - b)
        w0 = self._w0
        return (left_radps - b * w0[0]) * k, (right_radps - b * w0[1]) * k

    def mean(self, left_radps: float, right_radps: float) -> Wheels:
        """The period's mean wheel speeds when ``(left, right)`` is sent."""
        b = self.beta
        w0 = self._w0
        return b * w0[0] + (1.0 - b) * left_radps, b * w0[1] + (1.0 - b) * right_radps

    def advance(self, left_radps: float, right_radps: float) -> None:
        """The period ran with ``(left, right)`` sent: the modelled speeds at its end."""
        if not (math.isfinite(left_radps) and math.isfinite(right_radps)):
            left_radps, right_radps = 0.0, 0.0
        d = self._decay
        w0 = self._w0
        self._w0 = (left_radps + (w0[0] - left_radps) * d, right_radps + (w0[1] - right_radps) * d)
