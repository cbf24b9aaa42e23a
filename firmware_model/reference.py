"""Reference trajectories sampled at the control period, with look-ahead.

The paper's laws read the reference one step back and up to three steps ahead
(``y2d[3] = thd[k+2]``, Eq. (11)); :class:`Reference` holds the samples
``(x1d, x2d, thd)`` for ``k = k_min .. k_max`` with ``k_min = -2`` and
``k_max = n_steps + 4``, the heading continuous (unwrapped), plus the
reference outputs of Eqs. (7) and (13) and a feed-forward ``(u1d, u2d)``.

Shapes (``ScenarioConfig.kind``), all starting at ``t = 0``:

``line``
    From the origin along ``line_heading_rad`` at ``speed_mps``.
``circle``
    Radius ``radius_m``, counter-clockwise, from the origin heading +X1
    (centre ``(0, radius_m)``).
``figure8``
    Lemniscate of Gerono ``(a sin p, a sin p cos p)``, ``a =
    figure8_size_m`` (half-width; the lobes' tip radius is ``a``), from the
    origin heading 45 degrees, re-parametrised to constant speed.
``waypoints``
    The polyline through ``waypoints`` with each corner replaced by a
    clothoid / arc of ``corner_radius_m`` / clothoid blend (curvature
    continuous, half the turn in the clothoids), at constant speed; before
    the first and past the last waypoint it continues straight.
``scurve``
    A straight of ``radius_m``, a 90-degree left turn and a 90-degree right
    turn (each blended like a waypoint corner, radius ``radius_m``), then
    straight on; from the origin heading +X1.
``csv``
    Poses or a path from text (see
    :func:`~firmware_model.pose_csv.parse_pose_csv`); the caller reads
    the file (this package does no I/O) and passes its text to
    :func:`build_reference`. With times, the poses are interpolated linearly
    at ``k T``, the end poses held outside the file's time span. Without
    times the rows are a *path*: the points are joined by a curvature-
    continuous spline (:class:`~firmware_model.spline_path.SplinePath`),
    driven at ``speed_mps``, heading along the path (a ``theta`` column is
    not used), straight on past its ends.
``umbmark``
    The UMBmark square, counter-clockwise then clockwise
    (:mod:`firmware_model.umbmark`), corners blended with ``corner_radius_m``.
``mission_file``
    The waypoints of a mission file, in the local frame (the caller parses
    the file and converts them: :mod:`link.runtime.mission_file`), blended
    like ``waypoints``.

The generated smooth shapes (figure8, waypoints, scurve, umbmark, mission_file and a
CSV path without times) are made exact trajectories of the model (6) by
:func:`plant_consistent`; lines and circles are exactly so already. CSV poses
with times are used as given: if they are not a trajectory of (6) at period
T (a pose sequence a differential drive cannot follow, or coarse samples
interpolated), no law can null every error.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from firmware_model.cross_track import Discs, discs, nearest_distance
from firmware_model.errors import ParameterError
from firmware_model.plant import psi
from firmware_model.pose_csv import PoseTable, parse_pose_csv, unwrap_angles
from firmware_model.reference_paths import CurvaturePath, Gerono, scurve_path, waypoint_path
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.spline_path import SplinePath
from firmware_model.umbmark import UMBMARK_SIDE_M, umbmark_path

K_MIN = -2
K_AFTER_END = 4
XTE_WINDOW = 200

#: The most steps a reference may have: bounds a run's time and memory up front (at T = 0.05 s
#: 2.8 hours; at 1 ms, 200 s). A longer scenario or mission is refused with a clear error.
MAX_REFERENCE_STEPS = 200_000

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True, eq=False)
class Reference:
    """A reference sampled at ``period_s``; index ``i`` holds step ``k = i + k_min``.

    Attributes
    ----------
    kind
        The shape's name.
    period_s
        Sampling (control) period T.
    n_steps
        Control steps of the scenario, ``k = 0 .. n_steps - 1``.
    k_min
        Step index of the first sample (``-2``).
    x1d, x2d, thd
        Reference pose per sample; ``thd`` continuous.
    y1d, y1d_tilde
        Reference outputs: ``y1d[k] = x1d sin(gd-) - x2d cos(gd-)`` and
        ``y1d_tilde[k] = x1d cos(gd-) + x2d sin(gd-)``,
        ``gd-[k] = (thd[k] + thd[k-1]) / 2`` (Eqs. (7), (13)); at the first
        sample ``thd[k-1]`` is taken as ``thd[k]``.
    u1d, u2d
        Feed-forward: the constant ``(u1, u2)`` that moves the exact model
        (6) from sample k to sample k+1 (heading exactly, chord projected on
        ``gamma``); exactly ``(v, w)`` on lines and arcs. The last sample
        repeats the previous one.
    natural_duration_s
        Time at which the shape itself ends (waypoints, scurve, csv), else
        ``None``.
    """

    kind: str
    period_s: float
    n_steps: int
    k_min: int
    x1d: tuple[float, ...]
    x2d: tuple[float, ...]
    thd: tuple[float, ...]
    y1d: tuple[float, ...]
    y1d_tilde: tuple[float, ...]
    u1d: tuple[float, ...]
    u2d: tuple[float, ...]
    natural_duration_s: float | None = None
    #: The discs of the cross-track search (:func:`~firmware_model.cross_track.discs`), built at its first call.
    _xte_bounds: Discs | None = field(default=None, init=False, repr=False, compare=False)

    @classmethod
    def from_samples(cls, kind: str, period_s: float, n_steps: int, k_min: int,
                     x1d: Sequence[float], x2d: Sequence[float], thd: Sequence[float],
                     natural_duration_s: float | None = None) -> Reference:
        """Build from pose samples, computing the derived sequences.

        Raises
        ------
        ParameterError
            On unequal lengths, too few samples or non-finite values.
        """
        n = len(x1d)
        if len(x2d) != n or len(thd) != n:
            raise ParameterError([("reference", "x1d, x2d, thd must have equal lengths")])
        if n < 4 or n_steps + 2 > n + k_min:
            raise ParameterError([("reference", f"{n} samples do not cover {n_steps} steps")])
        if not all(math.isfinite(v) for seq in (x1d, x2d, thd) for v in seq):
            raise ParameterError([("reference", "samples must be finite")])
        xs, ys, ts = tuple(map(float, x1d)), tuple(map(float, x2d)), tuple(map(float, thd))
        y1, y1t = [], []
        for i in range(n):
            gm = 0.5 * (ts[i] + ts[i - 1 if i > 0 else 0])
            s, c = math.sin(gm), math.cos(gm)
            y1.append(xs[i] * s - ys[i] * c)
            y1t.append(xs[i] * c + ys[i] * s)
        u1, u2 = [], []
        for i in range(n - 1):
            w = (ts[i + 1] - ts[i]) / period_s
            g = ts[i] + 0.5 * period_s * w
            u1.append(((xs[i + 1] - xs[i]) * math.cos(g) + (ys[i + 1] - ys[i]) * math.sin(g))
                      / (2.0 * psi(w, period_s)))
            u2.append(w)
        u1.append(u1[-1])
        u2.append(u2[-1])
        return cls(kind, period_s, n_steps, k_min, xs, ys, ts, tuple(y1), tuple(y1t),
                   tuple(u1), tuple(u2), natural_duration_s)

    @property
    def k_max(self) -> int:
        """Step index of the last sample."""
        return self.k_min + len(self.x1d) - 1

    def index(self, k: int) -> int:
        """Sample index of step k, clamped to the sampled range."""
        return min(max(k - self.k_min, 0), len(self.x1d) - 1)

    def pose(self, k: int) -> Pose:
        """Reference pose ``(x1d, x2d, thd)`` at step k (clamped)."""
        i = self.index(k)
        return self.x1d[i], self.x2d[i], self.thd[i]

    def speeds(self, k: int) -> tuple[float, float]:
        """Feed-forward ``(u1d_mps, u2d_radps)`` over period k (clamped)."""
        i = self.index(k)
        return self.u1d[i], self.u2d[i]

    def cross_track_error(self, x1: float, x2: float, k_hint: int, *,
                          window: int = XTE_WINDOW) -> float:
        """Distance (m) from ``(x1, x2)`` to the reference path near ``k_hint``.

        The path is the polyline through the samples ``k_min .. k_max``
        (it does not extend before the first or past the last sample);
        segments within ``window`` samples of ``k_hint`` are searched, so a
        self-crossing path (figure-eight) is not confused with its other
        branch.

        Notes
        -----
        The polyline departs from a curved path by at most its sagitta
        ``(u1d T)**2 kappa / 8`` (2.8e-5 m at 0.3 m/s, T = 0.05 s, 1 m
        radius); at the samples themselves it is exact.
        """
        last = len(self.x1d) - 2
        i_hint = k_hint - self.k_min
        i0 = min(max(i_hint - window, 0), last)
        i1 = min(max(i_hint + window, 0), last)
        bounds = self._xte_bounds
        if bounds is None:  # once per reference: a frozen record, the discs are a cache of its samples
            bounds = discs(self.x1d, self.x2d)
            object.__setattr__(self, "_xte_bounds", bounds)
        # The segment at the hint first, then the window; far segments and blocks of them skipped
        # (firmware_model.cross_track): the result is exactly that of the plain scan over the window.
        return nearest_distance(self.x1d, self.x2d, bounds, x1, x2, min(max(i_hint, i0), i1), i0, i1)


def initial_pose(scenario: ScenarioConfig, reference: Reference) -> Pose:
    """The robot's start: the reference pose at k = 0 plus the world-frame offsets."""
    x, y, th = reference.pose(0)
    return (x + scenario.initial_offset_x1_m, y + scenario.initial_offset_x2_m,
            th + scenario.initial_offset_theta_rad)


