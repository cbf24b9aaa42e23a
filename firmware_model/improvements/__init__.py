"""Beyond the paper: what its controller needs on a real robot, each part switchable.

See :mod:`firmware_model.improvements.improved` (the controller),
:mod:`~firmware_model.improvements.rejoin` (re-join trajectories) and
:mod:`~firmware_model.improvements.clock` (reading the reference on a slower
clock), and ``docs/controllers.md`` for what each part changes, measured.
"""

from firmware_model.improvements.improved import ImprovedPaperController

__all__ = ["ImprovedPaperController"]
