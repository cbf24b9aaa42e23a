"""The fusion's short history: one node per control cycle, split where a measurement was fused.

A node holds the state and covariance at its time ``t0_s`` (after the
measurements fused there, :attr:`Node.updates`, which a replay applies
again), and the encoder increments after it, up to the next node. A late
measurement goes back to the node of its stamp (split there when it falls
between two encoder samples), and everything after it is replayed: the
increments integrated again and each node's own measurements fused again on
the way, so a measurement fused in the past does not undo the ones fused
after its stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from firmware_model.fusion.covariance import Matrix
from firmware_model.fusion.gyro import HeadingIncrement
from firmware_model.fusion.measurements import PoseMeasurement

#: The whole state: pose, geometry, and (with a gyro) its bias and the cloned heading.
Vec = tuple[float, ...]
#: One encoder sample: ``(time_s, dphi_left_rad, dphi_right_rad)``, the increments since the previous sample.
Increment = tuple[float, float, float]
#: A measurement fused at a node, kept to be fused again by a replay.
Update = PoseMeasurement | HeadingIncrement


@dataclass(slots=True)
class Node:
    """The state at ``t0_s`` (after :attr:`updates`) and the encoder increments after it."""

    t0_s: float
    x0: Vec
    p0: Matrix
    samples: list[Increment]
    updates: list[Update] = field(default_factory=list)


def split(node: Node, t_s: float) -> tuple[list[Increment], list[Increment]]:
    """``node``'s samples up to ``t_s`` and after it, the one that straddles ``t_s`` cut in two."""
    before: list[Increment] = []
    after: list[Increment] = []
    t_prev = node.t0_s
    for smp in node.samples:
        t, dl, dr = smp
        if t <= t_s:
            before.append(smp)
        elif t_prev < t_s:
            f = (t_s - t_prev) / (t - t_prev)
            before.append((t_s, f * dl, f * dr))
            after.append((t, (1.0 - f) * dl, (1.0 - f) * dr))
        else:
            after.append(smp)
        t_prev = t
    return before, after