# ---------------------------------------------------------------- CSV poses


def _csv_sampler(table: PoseTable, speed_mps: float) -> tuple[Callable[[float], Pose], float]:
    """Pose at time t: a path at ``speed_mps`` (no times), else linear interpolation of the poses.

    Timed poses are held before their start and after their end.
    """
    if table.t_s is None:
        path = SplinePath(list(zip(table.x_m, table.y_m, strict=True)))

        def along(t: float) -> Pose:
            return path.at_arclength(speed_mps * t)

        return along, path.length_m / speed_mps
    assert table.theta_rad is not None  # the parser requires theta with t
    times = [t - table.t_s[0] for t in table.t_s]
    xs, ys, ths = table.x_m, table.y_m, table.theta_rad

    def at(t: float) -> Pose:
        if t <= 0.0:
            return xs[0], ys[0], ths[0]
        if t >= times[-1]:
            return xs[-1], ys[-1], ths[-1]
        j = bisect.bisect_right(times, t) - 1
        f = (t - times[j]) / (times[j + 1] - times[j])
        return (xs[j] + f * (xs[j + 1] - xs[j]), ys[j] + f * (ys[j + 1] - ys[j]),
                ths[j] + f * (ths[j + 1] - ths[j]))

    return at, times[-1]


# ---------------------------------------------------------------- builder

