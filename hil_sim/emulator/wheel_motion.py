"""A wheel's velocity between two events, in closed form.

Between events (a frame handled, a cyclic frame due, a state change) nothing
changes a drive's inputs, so its velocity follows a known law, solved here
exactly instead of stepped:

- **armed** (velocity control): the setpoint ``sp`` is the clamped input (in
  VEL_RAMP it moves towards it at the ramp rate ``R``), and the velocity
  follows it through the first-order lag of time constant ``tau`` with its
  change limited by the acceleration limit ``A``:
  ``dv/dt = clamp((sp - v) / tau, -A, A)``. Without a lag, ``v`` moves
  towards ``sp`` at ``A`` and then follows it; without either, ``v = sp``;
- **disarmed**: the wheel coasts down at the idle deceleration ``D`` and
  stops (``D`` absent: it stops at once).

The law is piecewise: with ``e = sp - v``, a phase is either saturated
(``|e| > A tau``: ``v`` changes at ``+-A``) or linear (``|e| <= A tau``:
``e = s tau + (e0 - s tau) exp(-t / tau)`` for a setpoint moving at slope
``s``); phases end where the regime changes or the ramp reaches its target,
times found in closed form. :func:`plan` lays the phases out from a state
until the law holds for good (its last phase is open-ended): each is one
:data:`Segment`, ``v(t) = c0 + c1 t + c2 exp(-t / tau)``, so the wheel's
position, velocity and acceleration at any instant (:func:`at`), and the
robot's path (:mod:`hil_sim.emulator.path`), follow from the coefficients.
The drive plans when its inputs change and evaluates the plan at the events.

This is the limit of the stepped integration as its step goes to zero (the
lag discretised exactly per step, the acceleration clamped per step); the
bench states the difference (``difftrack bench speed``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

#: One phase of a wheel's motion: (duration_s, c0, c1, c2), ``v(t) = c0 + c1 t + c2 exp(-t / tau)``
#: for ``t`` in ``[0, duration_s]`` (turns/s, turns/s^2, turns/s); ``c2`` is 0 without a lag; the
#: last phase of a plan lasts for ever (``inf``).
Segment = tuple[float, float, float, float]

#: A planned phase on the drive's clock: (start_s, end_s, c0, c1, c2, pos_turns at start_s).
Phase = tuple[float, float, float, float, float, float]

#: Phases of a plan at most (the law has at most four: saturated, linear, ramp end, ...); a guard
#: against a loop that rounding might keep alive, never reached in practice.
_MAX_PHASES = 16


class Ramp(NamedTuple):
    """How the setpoint moves in a plan: ``sp0 + slope * t`` until ``duration_s``, then ``target``."""

    sp0: float
    slope: float
    duration_s: float
    target: float

    def at(self, t_s: float) -> float:
        """The setpoint ``t_s`` after the plan's start."""
        return self.target if t_s >= self.duration_s else self.sp0 + self.slope * t_s


def segment_end(seg: Segment, tau_s: float | None) -> tuple[float, float, float]:
    """(displacement turns, final velocity turns/s, final acceleration turns/s^2) of a finite segment."""
    return at(seg[1], seg[2], seg[3], seg[0], tau_s)


def at(c0: float, c1: float, c2: float, t_s: float, tau_s: float | None) -> tuple[float, float, float]:
    """(displacement, velocity, acceleration) ``t_s`` into the law ``c0 + c1 t + c2 exp(-t / tau)``."""
    if c2 == 0.0 or tau_s is None:
        return c0 * t_s + 0.5 * c1 * t_s * t_s, c0 + c1 * t_s, c1
    u = math.exp(-t_s / tau_s)
    return (c0 * t_s + 0.5 * c1 * t_s * t_s - c2 * tau_s * math.expm1(-t_s / tau_s),
            c0 + c1 * t_s + c2 * u, c1 - c2 / tau_s * u)


def coast(v0: float, decel: float | None, out: list[Segment]) -> None:
    """Disarmed: slow down at ``decel`` (None: stop at once) to rest; append the phases to ``out``."""
    if v0 == 0.0 or decel is None:
        out.append((math.inf, 0.0, 0.0, 0.0))
        return
    out.append((abs(v0) / decel, v0, -decel if v0 > 0.0 else decel, 0.0))
    out.append((math.inf, 0.0, 0.0, 0.0))


