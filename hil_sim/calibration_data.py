"""What ``difftrack calibrate`` reads: wheel angles and an external pose record, on one clock.

Wheel angles (each wheel's cumulative angle, rad at the wheel, forward positive):

- from a **CAN log** (any format python-can reads): every Get_Encoder_Estimates
  frame of the two drives, ``pos_estimate`` (motor turns) through the gear
  ratio and direction sign of ``[drives]`` (:func:`link.drives.motor_to_wheel_radps`,
  the conversion the robot applies); the exact encoder positions, the best
  source;
- else from a **trace**'s ``wheel_*_reported_radps`` (the drives' velocity
  estimates at each cycle) integrated by the trapezoidal rule: what is left
  when no CAN log was kept, less exact (a velocity estimate lags and is
  sampled at the control period).

Poses (the reference the geometry is fitted against):

- a run's ``trace.csv`` true pose (``x1_m``, ``x2_m``, ``theta_rad``; an
  emulated run has it, a robot's is NaN);
- a CSV of timed poses: a header naming a time column (``t``, ``t_s``,
  ``time``, ``time_s``, ``t_mono_s``), ``x1_m``/``x``, ``x2_m``/``y`` and
  ``theta_rad``/``theta``/``yaw``, other columns ignored: an emulator's
  ``truth.csv``, or a motion-capture export. Its times must be on the CAN
  log's (or trace's) clock; ``pose_time_offset_s`` is added to them.

Reading is I/O and sits here, in the bench; the fit (:mod:`hil_sim.calibration_fit`)
is arithmetic on the arrays.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import numpy.typing as npt

from link.drives_config import DrivesConfig
from link.errors import DecodeError
from link.odrive import Cmd, get_codec, motor_to_wheel_radps

Array = npt.NDArray[np.float64]

_TIME = ("t", "t_s", "time", "time_s", "t_mono_s")
_X = ("x1_m", "x1", "x", "x_m")
_Y = ("x2_m", "x2", "y", "y_m")
_THETA = ("theta_rad", "theta", "th", "heading", "heading_rad", "yaw")


class CalibrationInputError(ValueError):
    """An input file cannot be used for calibration (missing columns, too little data)."""


@dataclass(frozen=True, slots=True)
class WheelAngles:
    """Both wheels' cumulative angles (rad) on one time grid (s, increasing)."""

    t_s: Array
    left_rad: Array
    right_rad: Array

    def at(self, t_s: Array) -> tuple[Array, Array]:
        """Both angles interpolated linearly at ``t_s`` (inside the grid)."""
        return np.interp(t_s, self.t_s, self.left_rad), np.interp(t_s, self.t_s, self.right_rad)


@dataclass(frozen=True, slots=True)
class PoseTrack:
    """Timed poses (s, m, m, rad; heading unwrapped)."""

    t_s: Array
    x1_m: Array
    x2_m: Array
    theta_rad: Array

    def shifted(self, offset_s: float) -> PoseTrack:
        """The same poses with ``offset_s`` added to their times."""
        return PoseTrack(self.t_s + offset_s, self.x1_m, self.x2_m, self.theta_rad)


@dataclass(frozen=True, slots=True)
class Recording:
    """One run's wheel angles and poses, cut to the time both cover."""

    name: str
    wheels: WheelAngles
    poses: PoseTrack
    wheel_source: str
    pose_source: str
    time_offset_s: float = 0.0


def _series(t: list[float], a: list[float]) -> tuple[Array, Array]:
    order = np.argsort(np.asarray(t), kind="stable")
    ts, angles = np.asarray(t)[order], np.asarray(a)[order]
    keep = np.concatenate(([True], np.diff(ts) > 0.0))   # one sample per time stamp
    return ts[keep], angles[keep]


