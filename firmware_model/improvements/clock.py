"""The reference read at a fractional step: arc interpolation and a slower clock.

Time scaling replaces the reference's step index ``k`` by a clock ``s`` (in
reference steps, a float) that advances by a rate ``r`` in [0, 1] per control
period: ``s[k+1] = s[k] + r[k]``. The reference between two samples is read
on the circular arc that joins them: the samples are a trajectory of the
exact model (6) (see :func:`firmware_model.reference.plant_consistent`), so
between samples i and i+1 the path *is* that arc, and a point a fraction
``f`` along it is a point of the same path. With ``r = 1`` and an integer
clock the samples are returned unchanged, bit for bit.

:func:`feedforward_rate_caps` turns the wheel limits into a largest rate per
sample from the reference's own feed-forward (what the wheels need just to
follow the path at that rate), with a backward pass so that the clock can
slow down in time for a sharp corner instead of meeting it at full speed.
"""

from __future__ import annotations

import math

from firmware_model.reference import Reference

Pose = tuple[float, float, float]

_sin = math.sin
_cos = math.cos


def arc_fraction(f: float, dth: float) -> float:
    """Chord length a fraction ``f`` along an arc of turn ``dth``, over the whole chord.

    ``sin(f dth / 2) / sin(dth / 2)``; ``f`` on a straight (``dth = 0``),
    through a series near 0 (no branch on ``dth == 0``).
    """
    h = 0.5 * dth
    if -1e-3 < h < 1e-3:
        # sin(f h)/sin(h) = f (1 + h^2 (1 - f^2) / 6 + O(h^4)); the O(h^4)
        # term is below 1e-13 relative here.
        return f * (1.0 + h * h * (1.0 - f * f) / 6.0)
    return _sin(f * h) / _sin(h)


def pose_at(reference: Reference, s: float) -> Pose:
    """Reference pose at fractional step ``s`` (clamped to the sampled range).

    Notes
    -----
    Between samples ``i`` and ``i+1`` the pose moves on the arc joining them:
    heading ``th_i + f dth``, position ``P_i + c(f) (cos g, sin g)`` with
    ``g = th_i + f dth / 2`` and ``c(f) = |P_{i+1} - P_i| arc_fraction(f,
    dth)``. At an integer ``s`` the sample itself.
    """
    x1d, x2d, thd = reference.x1d, reference.x2d, reference.thd
    pos = s - reference.k_min
    last = len(thd) - 1
    if pos <= 0.0:
        return x1d[0], x2d[0], thd[0]
    if pos >= last:
        return x1d[last], x2d[last], thd[last]
    i = int(pos)
    f = pos - i
    if f == 0.0:
        return x1d[i], x2d[i], thd[i]
    th0 = thd[i]
    dth = thd[i + 1] - th0
    dx, dy = x1d[i + 1] - x1d[i], x2d[i + 1] - x2d[i]
    chord = math.sqrt(dx * dx + dy * dy) * arc_fraction(f, dth)
    g = th0 + 0.5 * f * dth
    return x1d[i] + chord * _cos(g), x2d[i] + chord * _sin(g), th0 + f * dth


#: Share of the time-scaling budget the feed-forward may take; the rest is
#: left to the feedback (errors, lag) so that a corner does not leave it none.
FEEDFORWARD_SHARE = 0.8
#: Further share for the feed-forward's *change* at a corner: the heading
#: channel (12) reads the reference two steps ahead and its u2 lags one step
#: (Eq. (8)), so at a sharp corner the law's own turn-rate steps are larger
#: than the feed-forward's; measured on the bench's square at T = 0.05 s.
ACCEL_SHARE = 0.5


def feedforward_wheels(reference: Reference, wheel_radius_m: float,
                       track_width_m: float) -> tuple[list[float], list[float]]:
    """Feed-forward wheel speeds ``(left, right)`` per sample at clock rate 1 (rad/s)."""
    half_b = 0.5 * track_width_m
    r = wheel_radius_m
    left = [(u1 - u2 * half_b) / r for u1, u2 in zip(reference.u1d, reference.u2d, strict=True)]
    right = [(u1 + u2 * half_b) / r for u1, u2 in zip(reference.u1d, reference.u2d, strict=True)]
    return left, right


def feedforward_rate_caps(reference: Reference, wheel_radius_m: float, track_width_m: float,
                          max_wheel_speed_radps: float | None,
                          max_wheel_accel_radps2: float | None,
                          margin: float) -> tuple[list[float], float]:
    """Largest clock rate per sample that keeps the reference's feed-forward within the limits.

    :func:`wheel_rate_caps` of :func:`feedforward_wheels`; ``caps[i]`` is for
    sample i (step ``i + k_min``).
    """
    left, right = feedforward_wheels(reference, wheel_radius_m, track_width_m)
    return wheel_rate_caps(left, right, reference.period_s, max_wheel_speed_radps,
                           max_wheel_accel_radps2, margin)


