"""The interface every tracking controller implements, and its factory.

The controllers themselves are named in :mod:`firmware_model.controllers` (a
registry of ``"module:attribute"`` strings) and imported only when
:func:`make_controller` builds one, so this module imports no implementation
and the implementations import their types from here, one way.

One step of the loop, for any controller::

    out = controller.step(k, x1_m, x2_m, theta_rad, reference)   # control law
    u1, u2, saturated = limits(out.u1_mps, out.u2_radps)          # wheel limits
    controller.applied(u1, u2)                                    # what was applied

``out`` is the command for the period ``[k T, (k+1) T)``. ``applied`` tells
the controller what the wheels were actually asked for after the limits; a
controller with internal state driven by its own output (the paper's dynamic
extension: ``xi2`` *is* the applied angular speed) must use it, and without
the call it assumes its output was applied unchanged.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, cast, runtime_checkable

from firmware_model.controllers import CONTROLLERS
from firmware_model.errors import ParameterError
from firmware_model.records import fast_init

if TYPE_CHECKING:  # pragma: no cover - typing only
    from collections.abc import Callable, Hashable

    from firmware_model.controller_config import ControllerConfig
    from firmware_model.reference import Reference
    from firmware_model.robot_config import RobotConfig

    ControllerFactory = Callable[[ControllerConfig, RobotConfig | None], "TrackingController"]

LAW_FULL = "full"
LAW_COMPLEMENTARY = "complementary"


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class ControlOutput:
    """Result of one controller step; every float is finite.

    Attributes
    ----------
    u1_mps
        Linear speed to apply over this period (m/s).
    u2_radps
        Angular speed to apply over this period (rad/s). For the paper's
        controller this is ``xi2``, chosen one step earlier (Eq. (8)).
    law
        ``"full"`` (w_bar, Eq. (11)), ``"complementary"`` (w_tilde, Eq. (15))
        or a peer controller's name. On a fallback step: the law (17) chose.
    e1_full, e2_full, e1_comp
        The paper's output errors at step k, ``ybar1 - y1d``, ``ybar2 - y2d``
        (Eq. (7)) and ``ytilde1 - y1d_tilde`` (Eq. (13)), measured (not
        predicted), whichever law is active; see :func:`paper_output_errors`.
        0.0 when they cannot be formed (non-finite pose on a fallback step).
    fallback
        True when the law's command was replaced by the safe command
        ``(0, 0)`` (non-finite input, or a singular denominator in both laws).
    reference_pose
        The reference pose ``(x1d, x2d, thd)`` this step stands for, when it
        is not the sample at step k: with time scaling
        (:mod:`firmware_model.improvements`) the path's pose at the re-timed
        clock. ``None``: the sample at step k.
    reference_step
        The (fractional) reference step of ``reference_pose``; ``None``: k.
    """

    u1_mps: float
    u2_radps: float
    law: str
    e1_full: float
    e2_full: float
    e1_comp: float
    fallback: bool
    reference_pose: tuple[float, float, float] | None = None
    reference_step: float | None = None


@dataclass(frozen=True, slots=True)
class ControllerCounters:
    """Counts since the last reset.

    ``steps_full + steps_complementary + fallbacks`` is the number of steps.
    ``switches`` counts changes of law between consecutive non-fallback steps.
    ``reference_clamps`` counts steps whose look-ahead ran past the sampled
    reference (the reference was then read at its end).
    """

    switches: int = 0
    steps_full: int = 0
    steps_complementary: int = 0
    fallbacks: int = 0
    reference_clamps: int = 0


@runtime_checkable
class TrackingController(Protocol):
    """A discrete-time tracking controller driven by the fixed-step loop."""

    name: str

    def reset(self, x1_m: float, x2_m: float, theta_rad: float) -> None:
        """Start afresh with the robot at rest at this pose; zero the counters."""
        ...

    def step(self, k: int, x1_m: float, x2_m: float, theta_rad: float,
             reference: Reference) -> ControlOutput:
        """Command for period k from the pose measured at ``t = k T``.

        Never raises on bad numbers and never returns NaN or infinity: a
        non-finite pose gives the safe command, counted as a fallback.
        """
        ...

    def applied(self, u1_mps: float, u2_radps: float) -> None:
        """The command actually applied over period k (after wheel limits)."""
        ...

    def counters(self) -> ControllerCounters:
        """Counters since the last reset."""
        ...


@dataclass(frozen=True, slots=True, eq=False)
class PreparedReference:
    """What a controller derives from a whole reference, made off the cycle and adopted at O(1).

    Some controllers read more of a reference than a few samples per step:
    time scaling caps the clock's rate from the feed-forward of every sample
    (with a backward pass), MPPI copies it into arrays. That costs time that
    grows with the reference (0.24 s for a 160,000-step mission), so a caller
    with a deadline makes it beside the loop (:meth:`PreparesReferences.prepare`,
    which reads nothing a cycle changes) and hands it over between two cycles
    (:meth:`PreparesReferences.adopt`).

    Attributes
    ----------
    reference
        The reference it was derived from.
    key
        The controller settings it depends on: any controller whose key is
        equal may adopt it (new gains keep it; new wheel limits do not).
    data
        The controller's own, opaque to everyone else.
    """

    reference: Reference
    key: Hashable
    data: object


@runtime_checkable
class PreparesReferences(Protocol):
    """A controller that derives something from a whole reference before its first step on it.

    Without :meth:`adopt` it derives it at that first step, in the cycle.
    """

    @property
    def prepare_key(self) -> Hashable:
        """The settings what it derives depends on (:attr:`PreparedReference.key`)."""
        ...

    @property
    def prepared(self) -> PreparedReference | None:
        """What it holds now (the reference it last stepped on or adopted), ``None`` before any."""
        ...

    def prepare(self, reference: Reference) -> PreparedReference:
        """Derive it: possibly slow; reads only the controller's settings (safe beside the loop)."""
        ...

    def adopt(self, prepared: PreparedReference) -> bool:
        """Take ``prepared`` at O(1); ``False`` when it was derived with other settings (``key``)."""
        ...