def build_reference(scenario: ScenarioConfig, period_s: float, *,
                    csv_text: str | None = None,
                    mission_points: Sequence[tuple[float, float]] | None = None) -> Reference:
    """Sample the scenario's reference at ``period_s``.

    Parameters
    ----------
    scenario
        The scenario; ``kind`` picks the shape.
    period_s
        Control period T (s).
    csv_text
        For ``kind = "csv"``: the text of the file ``scenario.csv_path``.
    mission_points
        For ``kind = "mission_file"``: the waypoints of ``scenario.mission_path``
        in the local frame ``(x1_m, x2_m)``.

    Raises
    ------
    ParameterError
        When the shape cannot be built (corner radius too large for the
        waypoints, CSV text missing or malformed, ...), naming the key.
    """
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ParameterError([("controller.period_s", f"must be > 0, got {period_s!r}")])
    steps = scenario.duration_s / period_s
    if not steps <= MAX_REFERENCE_STEPS:
        raise ParameterError([("scenario.duration_s", f"{scenario.duration_s:g} s at a period of {period_s:g} s is "
                               f"{steps:.3g} steps, above the {MAX_REFERENCE_STEPS} a reference may have "
                               "(a shorter duration or a longer period)")])
    n_steps = max(1, round(steps))
    v = scenario.speed_mps
    natural: float | None = None
    unwrap = False
    # Lines and arcs are exact chords already; timed CSV poses are used as given.
    consistent = scenario.kind not in ("line", "circle", "csv")
    at: Callable[[float], Pose]
    if scenario.kind == "line":
        h = scenario.line_heading_rad
        ch, sh = math.cos(h), math.sin(h)

        def at(t: float) -> Pose:
            return v * t * ch, v * t * sh, h
    elif scenario.kind == "circle":
        r = scenario.radius_m
        w = v / r

        def at(t: float) -> Pose:
            return r * math.sin(w * t), r * (1.0 - math.cos(w * t)), w * t
    elif scenario.kind == "figure8":
        curve = Gerono(scenario.figure8_size_m)
        unwrap = True

        def at(t: float) -> Pose:
            return curve.at_arclength(v * t)
    elif scenario.kind in ("waypoints", "scurve", "mission_file", "umbmark"):
        path: CurvaturePath
        if scenario.kind == "waypoints":
            path = waypoint_path(scenario.waypoints, scenario.corner_radius_m)
        elif scenario.kind == "umbmark":
            path = umbmark_path(UMBMARK_SIDE_M, scenario.corner_radius_m)
        elif scenario.kind == "scurve":
            path = scurve_path(scenario.radius_m)
        else:
            path = _mission_path(mission_points, scenario.corner_radius_m)
        natural = path.length_m / v

        def at(t: float) -> Pose:
            return path.at_arclength(v * t)
    elif scenario.kind == "csv":
        if csv_text is None:
            raise ParameterError([("scenario.csv_path", "kind = \"csv\" needs the file's text "
                                   "(csv_text); firmware_model does no file I/O")])
        table = parse_pose_csv(csv_text)
        at, natural = _csv_sampler(table, v)
        unwrap = consistent = table.t_s is None
    else:  # ScenarioConfig validates kind; a new kind without a builder is a bug here
        raise ParameterError([("scenario.kind", f"no reference builder for {scenario.kind!r}")])
    ks = range(K_MIN, n_steps + K_AFTER_END + 1)
    poses = [at(k * period_s) for k in ks]
    xs, ys, ths = [p[0] for p in poses], [p[1] for p in poses], [p[2] for p in poses]
    if unwrap:
        ths = unwrap_angles(ths)
    if consistent:
        xs, ys = plant_consistent(xs, ys, ths, anchor=-K_MIN)
    return Reference.from_samples(scenario.kind, period_s, n_steps, K_MIN, xs, ys, ths, natural)