def wheels_from_can_log(path: Path, drives: DrivesConfig) -> WheelAngles:
    """Both wheels' angles from the Get_Encoder_Estimates frames of a CAN log (module docstring)."""
    codec = get_codec(drives.profile)
    side = {drives.node_id_left: 0, drives.node_id_right: 1}
    sign = {drives.node_id_left: drives.direction_left, drives.node_id_right: drives.direction_right}
    samples: tuple[tuple[list[float], list[float]], ...] = (([], []), ([], []))
    with can.LogReader(str(path)) as log:
        for msg in log:
            try:
                decoded = codec.decode(msg)
            except DecodeError:
                continue
            if (decoded is None or decoded.is_request or decoded.cmd != Cmd.GET_ENCODER_ESTIMATES
                    or decoded.node_id not in side):
                continue
            pos = float(decoded.values["pos_estimate"])
            t_list, a_list = samples[side[decoded.node_id]]
            t_list.append(float(msg.timestamp))
            a_list.append(motor_to_wheel_radps(pos, drives.gear_ratio, sign[decoded.node_id]))
    (tl, al), (tr, ar) = _series(*samples[0]), _series(*samples[1])
    if len(tl) < 2 or len(tr) < 2:
        raise CalibrationInputError(f"{path}: fewer than two encoder estimates of a wheel "
                                    f"(nodes {drives.node_id_left}, {drives.node_id_right})")
    return WheelAngles(tl, al, np.interp(tl, tr, ar))


def _read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, encoding="utf-8", newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise CalibrationInputError(f"{path}: needs a header and at least two rows")
    return [h.strip().lower() for h in rows[0]], rows[1:]


def _column(header: list[str], names: tuple[str, ...], path: Path) -> int:
    for name in names:
        if name in header:
            return header.index(name)
    raise CalibrationInputError(f"{path}: no column named one of {names}")


def _unwrap(theta: Array) -> Array:
    return np.asarray(np.unwrap(theta), dtype=np.float64)


def _finite_rows(cols: list[Array], path: Path, what: str) -> list[Array]:
    ok = np.all(np.isfinite(np.vstack(cols)), axis=0)
    if int(np.count_nonzero(ok)) < 2:
        raise CalibrationInputError(f"{path}: fewer than two rows with a finite {what} (a robot's trace has "
                                    "no true pose: give --can-log with --poses)")
    return [c[ok] for c in cols]


def poses_from_csv(path: Path) -> PoseTrack:
    """Timed poses from a CSV (module docstring); rows with a non-finite value are skipped."""
    header, rows = _read_rows(path)
    idx = [_column(header, names, path) for names in (_TIME, _X, _Y, _THETA)]
    try:
        cols = [np.array([float(r[i]) for r in rows]) for i in idx]
    except (ValueError, IndexError) as exc:
        raise CalibrationInputError(f"{path}: {exc}") from exc
    t, x, y, th = _finite_rows(cols, path, "pose")
    order = np.argsort(t, kind="stable")
    return PoseTrack(t[order], x[order], y[order], _unwrap(th[order]))


def poses_from_trace(path: Path) -> PoseTrack:
    """The true pose of a run's ``trace.csv`` (the rows that have one)."""
    return poses_from_csv(path)


def wheels_from_trace(path: Path) -> WheelAngles:
    """Angles integrated from the trace's reported wheel speeds (trapezoidal rule; module docstring)."""
    header, rows = _read_rows(path)
    idx = [_column(header, (name,), path) for name in ("t_s", "wheel_left_reported_radps",
                                                         "wheel_right_reported_radps")]
    t, wl, wr = _finite_rows([np.array([float(r[i]) for r in rows]) for i in idx], path, "wheel speed")
    dt = np.diff(t)
    left = np.concatenate(([0.0], np.cumsum(0.5 * (wl[1:] + wl[:-1]) * dt)))
    right = np.concatenate(([0.0], np.cumsum(0.5 * (wr[1:] + wr[:-1]) * dt)))
    return WheelAngles(t, left, right)


def recording(name: str, wheels: WheelAngles, poses: PoseTrack, wheel_source: str,
              pose_source: str, time_offset_s: float = 0.0) -> Recording:
    """The two cut to the span both cover (``poses`` already on the wheels' clock, by ``time_offset_s``)."""
    lo, hi = max(wheels.t_s[0], poses.t_s[0]), min(wheels.t_s[-1], poses.t_s[-1])
    keep = (poses.t_s >= lo) & (poses.t_s <= hi)
    if int(np.count_nonzero(keep)) < 3 or not math.isfinite(hi - lo) or hi <= lo:
        raise CalibrationInputError(f"{name}: the wheel angles ({wheels.t_s[0]:.3f} .. {wheels.t_s[-1]:.3f} s) "
                                    f"and the poses ({poses.t_s[0]:.3f} .. {poses.t_s[-1]:.3f} s) hardly overlap: "
                                    "are they on one clock (pose time offset)?")
    p = PoseTrack(poses.t_s[keep], poses.x1_m[keep], poses.x2_m[keep], poses.theta_rad[keep])
    return Recording(name, wheels, p, wheel_source, pose_source, time_offset_s)
