"""The paper's discrete-time path-tracking controller: w_bar, w_tilde, (17).

Implements the project's seed paper (a discrete-time path-tracking scheme
for a two-wheel differentially driven mobile robot, commuting between two
discrete-time linearising feedbacks; the project's account of it, equation
by equation, is ``docs/paper.md``): the exact discrete model (6), the laws
w_bar (11) and w_tilde (15) and the commutation (17). Equation numbers below
are the paper's.

State kept between steps is the dynamic extension (8): ``xi1``, the heading
at the previous step, and ``xi2``, the angular speed applied over the current
period (chosen one step earlier: a one-step delay on ``u2``).

Choosing eps (``switch_epsilon``) against ``T w``
-------------------------------------------------
On a path of constant turn rate ``w`` tracked exactly, ``th - vbar2``
settles to ``-2 T w``, so (17) keeps w_bar on iff ``|sin(T w)| >= eps``.
Under w_tilde the first output of w_bar (the lateral error) is internal
dynamics: it is not driven to zero, it only shrinks by a factor ``cos(T w)``
per step (on a line not at all, Theorem 4.7 case 1). So curves are tracked
exactly only where ``T |w| > eps`` (about). Near the switching surface w_bar's
gain ``1 / (2 psi sin((th - vbar2)/2)) ~ 1 / (T eps)`` is large, so a smaller
eps means larger command peaks from an offset. The default eps = 0.005 at
T = 0.05 s keeps w_bar on wherever ``|w| > 0.1 rad/s`` (radius below 3 m at
0.3 m/s: the default circle, and the figure-eight except near its crossing,
where its curvature passes through zero) and bounds that gain by
``1 / (T eps) = 4000 / s``.

Degenerate cases (never NaN or infinity out)
--------------------------------------------
- ``sin((th - vbar2)/2)`` small: (17) picks w_tilde (counted in
  ``steps_complementary``, a change of law in ``switches``). So does a
  w_bar quotient above :data:`MAX_ABS_U1_MPS` (``eps = 0`` allows that).
- ``psi = 0`` (``|T xi2| = 2 m pi``, Eq. (14)), i.e. a w_tilde quotient
  above :data:`MAX_ABS_U1_MPS` as well: no law is usable; the safe command
  ``(0, 0)``.
- Non-finite pose: the safe command ``(0, 0)``; the extension restarts from
  rest at the last good heading.
- Wheel saturation breaks the exact linearisation while it lasts; the
  extension state stays consistent (see :meth:`PaperController.applied`).
Every safe command is counted in ``fallbacks``.
"""

from __future__ import annotations

import math

from firmware_model.controller_api import (
    LAW_COMPLEMENTARY,
    LAW_FULL,
    ControllerCounters,
    ControlOutput,
)
from firmware_model.controller_config import ControllerConfig
from firmware_model.gains import (
    PaperGains,
    gains_from_poles_2,
    gains_from_poles_3,
    pole_violations,
)
from firmware_model.plant import psi
from firmware_model.reference import Reference
from firmware_model.schema import Violations, raise_if

#: A linear-speed quotient above this (m/s) is treated as a singular denominator.
MAX_ABS_U1_MPS = 1.0e6

_TWO_PI = 2.0 * math.pi
_isfinite = math.isfinite
_sin = math.sin
_cos = math.cos


def paper_gains(cfg: ControllerConfig, section: str = "controller") -> PaperGains:
    """Gains of w_bar (11) and w_tilde (15) from the poles in a controller section.

    The map from poles to gains is :mod:`firmware_model.gains` (Eqs. (12), (16));
    it lives here, beside its one user, so that ``gains`` needs no configuration.

    Raises
    ------
    ParameterError
        Listing every bad pole as ``controller.poles_full_1[1]`` etc.
    """
    v: Violations = []
    v += pole_violations(f"{section}.poles_full_1", cfg.poles_full_1, 2)
    v += pole_violations(f"{section}.poles_full_2", cfg.poles_full_2, 3)
    v += [(f"{section}.pole_comp_1", m)
          for _, m in pole_violations(f"{section}.pole_comp_1", (cfg.pole_comp_1,), 1)]
    v += pole_violations(f"{section}.poles_comp_2", cfg.poles_comp_2, 3)
    raise_if(v)
    k1, k0 = gains_from_poles_2(cfg.poles_full_1)
    m2, m1, m0 = gains_from_poles_3(cfg.poles_full_2)
    mt2, mt1, mt0 = gains_from_poles_3(cfg.poles_comp_2)
    return PaperGains(k1, k0, m2, m1, m0, float(cfg.pole_comp_1), mt2, mt1, mt0)