def prepare_reference(controller: TrackingController, reference: Reference) -> PreparedReference | None:
    """What ``controller`` derives from ``reference`` (``None``: it derives nothing)."""
    return controller.prepare(reference) if isinstance(controller, PreparesReferences) else None


@runtime_checkable
class TakesOver(Protocol):
    """A controller that can continue another's running state with its own gains (a gain change on the move)."""

    def take_over(self, previous: object) -> bool:
        """Continue from ``previous`` at O(1); ``False`` (nothing taken) when it cannot."""
        ...


def take_over(controller: TrackingController, previous: TrackingController) -> bool:
    """``controller`` continues ``previous``'s running state (:class:`TakesOver`); ``False``: reset it instead."""
    return isinstance(controller, TakesOver) and controller.take_over(previous)


def held_reference(controller: TrackingController) -> PreparedReference | None:
    """What ``controller`` holds derived now (:attr:`PreparesReferences.prepared`), ``None`` for none."""
    return controller.prepared if isinstance(controller, PreparesReferences) else None


def fits(controller: TrackingController, prepared: PreparedReference | None) -> bool:
    """Whether ``controller`` could adopt ``prepared`` (one that derives nothing needs nothing)."""
    if not isinstance(controller, PreparesReferences):
        return True
    return prepared is not None and prepared.key == controller.prepare_key


def adopt_reference(controller: TrackingController, prepared: PreparedReference | None) -> bool:
    """Hand ``prepared`` to ``controller`` (:meth:`PreparesReferences.adopt`); ``True`` when nothing is left
    for its first step to derive."""
    if not isinstance(controller, PreparesReferences):
        return True
    return prepared is not None and controller.adopt(prepared)


def paper_output_errors(k: int, x1_m: float, x2_m: float, theta_rad: float,
                        prev_theta_rad: float,
                        reference: Reference) -> tuple[float, float, float]:
    """The paper's output errors ``(e1_full, e2_full, e1_comp)`` at step k.

    For peers, so that every controller's trace carries the same columns.

    Parameters
    ----------
    k
        Step index, inside the reference's sampled range (clamped otherwise).
    x1_m, x2_m, theta_rad
        Pose at step k, heading continuous (on the reference's branch).
    prev_theta_rad
        Heading at step k-1 (``xi1``); the current heading at rest.
    reference
        The sampled reference.

    Notes
    -----
    ``gamma- = (theta + prev_theta)/2``; ``e1_full = x1 sin(gamma-) -
    x2 cos(gamma-) - y1d[k]`` (Eq. (7)), ``e2_full = prev_theta - thd[k-1]``,
    ``e1_comp = x1 cos(gamma-) + x2 sin(gamma-) - y1d_tilde[k]`` (Eq. (13)).
    """
    i = min(max(k - reference.k_min, 1), len(reference.thd) - 1)
    gm = 0.5 * (theta_rad + prev_theta_rad)
    s, c = math.sin(gm), math.cos(gm)
    return (x1_m * s - x2_m * c - reference.y1d[i],
            prev_theta_rad - reference.thd[i - 1],
            x1_m * c + x2_m * s - reference.y1d_tilde[i])


def make_controller(cfg: ControllerConfig, robot: RobotConfig | None = None) -> TrackingController:
    """The controller named by ``cfg.law``, built by its registry entry.

    The entry (:data:`firmware_model.controllers.CONTROLLERS`) is imported
    on first use. ``"paper"`` is the paper's controller, wrapped by
    :class:`~firmware_model.improvements.ImprovedPaperController` when any of
    ``local_origin``, ``rejoin``, ``time_scaling`` is on (time scaling needs
    ``robot`` for the wheel limits); ``"kanayama"``, ``"pure_pursuit"`` and
    ``"dfl"`` are the peers of :mod:`firmware_model.peers`.

    Raises
    ------
    ParameterError
        On bad gains (poles), or a law the registry does not name, naming the key.
    """
    entry = CONTROLLERS.get(cfg.law)
    if entry is None:
        raise ParameterError([("controller.law", f"no controller named {cfg.law!r}")])
    module, _, attribute = entry.partition(":")
    factory = cast("ControllerFactory", getattr(importlib.import_module(module), attribute))
    return factory(cfg, robot)
