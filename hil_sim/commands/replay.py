"""``difftrack replay CAN_LOG``: a CAN log recorded on a robot decoded into a trace, a summary and a plot.

Exit codes: 0 replayed; 1 replayed, with problems (each named on stderr and
in ``replay.json``'s ``problems``: a log cut short, frames out of time order
left out, a drive missing, frames the DBC rejects); 2 refused, in one line
(no such file, a format python-can does not read, an empty or unreadable
log, a log of other drives' node ids, a log not in time order, a bad
option).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from link.runtime.main import add_config_args, print_config_error
from link.runtime.recording.options import add_recording_args


def build_parser() -> argparse.ArgumentParser:
    """The arguments of ``difftrack replay``."""
    rpl = argparse.ArgumentParser(prog="difftrack replay")
    rpl.add_argument("log", type=Path, metavar="CAN_LOG", help="a candump .log, .asc, .blf ... (python-can's readers)")
    rpl.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="where trace.csv, replay.json, run.mcap and plot.png go (default: <log name>-replay/ "
                          "beside the log)")
    rpl.add_argument("--start", default=None, metavar="X1,X2,THETA",
                     help="the odometry's start pose in m, m, rad (default: the run's start when a run-config.toml "
                          "is beside the log, else 0,0,0)")
    rpl.add_argument("--no-plot", action="store_true", help="skip plot.png")
    rpl.add_argument("--session", type=int, default=None, metavar="N",
                     help="a log of several sessions (runs of the controller): only session N, into --out "
                          "(default: each in session-N/)")
    rpl.add_argument("--session-gap", type=float, default=None, metavar="S",
                     help="setpoints stopped for longer than S seconds begin a new session (default 2)")
    add_recording_args(rpl, live=False)
    add_config_args(rpl)
    return rpl


def main(argv: list[str] | None = None) -> int:
    """``difftrack replay``: decode the log with the configuration beside it (or given), write the outputs."""
    from firmware_model.errors import ParameterError
    from hil_sim.replay import SESSION_GAP_S, replay_log
    from hil_sim.replay_input import ReplayRefused
    from hil_sim.replay_mcap import write_replay_mcap
    from hil_sim.replay_output import write_replay
    from hil_sim.run_config import load_config
    from link.runtime.parts import load_reference, start_pose

    args = build_parser().parse_args(argv)
    if args.session_gap is not None and not args.session_gap > 0:
        print(f"difftrack replay: --session-gap must be > 0 s, got {args.session_gap}", file=sys.stderr)
        return 2
    log = Path(args.log)
    beside = log.parent / "run-config.toml"
    from_run = args.config is None and beside.is_file()
    try:
        config = load_config(beside if from_run else args.config, args.overrides)
        if args.start is not None:
            start = _parse_pose(str(args.start))
        elif from_run:
            start = start_pose(config, load_reference(config))
        else:
            start = (0.0, 0.0, 0.0)
    except ValueError as exc:  # ParameterError is a ValueError; so is float("x")
        if isinstance(exc, ParameterError):
            print_config_error(exc)
        else:
            print(f"difftrack replay: --start: {exc}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else log.parent / f"{log.stem}-replay"
    try:
        result = replay_log(log, config, start=start, session_gap_s=args.session_gap or SESSION_GAP_S)
        written = write_replay(result, out, plot=not args.no_plot, session=args.session,
                               geographic=config.scenario.kind == "mission_file")
        mcap = None if args.no_mcap else write_replay_mcap(result, log, config, out)
        written += [mcap] if mcap is not None else []
    except ReplayRefused as exc:
        print(f"difftrack replay: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the output directory
        print(f"difftrack replay: {out}: cannot be written ({exc.strerror})", file=sys.stderr)
        return 2
    _say(result.summary, beside if from_run else None)
    print("written: " + ", ".join(str(p) for p in written))
    for problem in result.problems:
        print(f"difftrack replay: {problem.name}: {problem.text}", file=sys.stderr)
    return 1 if result.problems else 0


def _say(s: dict[str, object], config_from: Path | None) -> None:
    """The replay in one line (and one per session when there are several)."""
    sessions = s["sessions"]
    assert isinstance(sessions, list)
    pose = s["final_pose"]
    assert isinstance(pose, list)
    print(f"difftrack replay: {s['cycles']} cycles over {s['duration_s']:.2f} s, {s['distance_m']:.3f} m by "
          f"odometry, final pose ({', '.join(f'{v:.4g}' for v in pose)}); frames {s['frames']}"
          + (f"; configuration from {config_from}" if config_from is not None else ""))
    if len(sessions) > 1:
        print(f"difftrack replay: {len(sessions)} sessions (setpoints stopped for more than {s['session_gap_s']:g} s "
              "between them), each replayed from the start pose:")
        for one in sessions:
            print(f"  session {one['session']}: from t = {one['t_start_s']:.2f} s, {one['cycles']} cycles over "
                  f"{one['duration_s']:.2f} s, {one['distance_m']:.3f} m")


def _parse_pose(text: str) -> tuple[float, float, float]:
    """``X1,X2,THETA`` as three finite floats (a ValueError otherwise; a ParameterError naming ``--start``)."""
    from firmware_model.errors import ParameterError

    parts = [float(x) for x in text.split(",")]
    if len(parts) != 3 or not all(math.isfinite(x) for x in parts):
        raise ParameterError([("--start", f"expected X1,X2,THETA (three numbers), got {text!r}")])
    return parts[0], parts[1], parts[2]