class _Law:
    """The law's constants and its regimes: which phase a state is in, how long the phase lasts, and
    where the next one starts.

    A regime is ``"up"`` / ``"down"`` (saturated: ``v`` changes at ``+-A``), ``"lin"`` (the linear
    lag) or ``"track"`` (no lag: ``v = sp``).
    """

    __slots__ = ("tau_s", "big_a", "band", "edge", "settled")

    def __init__(self, tau_s: float | None, accel_limit: float | None) -> None:
        self.tau_s = tau_s
        self.big_a = math.inf if accel_limit is None else accel_limit
        #: |e| of the linear regime (A tau).
        self.band = math.inf if tau_s is None or accel_limit is None else accel_limit * tau_s
        #: |e| at which a saturated phase ends (the band; 0 without a lag), and the regime it enters.
        self.edge = 0.0 if tau_s is None else self.band
        self.settled = "track" if tau_s is None else "lin"

    def first_regime(self, e: float, s: float) -> str:
        """The regime at the plan's start, for the error ``e = sp - v`` and the setpoint's slope ``s``."""
        big_a = self.big_a
        if self.tau_s is None:
            if (e == 0.0 and abs(s) <= big_a) or big_a == math.inf:
                return "track"
            return "up" if e > 0.0 or (e == 0.0 and s > 0.0) else "down"
        band = self.band
        return "up" if e > band else ("down" if e < -band else "lin")

    def phase(self, regime: str, v: float, sp: float, s: float,
              e: float) -> tuple[tuple[float, float, float], float, str]:
        """``((c0, c1, c2), t_switch, next regime)`` of the phase starting at ``v`` (``t_switch``: inf
        while the regime holds for good)."""
        if regime == "up":
            return self._up(v, s, e)
        if regime == "down":
            return self._down(v, s, e)
        if regime == "track":
            return (sp, s, 0.0), math.inf, regime
        return self._linear(sp, s, e)

    def _up(self, v: float, s: float, e: float) -> tuple[tuple[float, float, float], float, str]:
        big_a = self.big_a
        if s < big_a:  # e = sp - v shrinks at A - s until it enters the band (0 without a lag)
            return (v, big_a, 0.0), max(0.0, (e - self.edge) / (big_a - s)), self.settled
        return (v, big_a, 0.0), math.inf, "up"

    def _down(self, v: float, s: float, e: float) -> tuple[tuple[float, float, float], float, str]:
        big_a = self.big_a
        if s > -big_a:
            return (v, -big_a, 0.0), max(0.0, (-self.edge - e) / (s + big_a)), self.settled
        return (v, -big_a, 0.0), math.inf, "down"

    def _linear(self, sp: float, s: float, e: float) -> tuple[tuple[float, float, float], float, str]:
        """The linear lag: ``e(t) = s tau + (e - s tau) exp(-t / tau)``."""
        tau_s = self.tau_s
        assert tau_s is not None
        st = s * tau_s
        seg = (sp - st, s, st - e)
        if abs(s) > self.big_a and e != st:  # the setpoint outruns the limit: e leaves the band
            bound = self.band if s > 0.0 else -self.band
            ratio = (bound - st) / (e - st)
            if 0.0 < ratio <= 1.0:
                return seg, -tau_s * math.log(ratio), "up" if s > 0.0 else "down"
        return seg, math.inf, "lin"

    def entered(self, regime: str, nxt: str, s: float, sp: float) -> tuple[str, float]:
        """``(regime, v)`` where ``regime`` switches to ``nxt`` at the setpoint ``sp`` (slope ``s`` from
        there): the velocity snapped to the regimes' boundary (no rounding drift)."""
        if nxt == "track" and abs(s) > self.big_a:  # reached, but the ramp is faster than the limit
            nxt = "up" if s > 0.0 else "down"
        if nxt == "track" or self.tau_s is None:
            return nxt, sp
        band = self.band
        if nxt == "lin":
            return nxt, sp - band if regime == "up" else sp + band
        return nxt, sp - band if nxt == "up" else sp + band


