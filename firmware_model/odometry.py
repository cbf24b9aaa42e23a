"""Encoder odometry by exact arcs: the model (6) driven by wheel increments.

Over one update the wheels turn by ``dphi_left, dphi_right`` (rad at the
wheel). Assuming each wheel's speed constant over the interval (the same
zero-order hold as (6)), the axle midpoint runs a circular arc of length
``d = r (dphi_left + dphi_right) / 2`` while the heading turns by
``dtheta = r (dphi_right - dphi_left) / b``. That is (6) with ``u1 T = d``
and ``u2 T = dtheta``:

    x1+ = x1 + 2 d psi1(dtheta) cos(theta + dtheta / 2),   (and sin for x2)
    theta+ = theta + dtheta,

where ``2 psi1(dtheta) = 2 sin(dtheta / 2) / dtheta`` is
:func:`~firmware_model.plant.psi` at ``T = 1`` (1 at ``dtheta = 0``, no
branch). Straight runs, arcs, spins in place (``d = 0``) and reversing are
one formula; heading stays continuous (not wrapped).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from firmware_model.plant import psi

_isfinite = math.isfinite
Pose = tuple[float, float, float]


def integrate_arc(x1: float, x2: float, theta: float, dphi_left_rad: float,
                  dphi_right_rad: float, wheel_radius_m: float,
                  track_width_m: float, wheel_radius_right_m: float | None = None) -> Pose:
    """Pose after the wheels turned by ``(dphi_left, dphi_right)`` rad.

    ``wheel_radius_m`` is both wheels' radius, or the left one's when
    ``wheel_radius_right_m`` gives the right one's.

    Notes
    -----
    Exact for constant wheel speeds over the interval, for any increment.
    """
    d_left = wheel_radius_m * dphi_left_rad
    d_right = (wheel_radius_m if wheel_radius_right_m is None else wheel_radius_right_m) * dphi_right_rad
    d = 0.5 * (d_left + d_right)
    dth = (d_right - d_left) / track_width_m
    chord = 2.0 * d * psi(dth, 1.0)
    g = theta + 0.5 * dth
    return x1 + chord * math.cos(g), x2 + chord * math.sin(g), theta + dth


def wrapped_delta(new: float, old: float, modulus: float | None) -> float:
    """``new - old`` for a counter that wraps every ``modulus`` units.

    The result is brought into ``[-modulus/2, modulus/2)``, so it is right
    whenever the true change is less than half a modulus in magnitude.
    ``modulus = None``: no wrap, the plain difference.

    Examples: a signed int32 count ``2**31 - 10 -> -2**31 + 5`` with modulus
    ``2**32`` gives ``+15``; an angle in turns kept in ``[0, 1)``,
    ``0.98 -> 0.01`` with modulus ``1.0`` gives ``+0.03``.
    """
    d = new - old
    if modulus is None:
        return d
    half = 0.5 * modulus
    if -half <= d < half:
        return d
    if isinstance(new, int) and isinstance(old, int) and isinstance(modulus, int):
        return (d + modulus // 2) % modulus - modulus // 2    # exact for integer counters
    return (d + half) % modulus - half


class EncoderOdometry:
    """Pose from two wheel counters by exact arcs.

    Parameters
    ----------
    wheel_radius_m, track_width_m
        Geometry (``wheel_radius_m``: the left wheel's when ``wheel_radius_right_m`` is given).
    rad_per_unit
        Wheel radians per counter unit: 1.0 for counters already in rad at
        the wheel; ``2 pi`` for turns; ``2 pi / (cpr * gear)`` for counts.
        Direction signs belong in the counters (or a negative value here).
    counter_modulus
        Counter wrap period in counter units, ``None`` if the counters never
        wrap (e.g. ``2**32`` for int32/uint32 counts, ``1.0`` for an angle in
        turns kept in ``[0, 1)``). Updates must then come often enough that a
        wheel turns less than half a modulus between them.

    Notes
    -----
    The first :meth:`update` after :meth:`reset` only takes the counters as
    the origin. Non-finite counter values are rejected (counted in
    :attr:`rejected`) and the pose is kept; the next good reading then
    carries the whole increment since the last good one.
    """

    def __init__(self, wheel_radius_m: float, track_width_m: float, *,
                 rad_per_unit: float = 1.0, counter_modulus: float | None = None,
                 wheel_radius_right_m: float | None = None) -> None:
        self.wheel_radius_m = wheel_radius_m
        self.wheel_radius_right_m = wheel_radius_right_m
        self.track_width_m = track_width_m
        self.rad_per_unit = rad_per_unit
        self.counter_modulus = counter_modulus
        self.rejected = 0
        self.reset(0.0, 0.0, 0.0)

    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Set the pose; the next update's counters become the origin."""
        self._pose: Pose = (x1_m, x2_m, theta_rad)
        self._last: tuple[float, float] | None = None

    @property
    def pose(self) -> Pose:
        """Current ``(x1_m, x2_m, theta_rad)``."""
        return self._pose

    def update(self, left_count: float, right_count: float) -> Pose:
        """Integrate the counters' change since the previous update."""
        if not (_isfinite(left_count) and _isfinite(right_count)):
            self.rejected += 1
            return self._pose
        if self._last is None:
            self._last = (left_count, right_count)
            return self._pose
        m = self.counter_modulus
        dl = wrapped_delta(left_count, self._last[0], m) * self.rad_per_unit
        dr = wrapped_delta(right_count, self._last[1], m) * self.rad_per_unit
        self._last = (left_count, right_count)
        x1, x2, th = self._pose
        self._pose = integrate_arc(x1, x2, th, dl, dr, self.wheel_radius_m, self.track_width_m,
                                   self.wheel_radius_right_m)
        return self._pose

    def update_many(self, samples: Iterable[tuple[float, float, float]]) -> Pose:
        """:meth:`update` with the counters of each ``(time, left, right)`` of ``samples`` in turn.

        The same arithmetic in the same order (the same pose), in one call
        for a cycle's samples: this runs for every encoder sample.
        """
        m, k = self.counter_modulus, self.rad_per_unit
        r, b, r_right = self.wheel_radius_m, self.track_width_m, self.wheel_radius_right_m
        last = self._last
        x1, x2, th = self._pose
        for _, left, right in samples:
            if not (_isfinite(left) and _isfinite(right)):
                self.rejected += 1
                continue
            if last is not None:
                if m is None:
                    dl, dr = (left - last[0]) * k, (right - last[1]) * k
                else:
                    dl, dr = wrapped_delta(left, last[0], m) * k, wrapped_delta(right, last[1], m) * k
                x1, x2, th = integrate_arc(x1, x2, th, dl, dr, r, b, r_right)
            last = (left, right)
        self._last = last
        self._pose = (x1, x2, th)
        return self._pose


Sample = tuple[float, float]


def plausible_increment(last: tuple[float, float] | None, t_last: float | None,
                        angles: tuple[float, float], t: float, max_wheel_speed_radps: float | None) -> bool:
    """Whether the wheel angles moved from ``last`` (at ``t_last``) no faster than the wheels can turn.

    Allowed: twice the wheel speed limit over the time between the samples
    (at least 10 ms), plus 0.05 rad for quantisation and noise. Without an
    earlier sample or a wheel speed limit every increment is plausible;
    NaN never is.
    """
    if last is None or t_last is None or max_wheel_speed_radps is None:
        return True
    allowed = 2.0 * max_wheel_speed_radps * max(t - t_last, 0.01) + 0.05
    return abs(angles[0] - last[0]) <= allowed and abs(angles[1] - last[1]) <= allowed


def _window(samples: Sequence[Sample], after_s: float) -> Sequence[Sample]:
    """The samples after ``after_s`` with the one before them (the tail of ``samples``)."""
    i = len(samples) - 1
    while i > 0 and samples[i - 1][0] > after_s:
        i -= 1
    return samples[max(i - 1, 0):]


def paired_samples(left: Sequence[Sample], right: Sequence[Sample],
                   after_s: float) -> list[tuple[float, float, float]]:
    """``(time, left angle, right angle)`` of the encoder samples both wheels took after ``after_s``.

    ``left`` and ``right`` are ``(time, angle)`` samples, oldest first. A
    left sample is paired with the right one nearest in time, when they are
    closer than 0.4 of the smallest spacing between a wheel's samples since
    ``after_s`` (the two drives stream on the same clock; their frames
    arrive a little apart). Each wheel's newest sample is left out: the
    caller integrates it last, so the odometry ends exactly where
    integrating the newest sample alone would have. ``[]`` when the samples
    cannot be paired so. The work is in the samples since ``after_s``, not
    in the length of the history (this runs every cycle).

    Notes
    -----
    Between two updates the odometry takes each wheel's speed as constant
    (the arc of :func:`integrate_arc`). Updated once per control period from
    the newest sample only, a hard acceleration within the period (a re-join
    from rest at T = 0.2 s) bends that arc: 4.4 mm of position error on the
    emulated drives. Integrating every sample shortens the arcs to the
    encoder stream's period.
    """
    wl, wr = _window(left, after_s), _window(right, after_s)
    ls = [s for s in wl[:-1] if s[0] > after_s]
    rs = [s for s in wr[:-1] if s[0] > after_s]
    if not ls or not rs:
        return []
    gaps = [b[0] - a[0] for seq in (wl, wr) for a, b in zip(seq, seq[1:], strict=False) if b[0] > a[0]]
    if not gaps:
        return []
    tol = 0.4 * min(gaps)
    out: list[tuple[float, float, float]] = []
    j = 0
    for t, a in ls:
        while j < len(rs) and rs[j][0] < t - tol:
            j += 1
        if j < len(rs) and abs(rs[j][0] - t) <= tol:
            out.append((min(t, rs[j][0]), a, rs[j][1]))
            j += 1
    return out


def timed_samples_between(left: Sequence[Sample], right: Sequence[Sample], last: tuple[float, float],
                          t_last: float, max_wheel_speed_radps: float | None) -> list[tuple[float, float, float]]:
    """``(time, left angle, right angle)`` to integrate before the newest sample: :func:`paired_samples`
    after ``t_last``, each a :func:`plausible_increment` from the one before (from ``last`` for the
    first); ``[]`` if one is not (a corrupt sample: the newest alone is integrated then)."""
    pairs = paired_samples(left, right, t_last)
    if max_wheel_speed_radps is None:
        return pairs
    # plausible_increment inline (the same arithmetic): this runs for every encoder sample.
    two_v = 2.0 * max_wheel_speed_radps
    (p_l, p_r), t_prev = last, t_last
    for t, a_l, a_r in pairs:
        allowed = two_v * max(t - t_prev, 0.01) + 0.05
        if not (abs(a_l - p_l) <= allowed and abs(a_r - p_r) <= allowed):
            return []
        p_l, p_r, t_prev = a_l, a_r, t
    return pairs


def samples_between(left: Sequence[Sample], right: Sequence[Sample], last: tuple[float, float],
                    t_last: float, max_wheel_speed_radps: float | None) -> list[tuple[float, float]]:
    """The wheel angles of :func:`timed_samples_between`, without their times."""
    return [(a_l, a_r) for _, a_l, a_r in timed_samples_between(left, right, last, t_last, max_wheel_speed_radps)]