def wheel_rate_caps(left: list[float], right: list[float], period_s: float,
                    max_wheel_speed_radps: float | None, max_wheel_accel_radps2: float | None,
                    margin: float) -> tuple[list[float], float]:
    """Largest clock rate per unit clock step for feed-forward wheel speeds at rate 1.

    Parameters
    ----------
    left, right
        Feed-forward wheel speeds (rad/s) at clock rate 1, one per unit step
        of the clock.
    period_s
        The control period T.
    max_wheel_speed_radps, max_wheel_accel_radps2
        Wheel limits (``None``: no limit).
    margin
        Fraction of each limit the command may use; the feed-forward gets
        :data:`FEEDFORWARD_SHARE` of it, the rest is left to the feedback.

    Returns
    -------
    caps, dr
        ``caps[i]`` in [0, 1], and the largest change of the rate per period
        (:func:`rate_step_limit`).

    Notes
    -----
    At rate r the feed-forward wheel speeds are ``r W_i`` (``W_i`` the
    larger of ``|left|, |right|`` at rate 1), so the speed cap is ``b w_max /
    W_i`` with ``b = FEEDFORWARD_SHARE margin``. Per period the clock
    crosses r steps, so the feed-forward wheel speeds change by about
    ``r^2 dW_i`` (``dW_i`` the larger wheel's change from step i to i+1 at
    rate 1): the acceleration cap is ``sqrt(ACCEL_SHARE b a_max T / dW_i)``.
    The rate itself may change by ``dr`` per period, and one step is crossed
    in ``1 / r`` periods, so a backward pass makes ``cap[i] <= cap[i+1] + dr
    / max(cap[i+1], dr)``: the clock slows down *before* a corner, not in it.
    A forward pass does the same for speeding up again.
    """
    n = len(left)
    b = FEEDFORWARD_SHARE * margin
    W = [max(abs(a), abs(c)) for a, c in zip(left, right, strict=True)]
    caps = [1.0] * n
    if max_wheel_speed_radps is not None:
        lim = b * max_wheel_speed_radps
        caps = [min(1.0, lim / w) if w > 0.0 else 1.0 for w in W]
    dr = rate_step_limit(W, period_s, max_wheel_accel_radps2, b)
    if max_wheel_accel_radps2 is not None:
        budget = b * max_wheel_accel_radps2 * period_s
        for i in range(n - 1):
            dw = max(abs(left[i + 1] - left[i]), abs(right[i + 1] - right[i]))
            if dw > 0.0:
                cap = min(1.0, math.sqrt(ACCEL_SHARE * budget / dw))
                caps[i] = min(caps[i], cap)
                caps[i + 1] = min(caps[i + 1], cap)
    if dr < 1.0:
        for i in range(n - 2, -1, -1):
            nxt = caps[i + 1]
            caps[i] = min(caps[i], nxt + dr / max(nxt, dr))
        for i in range(1, n):
            prv = caps[i - 1]
            caps[i] = min(caps[i], prv + dr / max(prv, dr))
    return caps, dr


def rate_step_limit(W: list[float], period_s: float, max_wheel_accel_radps2: float | None,
                    margin: float) -> float:
    """Largest change of the clock rate per period that the acceleration limit allows.

    ``margin a_max T / max(W)`` (1.0 without a limit or a moving reference).
    """
    peak = max(W, default=0.0)
    if max_wheel_accel_radps2 is None or peak <= 0.0:
        return 1.0
    return min(1.0, margin * max_wheel_accel_radps2 * period_s / peak)


def next_rate(s: float, rate: float, cap: float, dr: float, *, snap_step: float) -> float:
    """The clock's next rate: ``min(cap, rate + dr, 1)``, nudged to land on a sample.

    Once the rate is back at 1, it is changed by at most ``snap_step`` (up
    or down, whichever is nearer) until the clock lands on a sample, where
    the reference is exactly a trajectory of (6).
    """
    r = max(0.0, min(cap, rate + dr, 1.0))
    if r == 1.0:
        frac = s - math.floor(s)
        if frac > 1e-9:
            r = 1.0 - min(frac, snap_step) if frac < 0.5 else 1.0 + min(1.0 - frac, snap_step)
    return r


def advance(s: float, rate: float) -> float:
    """``s + rate``, snapped onto a sample within rounding."""
    s += rate
    r = round(s)
    return float(r) if abs(s - r) < 1e-9 else s
