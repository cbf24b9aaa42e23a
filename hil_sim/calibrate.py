"""``difftrack calibrate``: both wheel radii and the track width from recorded runs, with their uncertainty.

Usage::

    difftrack calibrate RUN_DIR [RUN_DIR ...]
    difftrack calibrate --can-log robot.log --poses mocap.csv [--config robot.toml]

A run directory gives its ``trace.csv`` (the true pose of an emulated run)
and its ``can.log`` (the encoder positions; the trace's reported wheel speeds
when there is none), read with the ``run-config.toml`` beside them. A CAN log
with an external pose record (an emulator's ``truth.csv``, a motion-capture
export) is the robot's case. The poses are put on the wheel angles' clock by
an offset estimated from the data
(:func:`hil_sim.calibration_fit.estimate_time_offset`), or given with
``--pose-time-offset-s``. Several inputs are fitted together.

The fit is :func:`hil_sim.calibration_fit.fit_geometry` (two linear least-
squares stages: heading, then distance); ``--online`` sets beside it what
the robot's own estimator (:class:`firmware_model.fusion.PoseFusion`) learns
from the same data; a run directory whose fusion learnt the geometry during
the run (``[localisation]`` on, an external pose such as the GPS) holds that
online estimate in its ``calibration.toml``, printed beside the fit with how
many sigmas apart they are. Printed: the configured and estimated geometry,
sigmas and change, then the ``[robot]`` section to paste into the robot's
configuration (``--write FILE`` writes it as a calibration file, the format
``[localisation] calibration_path`` reads). Drive the ``umbmark`` scenario
to produce such runs (``docs/calibration.md``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from firmware_model.errors import ParameterError
from firmware_model.fusion import Geometry
from hil_sim.calibration_data import (
    CalibrationInputError,
    PoseTrack,
    Recording,
    WheelAngles,
    poses_from_csv,
    poses_from_trace,
    recording,
    wheels_from_can_log,
    wheels_from_trace,
)
from hil_sim.calibration_fit import CalibrationFit, estimate_time_offset, fit_geometry, online_estimate
from hil_sim.run_config import RunConfig, load_config
from link.runtime.calibration_file import read_calibration, write_calibration

PROG = "difftrack calibrate"


def build_parser() -> argparse.ArgumentParser:
    """The command's own parser."""
    p = argparse.ArgumentParser(prog=PROG, description="Estimate both wheel radii and the track width from "
                                "runs' encoder positions and an external (or true) pose record.")
    p.add_argument("run_dirs", nargs="*", type=Path, metavar="RUN_DIR",
                   help="a run's output directory (trace.csv with the true pose, can.log, run-config.toml)")
    p.add_argument("--can-log", type=Path, action="append", default=[], metavar="FILE",
                   help="a CAN log of the drives' encoder estimates (with --poses; repeatable, paired in order)")
    p.add_argument("--poses", type=Path, action="append", default=[], metavar="FILE",
                   help="timed poses on the log's clock: t, x1_m/x, x2_m/y, theta_rad/yaw (truth.csv, mocap)")
    p.add_argument("--pose-time-offset-s", type=float, default=None, metavar="S",
                   help="added to the pose times to put them on the wheel angles' clock (default: estimated, "
                        "from when both start to move and the heading fit)")
    p.add_argument("--config", type=Path, default=None, metavar="TOML",
                   help="configuration of the robot ([drives], [robot]) for inputs without a run-config.toml")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a configuration key (repeatable)")
    p.add_argument("--window-s", type=float, default=1.0, metavar="S",
                   help="length of the fit's windows (default 1 s; longer for noisy poses)")
    p.add_argument("--online", action="store_true",
                   help="also run the robot's own estimator over the data and print what it learns")
    p.add_argument("--write", type=Path, default=None, metavar="FILE",
                   help="write the [robot] section and its uncertainty to FILE (a calibration file, as a run's "
                        "calibration.toml: [localisation] calibration_path reads it)")
    return p


def _load(run_config: Path | None, args: argparse.Namespace) -> RunConfig:
    return load_config(run_config if run_config is not None else args.config, args.overrides)


def _beside(path: Path) -> Path | None:
    cfg = path / "run-config.toml" if path.is_dir() else path.parent / "run-config.toml"
    return cfg if cfg.is_file() else None


