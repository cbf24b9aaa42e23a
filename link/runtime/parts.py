"""The parts every run is built from: the reference (and the file it is read from), the firmware loop.

``difftrack controller`` and the bench's harness build their loop here, so
both run the same firmware with the same configuration.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from firmware_model.controller_api import adopt_reference, prepare_reference
from firmware_model.errors import ParameterError
from firmware_model.loop import FirmwareLoop
from firmware_model.reference import Pose, Reference, build_reference, initial_pose
from link.runtime.calibration_file import read_calibration
from link.runtime.mission_file import parse_mission_file
from link.runtime.runtime_config import RuntimeConfig

#: The largest scenario file read (a path CSV, a mission file): its size is checked before it is
#: read, and no more than this is ever read. 200,000 timed poses take about 9 MB.
MAX_SCENARIO_FILE_BYTES = 16 * 1024 * 1024
#: A path file with more lines than this is announced (``notify``) with the time its reference took.
LARGE_FILE_LINES = 5_000


def _read_text(path: str, key: str) -> str:
    """The text of a scenario's file, or a :class:`ParameterError` under ``key``.

    The size is bounded before anything is read (:data:`MAX_SCENARIO_FILE_BYTES`),
    and so is what is read (a file that grows meanwhile, a pipe).
    """
    limit = MAX_SCENARIO_FILE_BYTES
    too_big = f"{path!r} is larger than the {limit // (1024 * 1024)} MiB a scenario file may have"
    try:
        with Path(path).open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > limit:
                raise ParameterError([(key, f"{too_big} ({size / (1024 * 1024):.1f} MiB)")])
            data = f.read(limit + 1)
    except OSError as exc:
        raise ParameterError([(key, f"cannot read {path!r}: {exc.strerror or exc}")]) from exc
    if len(data) > limit:
        raise ParameterError([(key, too_big)])
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError([(key, f"{path!r} is not UTF-8 text (byte {exc.start})")]) from exc


def load_reference(config: RuntimeConfig, *, notify: Callable[[str], None] | None = None) -> Reference:
    """The scenario's reference sampled at the controller period (reads its CSV or mission file if asked).

    Both files are bounded before they are read whole (:data:`MAX_SCENARIO_FILE_BYTES`),
    then as they are parsed (:mod:`firmware_model.pose_csv`: points, rows,
    values; a mission file: ``mavlink.mission_max_items``), so a file too
    large is refused in one line naming the limit, in a time and memory that
    do not grow with the file. A path file of more than
    :data:`LARGE_FILE_LINES` lines is said to ``notify`` with the time its
    reference took (building a long path takes seconds).

    Raises
    ------
    ParameterError
        The reference cannot be built, or its file cannot be read or parsed.
    """
    sc = config.scenario
    text = None
    points = None
    if sc.kind == "csv":
        text = _read_text(sc.csv_path, "scenario.csv_path")
    elif sc.kind == "mission_file":
        points = parse_mission_file(_read_text(sc.mission_path, "scenario.mission_path"), config.mavlink)
    t0 = time.monotonic()
    reference = build_reference(sc, config.controller.period_s, csv_text=text, mission_points=points)
    lines = text.count("\n") if text is not None else 0
    if notify is not None and lines > LARGE_FILE_LINES:
        notify(f"path file {sc.csv_path}: {lines} lines, {len(text or '') / 1e6:.1f} MB; reference of "
               f"{reference.n_steps} steps built in {time.monotonic() - t0:.1f} s")
    return reference


def start_pose(config: RuntimeConfig, reference: Reference) -> Pose:
    """Where odometry (and an emulated robot) starts: the reference's start plus the offsets."""
    return initial_pose(config.scenario, reference)


def build_loop(config: RuntimeConfig, reference: Reference) -> FirmwareLoop:
    """The firmware loop of ``config``, following ``reference`` from its start pose.

    With ``[localisation]`` on and a ``calibration_path``, the fusion starts
    from that calibration's geometry.

    Raises
    ------
    ParameterError
        The calibration file cannot be read or holds no geometry.
    """
    loc = config.localisation
    geometry = read_calibration(Path(loc.calibration_path)) if loc.enabled and loc.calibration_path else None
    loop = FirmwareLoop(config.robot, config.controller, config.failsafe, reference,
                        start_pose(config, reference), estimator_cfg=config.estimator,
                        scenario_cfg=config.scenario, localisation_cfg=loc, geometry=geometry)
    # What the controller derives from the whole reference (time scaling's rate caps, O(n): 2.4-2.6 ms for the
    # 20 s figure-eight at T = 10 ms) before the first cycle, not in the first tracking one.
    adopt_reference(loop.controller, prepare_reference(loop.controller, reference))
    return loop