def _ramp(sp0: float, target: float, ramp_rate: float | None) -> Ramp:
    """The setpoint's course: at the target at once (PASSTHROUGH), or slewing to it at ``ramp_rate``."""
    if ramp_rate is None or sp0 == target:
        return Ramp(target, 0.0, 0.0, target)
    slope = ramp_rate if target > sp0 else -ramp_rate
    return Ramp(sp0, slope, (target - sp0) / slope, target)


def plan(v0: float, sp0: float, target: float, *, ramp_rate: float | None, tau_s: float | None,
         accel_limit: float | None, out: list[Segment]) -> Ramp:
    """Armed in velocity control: append the phases from ``v0`` on to ``out`` (the last open-ended).

    Parameters
    ----------
    v0, sp0
        Velocity and setpoint at the start (turns/s).
    target
        The clamped input the setpoint goes to (turns/s).
    ramp_rate
        VEL_RAMP slew rate of the setpoint (turns/s^2); ``None``: PASSTHROUGH
        (the setpoint is the target at once).
    tau_s, accel_limit
        The lag's time constant and the acceleration limit; ``None`` = none.

    Returns
    -------
    Ramp
        How the setpoint moves.
    """
    law = _Law(tau_s, accel_limit)
    ramp = _ramp(sp0, target, ramp_rate)
    t = 0.0
    v = v0
    regime = ""  # chosen at the first phase (see _Law)
    for _ in range(_MAX_PHASES):
        sp = ramp.at(t)
        if t < ramp.duration_s:
            s, t_ramp = ramp.slope, ramp.duration_s - t
        else:
            s, t_ramp = 0.0, math.inf
        e = sp - v
        if not regime:
            regime = law.first_regime(e, s)
        seg, t_sw, nxt = law.phase(regime, v, sp, s, e)
        dur = min(t_ramp, t_sw)
        if dur == math.inf:
            out.append((math.inf, *seg))
            return ramp
        if dur > 0.0:
            segment = (dur, *seg)
            out.append(segment)
            v = segment_end(segment, tau_s)[1]
            t += dur
        if dur == t_ramp:
            t = ramp.duration_s
            s = 0.0
        if dur == t_sw:  # the regime changes here
            regime, v = law.entered(regime, nxt, s, ramp.at(t))
    out.append((math.inf, v, 0.0, 0.0))  # pragma: no cover - the guard above: hold what is reached
    return ramp  # pragma: no cover


def means(motion: list[tuple[float, float, Phase]], tick0: int, n: int, h_s: float,
          tau_s: float | None) -> list[float]:
    """The mean velocity over each of ``n`` sub-steps of ``h_s`` from tick ``tick0`` covered by ``motion``.

    ``motion`` is a drive's (from_s, to_s, phase) record of the interval
    (:meth:`~hil_sim.emulator.wheel.Wheel.take_motion`); the means are
    exact averages (displacement over a sub-step divided by its length),
    for consumers that need one speed per sub-step (slip noise is drawn per
    sub-step). The position at each sub-step's end is that of the phase of
    the first record ending at or after it, the start on the first record's.
    """
    out = [0.0] * n
    i = 0
    last = len(motion) - 1
    ph = motion[0][2]
    prev = ph[5] + at(ph[2], ph[3], ph[4], tick0 * h_s - ph[0], tau_s)[0]
    # at()'s displacement, inline below (the emulator's hot path with slip noise): the same
    # expression, so the same floats; (c2 tau) exp... is c2 * tau * exp... as at() groups it.
    expm1 = math.expm1
    tau = 1.0 if tau_s is None else tau_s
    start, _, c0, c1, c2, p0 = ph
    lag = c2 != 0.0 and tau_s is not None
    c2_tau = c2 * tau
    for j in range(n):
        t = (tick0 + j + 1) * h_s
        if i < last and motion[i][1] < t:
            while i < last and motion[i][1] < t:
                i += 1
            start, _, c0, c1, c2, p0 = motion[i][2]
            lag = c2 != 0.0 and tau_s is not None
            c2_tau = c2 * tau
        dt = t - start
        if lag:
            here = p0 + (c0 * dt + 0.5 * c1 * dt * dt - c2_tau * expm1(-dt / tau))
        else:
            here = p0 + (c0 * dt + 0.5 * c1 * dt * dt)
        out[j] = (here - prev) / h_s
        prev = here
    return out
