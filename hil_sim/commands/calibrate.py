"""``difftrack calibrate``: both wheel radii and the track width from runs' logs (:mod:`hil_sim.calibrate`)."""

from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    """The command (its parser and its work are :mod:`hil_sim.calibrate`'s)."""
    from hil_sim.calibrate import main as calibrate

    return calibrate(argv)