def _assemble(name: str, wheels: WheelAngles, poses: PoseTrack, wheel_source: str, pose_source: str,
              args: argparse.Namespace) -> Recording:
    offset = args.pose_time_offset_s
    if offset is None:
        offset = estimate_time_offset(wheels, poses, window_s=args.window_s)
    return recording(name, wheels, poses.shifted(offset), wheel_source, pose_source, offset)


def _from_run_dir(run_dir: Path, args: argparse.Namespace) -> tuple[Recording, RunConfig]:
    config = _load(_beside(run_dir), args)
    trace = run_dir / "trace.csv"
    log = run_dir / "can.log"
    if log.is_file():
        wheels, source = wheels_from_can_log(log, config.drives), "can.log"
    else:
        wheels, source = wheels_from_trace(trace), "trace.csv reported speeds"
    return _assemble(str(run_dir), wheels, poses_from_trace(trace), source, "trace.csv true pose", args), config


def fit_run(run_dir: Path, config: RunConfig, *, window_s: float = 1.0) -> CalibrationFit:
    """The fit of one run directory (its ``can.log`` and the trace's true pose), as the command makes it."""
    args = argparse.Namespace(pose_time_offset_s=None, window_s=window_s)
    log = run_dir / "can.log"
    trace = run_dir / "trace.csv"
    if log.is_file():
        wheels, source = wheels_from_can_log(log, config.drives), "can.log"
    else:
        wheels, source = wheels_from_trace(trace), "trace.csv reported speeds"
    rec = _assemble(str(run_dir), wheels, poses_from_trace(trace), source, "trace.csv true pose", args)
    return fit_geometry([rec], window_s=window_s)


def _from_log(log: Path, poses: Path, args: argparse.Namespace) -> tuple[Recording, RunConfig]:
    config = _load(_beside(log), args)
    return _assemble(str(log), wheels_from_can_log(log, config.drives), poses_from_csv(poses), str(log), str(poses),
                     args), config


def run_estimates(run_dirs: Sequence[Path]) -> list[tuple[str, Geometry]]:
    """The geometry each run's own fusion learnt during the run (its ``calibration.toml``), where there is one."""
    return [(str(d), read_calibration(d / "calibration.toml")) for d in run_dirs
            if (d / "calibration.toml").is_file()]


def agreement(name: str, run: Geometry, fit: Geometry) -> str:
    """One line: a run's online estimate against the fit, in percent and in the online estimate's sigmas."""
    parts = []
    for label, est, fitted, sigma in (("left", run.wheel_radius_left_m, fit.wheel_radius_left_m, run.sigma_left_m),
                                      ("right", run.wheel_radius_right_m, fit.wheel_radius_right_m,
                                       run.sigma_right_m),
                                      ("track", run.track_width_m, fit.track_width_m, run.sigma_track_m)):
        apart = f", {abs(est - fitted) / sigma:.1f} sigma" if sigma > 0 else ""
        parts.append(f"{label} {est:.6f} m ({_pct(est, fitted)} of the fit{apart})")
    return f"  the run's own estimate ({Path(name).name}/calibration.toml): " + ", ".join(parts)


def _inputs(args: argparse.Namespace) -> tuple[list[Recording], RunConfig]:
    if len(args.can_log) != len(args.poses):
        raise CalibrationInputError(f"{len(args.can_log)} --can-log and {len(args.poses)} --poses: give them in pairs")
    if not args.run_dirs and not args.can_log:
        raise CalibrationInputError("nothing to calibrate from: give run directories or --can-log with --poses")
    loaded = [_from_run_dir(d, args) for d in args.run_dirs]
    loaded += [_from_log(log, poses, args) for log, poses in zip(args.can_log, args.poses, strict=True)]
    return [r for r, _ in loaded], loaded[0][1]


def _pct(new: float, old: float) -> str:
    return f"{100.0 * (new / old - 1.0):+.3f} %"


