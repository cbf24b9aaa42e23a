"""The wheel-odometry process model with the robot's geometry as states, and its Jacobians.

The state is ``s = (x1, x2, theta, r_left, r_right, b)``: the pose of the
axle midpoint and the geometry the encoders are read with (each wheel's
radius and the track width). Over one encoder sample the wheels turn by
``(dphi_left, dphi_right)`` rad; with each wheel's speed held over the
sample (the zero-order hold of (6)) the midpoint runs the exact arc of
:func:`firmware_model.odometry.integrate_arc`, now with a radius per wheel:

    d      = (r_left dphi_left + r_right dphi_right) / 2
    dtheta = (r_right dphi_right - r_left dphi_left) / b
    x1+    = x1 + d c(dtheta) cos(theta + dtheta / 2)          (and sin for x2)
    theta+ = theta + dtheta,

where ``c(a) = sin(a / 2) / (a / 2)`` is ``2 psi(a, 1)`` of (6). The
Jacobians below are of this map with respect to the state (``F``) and to
the two wheel increments (``G``, through which encoder noise and slip
enter). Plain floats and :mod:`math`: this runs for every encoder sample.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

State = tuple[float, float, float, float, float, float]

# |a/2| below which c(a) and c'(a) use their Taylor series (first omitted term ~1e-18 relative).
_SERIES = 0.05


def chord_factor(dtheta: float) -> tuple[float, float]:
    """``c(a) = sin(a/2)/(a/2)`` and its derivative ``dc/da`` at ``a = dtheta``.

    Notes
    -----
    Continuous through ``a = 0`` (``c = 1``, ``c' = 0``) by the series
    ``c = 1 - u^2/6 + u^4/120 - u^6/5040``, ``dc/du = -u/3 + u^3/30 - u^5/840``
    with ``u = a/2``, used for ``|u| < 0.05``.
    """
    u = 0.5 * dtheta
    if -_SERIES < u < _SERIES:
        u2 = u * u
        c = 1.0 - u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0))
        dc_du = -u / 3.0 * (1.0 - u2 / 10.0 * (1.0 - u2 / 28.0))
    else:
        s, co = math.sin(u), math.cos(u)
        c = s / u
        dc_du = (u * co - s) / (u * u)
    return c, 0.5 * dc_du


def step(s: State, dphi_left_rad: float, dphi_right_rad: float) -> State:
    """The state after the wheels turned by ``(dphi_left, dphi_right)`` rad (the arc above)."""
    x1, x2, th, rl, rr, b = s
    dl = rl * dphi_left_rad
    dr = rr * dphi_right_rad
    d = 0.5 * (dl + dr)
    dth = (dr - dl) / b
    c, _ = chord_factor(dth)
    g = th + 0.5 * dth
    chord = d * c
    return (x1 + chord * math.cos(g), x2 + chord * math.sin(g), th + dth, rl, rr, b)


def advance(s: State, samples: Iterable[tuple[float, float, float]]) -> State:
    """``s`` after each ``(time, dphi_left, dphi_right)`` of ``samples`` in turn: :func:`step` for each, inline.

    The same arithmetic in the same order as :func:`step` (the same floats),
    without two calls and a tuple per sample: this runs for every encoder
    sample, and again for each one a late measurement replays.
    """
    x1, x2, th, rl, rr, b = s
    cos, sin = math.cos, math.sin
    for _, dphi_left, dphi_right in samples:
        dl = rl * dphi_left
        dr = rr * dphi_right
        d = 0.5 * (dl + dr)
        dth = (dr - dl) / b
        u = 0.5 * dth
        if -_SERIES < u < _SERIES:
            u2 = u * u
            c = 1.0 - u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0))
        else:
            c = sin(u) / u
        g = th + 0.5 * dth
        chord = d * c
        x1 = x1 + chord * cos(g)
        x2 = x2 + chord * sin(g)
        th = th + dth
    return (x1, x2, th, rl, rr, b)


def jacobians(s: State, dphi_left_rad: float, dphi_right_rad: float
              ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The non-trivial entries of ``F = ds+/ds`` and ``G = ds+/d(dphi_left, dphi_right)``.

    Returns
    -------
    F_rows, G_rows
        ``F_rows``: the 11 entries ``dx1+/d(theta, r_left, r_right, b)``,
        ``dx2+/d(...)`` and ``dtheta+/d(r_left, r_right, b)`` in that order
        (``F`` is the identity elsewhere). ``G_rows``: the six entries
        ``d(x1+, x2+, theta+)/d(dphi_left, dphi_right)``, row by row (the
        geometry does not depend on the increments).
    """
    _, _, th, rl, rr, b = s
    dl = rl * dphi_left_rad
    dr = rr * dphi_right_rad
    d = 0.5 * (dl + dr)
    dth = (dr - dl) / b
    c, dc = chord_factor(dth)
    g = th + 0.5 * dth
    cg, sg = math.cos(g), math.sin(g)
    chord = d * c
    ccg, csg = chord * cg, chord * sg
    # Each parameter q moves (d, dtheta) by (dd, ddth); the arc then moves by
    #   dx1 = (dd c + d c' ddth) cos g - chord sin g ddth / 2   (and x2 likewise), dtheta+ = ddth,
    # with dd, ddth = (dphi_l/2, -dphi_l/b) for r_left, (dphi_r/2, dphi_r/b) for r_right,
    # (0, -dtheta/b) for b, (r_l/2, -r_l/b) for dphi_left and (r_r/2, r_r/b) for dphi_right.
    ib = 1.0 / b
    ddc = d * dc
    hcsg, hccg = 0.5 * csg, 0.5 * ccg
    hl, tl = 0.5 * dphi_left_rad, -dphi_left_rad * ib
    hr, tr = 0.5 * dphi_right_rad, dphi_right_rad * ib
    tb = -dth * ib
    il, jl = 0.5 * rl, -rl * ib
    ir, jr = 0.5 * rr, rr * ib
    # dd c + d c' ddth for each (dd, ddth) above (inline: this runs every cycle and for each replayed node).
    ql = hl * c + ddc * tl
    qr = hr * c + ddc * tr
    qb = 0.0 * c + ddc * tb
    qil = il * c + ddc * jl
    qir = ir * c + ddc * jr
    F_rows = (-csg, ql * cg - hcsg * tl, qr * cg - hcsg * tr, qb * cg - hcsg * tb,
              ccg, ql * sg + hccg * tl, qr * sg + hccg * tr, qb * sg + hccg * tb,
              tl, tr, tb)
    G_rows = (qil * cg - hcsg * jl, qir * cg - hcsg * jr, qil * sg + hccg * jl, qir * sg + hccg * jr, jl, jr)
    return F_rows, G_rows