class PaperController:
    """w_bar (11) / w_tilde (15) with commutation (17); see the module docstring.

    Parameters
    ----------
    cfg
        Period, poles and eps. Gains follow from the poles
        (:func:`paper_gains`).
    replan_on_applied
        Re-plan ``w2`` for the angular speed the loop reports as applied
        (see :meth:`applied`); off by default.

    Raises
    ------
    ParameterError
        On poles outside Assumption 4.1, naming the key.
    """

    name = "paper"

    def __init__(self, cfg: ControllerConfig, *, replan_on_applied: bool = False) -> None:
        self.gains: PaperGains = paper_gains(cfg)
        self._replan = replan_on_applied
        self.period_s = cfg.period_s
        self.eps = cfg.switch_epsilon
        self.reset(0.0, 0.0, 0.0)

    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Robot at rest at this pose: ``xi1 = th``, ``xi2 = 0``; counters zeroed."""
        self._fresh = True
        self._reset_theta = theta_rad if _isfinite(theta_rad) else 0.0
        self._th_prev = self._reset_theta   # xi1 for the next step
        self._xi2 = 0.0                      # u2 to apply over the coming period
        self._v2 = math.nan                  # heading target th[k+2] of the last step
        self._u2_out = 0.0                   # u2 over the period since the last step
        self._last_law = ""
        self._switches = 0
        self._steps_full = 0
        self._steps_comp = 0
        self._fallbacks = 0
        self._clamps = 0

    #: What :meth:`reset` sets: the law's running state (the extension ``xi1``, ``xi2``; counters).
    RUNNING_STATE = ("_fresh", "_reset_theta", "_th_prev", "_xi2", "_v2", "_u2_out", "_last_law", "_switches",
                     "_steps_full", "_steps_comp", "_fallbacks", "_clamps")

    def take_over(self, previous: object) -> bool:
        """Continue from ``previous``'s running state (its extension ``xi1``, ``xi2``, counters) with
        these gains and eps: a gain change while moving, without a restart from rest. O(1);
        ``False`` (nothing taken) for another kind of controller or another period."""
        if (not isinstance(previous, PaperController) or type(previous) is not type(self)
                or previous.period_s != self.period_s):
            return False
        for name in self.RUNNING_STATE:
            setattr(self, name, getattr(previous, name))
        return True

    def counters(self) -> ControllerCounters:
        """Counters since the last reset."""
        return ControllerCounters(self._switches, self._steps_full, self._steps_comp,
                                  self._fallbacks, self._clamps)

    def _heading(self, theta: float, thd_k: float) -> float:
        """Continuous heading: the branch of ``theta`` nearest the expected one.

        Expected: ``th(k-1) + T u2`` with ``u2`` the angular speed applied
        over the last period (as reported by :meth:`applied`), so even a turn
        of more than pi per period is unwrapped right. On the first step after
        reset, the branch nearest the reference heading, and the reset heading
        (``xi1``) is moved to the same branch.
        """
        if self._fresh:
            self._fresh = False
            n = round((theta - thd_k) / _TWO_PI)
            th = theta - n * _TWO_PI if n else theta
            m = round((self._th_prev - th) / _TWO_PI)
            self._th_prev = self._th_prev - m * _TWO_PI if m else self._th_prev
            return th
        turns = (theta - self._th_prev - self.period_s * self._u2_out) / _TWO_PI
        if not _isfinite(turns):  # absurd inputs (~1e308): take theta as it is
            return theta
        n = round(turns)
        return theta - n * _TWO_PI if n else theta

    def step(self, k: int, x1_m: float, x2_m: float, theta_rad: float,
             reference: Reference) -> ControlOutput:
        """Command for period k: Eqs. (11), (15), (17). See the module docstring.

        Returns
        -------
        ControlOutput
            ``u1_mps = w1`` for this period and ``u2_radps = xi2`` (chosen at
            step k-1); ``w2`` becomes ``xi2`` for the next period.
        """
        T = self.period_s
        if not (_isfinite(x1_m) and _isfinite(x2_m) and _isfinite(theta_rad)):
            return self._fallback(self._last_law or LAW_COMPLEMENTARY, 0.0, 0.0, 0.0)
        i = k - reference.k_min
        if i < 1 or i + 2 >= len(reference.thd):
            self._clamps += 1
            i = min(max(i, 1), len(reference.thd) - 3)
        thd = reference.thd
        th = self._heading(theta_rad, thd[i])
        xi1 = self._th_prev
        xi2 = self._xi2
        x1, x2 = x1_m, x2_m

        # Errors at k (Eqs. (7), (13)): e = y - yd with gamma- = (th + xi1)/2.
        gm = 0.5 * (th + xi1)
        sm, cm = _sin(gm), _cos(gm)
        e1 = x1 * sm - x2 * cm - reference.y1d[i]
        et1 = x1 * cm + x2 * sm - reference.y1d_tilde[i]
        e2 = xi1 - thd[i - 1]                        # y2d[k] = thd[k-1]
        # Shifts computable from the state (Eq. (9)), gamma = th + T xi2 / 2.
        g = th + 0.5 * T * xi2
        sg, cg = _sin(g), _cos(g)
        e1_1 = x1 * sg - x2 * cg - reference.y1d[i + 1]   # e1[1]
        th_1 = th + T * xi2                               # th[k+1]
        e2_1 = th - thd[i]                                # e2[1]
        e2_2 = th_1 - thd[i + 1]                          # e2[2]
        ps = psi(xi2, T)
        G = self.gains

        # Eq. (11), heading channel: vbar2 = y2d[3] - m2 e2[2] + m1 e2[1] - m0 e2.
        vbar2 = thd[i + 2] - G.m2 * e2_2 + G.m1 * e2_1 - G.m0 * e2
        sw = _sin(0.5 * (th - vbar2))
        if abs(sw) >= self.eps:                      # Eq. (17): w_bar
            vbar1 = reference.y1d[i + 2] + G.k1 * e1_1 - G.k0 * e1
            phi = 0.5 * (vbar2 + th_1)
            num = x1 * _sin(phi) - x2 * _cos(phi) - vbar1
            den = 2.0 * ps * sw
            if abs(den) * MAX_ABS_U1_MPS > abs(num):     # Eq. (10): away from S_bar
                return self._emit(LAW_FULL, num / den, vbar2, th, e1, e2, et1)
        # Eq. (15)-(16), w_tilde: vt1 = y1d_tilde[1] + kt0 et1, heading with its own m.
        vt1 = reference.y1d_tilde[i + 1] + G.kt0 * et1
        vt2 = thd[i + 2] - G.mt2 * e2_2 + G.mt1 * e2_1 - G.mt0 * e2
        num = vt1 - x1 * cg - x2 * sg
        den = 2.0 * ps
        if abs(den) * MAX_ABS_U1_MPS > abs(num):         # Eq. (14): away from S_tilde
            return self._emit(LAW_COMPLEMENTARY, num / den, vt2, th, e1, e2, et1)
        self._th_prev = th
        return self._fallback(LAW_COMPLEMENTARY, e1, e2, et1)

    def _emit(self, law: str, w1: float, v2: float, th: float,
              e1: float, e2: float, et1: float) -> ControlOutput:
        T = self.period_s
        xi2 = self._xi2
        w2 = (v2 - th - T * xi2) / T                 # Eq. (11)/(15), second row
        if not (_isfinite(w1) and _isfinite(w2)):
            self._th_prev = th
            return self._fallback(law, e1, e2, et1)
        if law is LAW_FULL:
            self._steps_full += 1
        else:
            self._steps_comp += 1
        if self._last_law and law is not self._last_law:
            self._switches += 1
        self._last_law = law
        self._th_prev = th
        self._v2 = v2
        self._u2_out = xi2
        self._xi2 = w2
        if not _isfinite(e1 + e2 + et1):  # only with absurd poses (~1e308 m)
            e1, e2, et1 = (e if _isfinite(e) else 0.0 for e in (e1, e2, et1))
        return ControlOutput(w1, xi2, law, e1, e2, et1, False)

    def _fallback(self, law: str, e1: float, e2: float, et1: float) -> ControlOutput:
        """Safe command ``(0, 0)``; the extension continues from rest."""
        self._fallbacks += 1
        self._xi2 = 0.0
        self._u2_out = 0.0
        self._v2 = math.nan
        fin = _isfinite
        return ControlOutput(0.0, 0.0, law, e1 if fin(e1) else 0.0, e2 if fin(e2) else 0.0,
                             et1 if fin(et1) else 0.0, True)

    def applied(self, u1_mps: float, u2_radps: float) -> None:
        """Take note of the command actually applied over this period.

        ``xi2(k)`` is the applied angular speed: the heading expected at the
        next step is ``th + T u2_applied``, which picks the 2 pi branch of the
        next measured heading. The rest of the state carried to step k+1 is
        consistent with (8) whatever was applied: ``xi1 = th(k)`` is the
        *measured* heading and ``xi2(k+1) = w2(k)`` is by definition the plan
        for the next period. Only ``w2`` itself was computed for the
        commanded ``xi2(k)``; with ``replan_on_applied`` it is re-planned for
        the applied ``u2``, ``w2 = (v2 - th - T u2_applied) / T``, which still
        meets the heading target ``th[k+2] = v2``.

        Notes
        -----
        Re-planning is off by default: under sustained wheel saturation it
        winds the heading channel up (each shortfall is added to the next
        command, ``|T xi2|`` can reach the singular set (14) of ``2 pi`` and
        the controller falls back), whereas planning on the commanded ``xi2``
        lets the measured heading carry the shortfall into (12)'s error
        dynamics, which recover once the wheels are back within limits.
        Without limits both are identical. Non-finite values are ignored.
        """
        if not _isfinite(u2_radps):
            return
        self._u2_out = u2_radps
        if not (self._replan and _isfinite(self._v2)):
            return
        T = self.period_s
        w2 = (self._v2 - self._th_prev - T * u2_radps) / T
        if _isfinite(w2):
            self._xi2 = w2
