"""``difftrack bench``: measured comparisons and campaigns.

Each benchmark is a module here with ``add_arguments(parser)`` and
``run(args) -> int``; :data:`BENCHES` names them. Results go to ``bench/``
(JSON plus a Markdown table) unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

#: Sub-command -> (module, one-line help).
BENCHES: dict[str, tuple[str, str]] = {
    "tracking": ("hil_sim.bench.tracking", "every controller on every scenario and period, ideal and realistic plant"),
    "speed": ("hil_sim.bench.speed", "controller compute time, lockstep throughput, peak memory"),
    "timing": ("hil_sim.bench.timing", "the wall-clock loop at 10 ms and 1 ms against cyclictest"),
    "faults": ("hil_sim.bench.faults", "a seeded fault campaign against a fault-free baseline, and fuzzing"),
    "mavlink": ("hil_sim.bench.mavlink", "the MAVLink endpoint's cost per cycle, runs with and without it interleaved"),
}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``bench`` and its sub-commands to the CLI (benches not yet present are skipped)."""
    bench = sub.add_parser("bench", help="benchmarks and campaigns (results in ./bench/)")
    bsub = bench.add_subparsers(dest="bench", metavar="BENCH")
    for name, (module_name, help_text) in BENCHES.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        p = bsub.add_parser(name, help=help_text)
        p.add_argument("--out", type=Path, default=Path("bench"), metavar="DIR",
                       help="where results are written (default ./bench)")
        p.add_argument("--quick", action="store_true", help="a small version (what the test suite runs)")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        module.add_arguments(p)
        p.set_defaults(bench_run=module.run)
