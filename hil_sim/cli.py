"""The bench's ``difftrack`` commands by name, and ``python -m hil_sim.cli``.

``difftrack run`` is the main job: the firmware loop against the emulated
robot (or the exact plant), with a report, a trace, a CAN log and a plot in
the run directory. ``difftrack emulator`` runs the emulated drives alone;
``plot`` draws a finished run, ``compare`` puts runs side by side,
``replay`` decodes a CAN log recorded on a robot, ``calibrate`` estimates
the wheel radii and track width from runs' logs, ``config`` prints the
effective configuration (``--explain``: its reference), ``sweep`` runs a
campaign on Dask and ``bench`` the benchmarks. Each is a module of
:mod:`hil_sim.commands` with its own parser; :data:`COMMANDS` names them
beside the robot's own (``controller``, ``drives``:
:data:`link.runtime.commands.ROBOT_COMMANDS`), and
:func:`link.runtime.commands.dispatch` imports only the one asked for. The
console script is :mod:`difftrack.cli`; this module is the same command
line for the bench's own processes and tests (``python -m hil_sim.cli``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from link.runtime.commands import ROBOT_COMMANDS, Command, dispatch

#: Beyond the robot's install: the plots, and the sweep engine (``pip install 'difftrack[bench]'``).
_PLOTS = ("matplotlib",)
_SWEEPS = ("distributed", "matplotlib")

#: Every command of the ``difftrack`` line, in the order of its help.
COMMANDS: dict[str, Command] = {
    "run": Command("hil_sim.commands.run:main", "run the firmware loop against the emulator or the exact plant",
                   needs=_PLOTS),
    "emulator": Command("hil_sim.commands.emulator:main",
                        "run the emulated drives and robot alone on a bus, in wall time"),
    **ROBOT_COMMANDS,
    "plot": Command("hil_sim.commands.plot:main", "draw plot.png of a finished run directory", needs=_PLOTS),
    "compare": Command("hil_sim.commands.compare:main",
                       "finished runs side by side: paths, errors and a table (PNG, Markdown)", needs=_PLOTS),
    "replay": Command("hil_sim.commands.replay:main",
                      "decode a CAN log recorded on a robot into a trace, a summary and a plot", needs=_PLOTS),
    "calibrate": Command("hil_sim.commands.calibrate:main",
                         "both wheel radii and the track width from runs' logs, with their uncertainty"),
    "config": Command("hil_sim.commands.config:main",
                      "print the effective configuration as commented TOML, or its reference"),
    "sweep": Command("hil_sim.commands.sweep:main",
                     "a Monte-Carlo or grid campaign of runs on Dask (embedded or a cluster)", needs=_SWEEPS),
    "docs": Command("hil_sim.commands.docs:main",
                    "check the figures README.md and docs/ quote against the commands that give them (--write)",
                    needs=_PLOTS),
    "bench": Command("hil_sim.commands.bench:main",
                     "benchmarks and campaigns (results in ./bench-results/<name>/); 'difftrack bench --help'",
                     needs=_SWEEPS),
}

DESCRIPTION = ("Discrete-time path tracking for differential-drive robots: the firmware loop against "
               "an emulated robot on CAN (run), alone on a bus (controller), the emulator alone "
               "(emulator), plots of a run (plot), runs side by side (compare), a robot's CAN log "
               "decoded (replay), the geometry calibrated (calibrate), the configuration and its reference (config), "
               "campaigns of runs (sweep), "
               "benchmarks (bench).")


def main(argv: Sequence[str] | None = None) -> int:
    """``difftrack COMMAND ...`` over :data:`COMMANDS` (see :func:`link.runtime.commands.dispatch`)."""
    return dispatch(COMMANDS, argv, description=DESCRIPTION)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