def report(fit: CalibrationFit, nominal: Geometry, recordings: Sequence[Recording], window_s: float,
           online: Geometry | None, run_own: Sequence[tuple[str, Geometry]] = ()) -> str:
    """The human summary: configured, estimated, sigma, change; residuals; the online estimate."""
    g = fit.geometry
    lines = [f"{PROG}: {len(recordings)} recording(s), {fit.windows} windows of {window_s:g} s over "
             f"{fit.poses} poses, {fit.distance_m:.1f} m driven, {fit.turned_rad:.1f} rad turned"]
    lines += [f"  {r.name}: wheels from {r.wheel_source}, poses from {r.pose_source} "
              f"(their times {r.time_offset_s:+.4f} s)" for r in recordings]
    lines.append(f"  {'':20}{'configured':>14}{'estimated':>14}{'sigma':>12}{'change':>11}")
    rows = (("left wheel radius", nominal.wheel_radius_left_m, g.wheel_radius_left_m, g.sigma_left_m),
            ("right wheel radius", nominal.wheel_radius_right_m, g.wheel_radius_right_m, g.sigma_right_m),
            ("track width", nominal.track_width_m, g.track_width_m, g.sigma_track_m))
    for name, old, new, sigma in rows:
        lines.append(f"  {name:20}{old:>12.6f} m{new:>12.6f} m{sigma:>10.2g} m{_pct(new, old):>11}")
    lines.append(f"  residuals per window: heading {fit.rms_heading_rad:.2g} rad rms, "
                 f"position {fit.rms_position_m:.2g} m rms")
    if online is not None:
        parts = [f"{name} {est:.6f} m ({_pct(est, fitted)} of the fit)" for name, est, fitted in (
            ("left", online.wheel_radius_left_m, g.wheel_radius_left_m),
            ("right", online.wheel_radius_right_m, g.wheel_radius_right_m),
            ("track", online.track_width_m, g.track_width_m))]
        lines.append("  online estimator (firmware_model.fusion, 2 passes): " + ", ".join(parts))
    lines += [agreement(name, geometry, g) for name, geometry in run_own]
    return "\n".join(lines) + "\n"


def _note(fit: CalibrationFit, recordings: Sequence[Recording]) -> str:
    names = ", ".join(Path(r.name).name for r in recordings)
    return f"difftrack calibrate: {names}; {fit.windows} windows, {fit.distance_m:.1f} m driven"


def robot_section(fit: CalibrationFit, recordings: Sequence[Recording]) -> str:
    """The ``[robot]`` section to paste: the mean radius the commands use, each wheel's own, the track width."""
    g = fit.geometry
    mean = 0.5 * (g.wheel_radius_left_m + g.wheel_radius_right_m)
    return (f"[robot]\n# {_note(fit, recordings)}\n"
            f"wheel_radius_m = {mean:.7f}\n"
            f"wheel_radius_left_m = {g.wheel_radius_left_m:.7f}    # +- {g.sigma_left_m:.2g} m (1 sigma)\n"
            f"wheel_radius_right_m = {g.wheel_radius_right_m:.7f}   # +- {g.sigma_right_m:.2g} m\n"
            f"track_width_m = {g.track_width_m:.7f}          # +- {g.sigma_track_m:.2g} m\n")


def main(argv: Sequence[str] | None = None, *, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Run the command; 0 on success, 2 on bad input (said on ``err``)."""
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    args = build_parser().parse_args(argv)
    try:
        recordings, config = _inputs(args)
        nominal = Geometry(*config.robot.radii_m, config.robot.track_width_m)
        fit = fit_geometry(recordings, window_s=args.window_s)
        online = online_estimate(recordings, nominal) if args.online else None
        run_own = run_estimates(args.run_dirs)
    except (OSError, ValueError) as exc:   # ParameterError and CalibrationInputError are ValueErrors
        kind = "configuration" if isinstance(exc, ParameterError) else type(exc).__name__
        err.write(f"{PROG}: {kind}: {exc}\n")
        return 2
    out.write(report(fit, nominal, recordings, args.window_s, online, run_own))
    out.write("\n" + robot_section(fit, recordings))
    if args.write is not None:
        write_calibration(fit.geometry, args.write, note=_note(fit, recordings))
        out.write(f"written: {args.write} (the [robot] section, and [uncertainty] for [localisation] "
                  "calibration_path)\n")
    return 0


if __name__ == "__main__":  # pragma: no cover - the console script dispatches to main()
    sys.exit(main())