def _mission_path(points: Sequence[tuple[float, float]] | None, corner_radius_m: float) -> CurvaturePath:
    """The blended path through a mission file's waypoints (items 1..n; item 0 is home).

    A bad waypoint is reported under ``scenario.mission_path`` with its item
    number in the file; a corner radius too large, under ``scenario.corner_radius_m``.
    """
    key = "scenario.mission_path"
    if points is None:
        raise ParameterError([(key, "kind = \"mission_file\" needs the file's waypoints "
                               "(mission_points); firmware_model does no file I/O")])
    if len(points) < 2:
        raise ParameterError([(key, f"a path needs at least two waypoints after home, the file has {len(points)}")])
    try:
        return waypoint_path(points, corner_radius_m)
    except ParameterError as exc:
        renamed: list[tuple[str, str]] = []
        for k, message in exc.violations:
            if k.startswith("scenario.waypoints["):
                index = int(k.removeprefix("scenario.waypoints[").rstrip("]"))
                k, message = key, f"mission item {index + 1} {message}"
            renamed.append((k, message))
        raise ParameterError(renamed) from None


def plant_consistent(xs: Sequence[float], ys: Sequence[float], ths: Sequence[float],
                     anchor: int = 0) -> tuple[list[float], list[float]]:
    """Positions re-integrated so the samples are a trajectory of the model (6).

    The robot's chord over a period always points along its mid heading
    ``gamma = (th[k] + th[k+1]) / 2``; samples of a curve whose curvature
    varies do not quite (by about ``ds**2 dkappa/ds / 12`` rad), and then no
    law can null every error: w_bar (11) nulls ``e1`` and ``e2`` and the
    along-track error is left to wander (~1e-5 m on the default figure-eight).
    So the reference is a *robot* driven by (6) through sample ``anchor``
    (kept exactly), forward and backward: ``u2 = (th[k+1] - th[k]) / T`` keeps
    the headings exactly, and ``u1`` is chosen each step so the chord ends
    level (along ``gamma``) with the target sample. What is left is a lateral
    departure from the target curve that grows with its curvature rate
    (about 1e-7 m per step on the default figure-eight, 4e-6 m after the
    default waypoints' two corners).
    """
    n = len(xs)
    qx, qy = [float(v) for v in xs], [float(v) for v in ys]
    for k in range(anchor, n - 1):          # forward from the anchor
        g = 0.5 * (ths[k] + ths[k + 1])     # = th[k] + T u2 / 2
        cg, sg = math.cos(g), math.sin(g)
        along = (xs[k + 1] - qx[k]) * cg + (ys[k + 1] - qy[k]) * sg   # = 2 u1 psi
        qx[k + 1], qy[k + 1] = qx[k] + along * cg, qy[k] + along * sg
    for k in range(anchor - 1, -1, -1):     # backward from the anchor
        g = 0.5 * (ths[k] + ths[k + 1])
        cg, sg = math.cos(g), math.sin(g)
        along = (qx[k + 1] - xs[k]) * cg + (qy[k + 1] - ys[k]) * sg
        qx[k], qy[k] = qx[k + 1] - along * cg, qy[k + 1] - along * sg
    return qx, qy
