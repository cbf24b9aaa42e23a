"""``difftrack sweep SPEC.toml``: its arguments and the command.

Exit codes: 0 every run ran (and the pass rate is at least the spec's
``min_pass_rate``, if it has one); 1 a run failed with an error or the pass
rate is below the minimum; 2 bad input (a bad spec, each key named; a
results file of another sweep; no scheduler at ``--scheduler``); 130 Ctrl-C
(the finished runs are kept: the same command resumes).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil_sim.sweep.engine import add_engine_arguments

__all__ = ["add_sweep_arguments", "default_out_dir", "run_sweep_command"]


def default_out_dir(spec_path: Path) -> Path:
    """``./runs/sweep-<spec stem>/``."""
    return Path("runs") / f"sweep-{Path(spec_path).stem}"


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``sweep`` sub-command's arguments."""
    parser.add_argument("spec", type=Path, metavar="SPEC.toml", help="the sweep's specification")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="the sweep's directory (default ./runs/sweep-<spec name>/); "
                             "runs already in its results.csv are skipped")
    add_engine_arguments(parser)
    parser.add_argument("--retry-errors", action="store_true", help="run again the runs recorded with an error")
    parser.add_argument("--rerun", default=None, metavar="ID",
                        help="run one run of the sweep alone, with all its outputs (into --out, "
                             "default ./runs/<ID>/)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress line")


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``difftrack sweep`` with parsed arguments; its exit code."""
    from hil_sim.sweep.core import rerun, run_sweep
    from hil_sim.sweep.engine import EngineError, options_from_args
    from hil_sim.sweep.results import ResultsError
    from hil_sim.sweep.spec import SweepSpecError, load_spec

    try:
        spec = load_spec(args.spec)
        if args.rerun is not None:
            return rerun(spec, args.rerun, args.out or Path("runs") / args.rerun)
        options = options_from_args(args)
        result = run_sweep(spec, args.out or default_out_dir(args.spec), options, progress=not args.no_progress,
                           retry_errors=args.retry_errors, plots=not args.no_plots)
    except SweepSpecError as exc:
        print(f"difftrack sweep: invalid spec {args.spec}:", file=sys.stderr)
        for key, msg in exc.violations:
            print(f"  {key}: {msg}", file=sys.stderr)
        return 2
    except (ResultsError, EngineError) as exc:
        print(f"difftrack sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("difftrack sweep: interrupted; the finished runs are in results.csv, the same command resumes",
              file=sys.stderr)
        return 130
    doc = result.summary
    runs, pr = doc["runs"], doc["pass_rate"]
    lo, hi = pr["ci95"]
    rate = f"{100 * pr['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]" if pr["n"] else "-"
    print(f"difftrack sweep {spec.name}: {runs['recorded']}/{runs['planned']} runs recorded ({result.ran} now, "
          f"{result.skipped} already), {runs['errors']} errors, pass rate {rate} (Wilson 95 %); "
          f"{result.wall_time_s:.1f} s")
    print(f"  results: {result.out_dir / 'results.csv'}, {result.out_dir / 'summary.md'}")
    failed = runs["errors"] > 0
    if spec.min_pass_rate is not None and (pr["rate"] or 0.0) < spec.min_pass_rate:
        print(f"  pass rate below the spec's min_pass_rate {spec.min_pass_rate}", file=sys.stderr)
        failed = True
    return 1 if failed else 0

