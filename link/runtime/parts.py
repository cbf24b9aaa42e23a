"""The parts every run is built from: the reference, the firmware loop.

``difftrack controller`` and the bench's harness build their loop here, so
both run the same firmware with the same configuration.
"""

from __future__ import annotations

from pathlib import Path

from firmware_model.errors import ParameterError
from firmware_model.loop import FirmwareLoop
from firmware_model.reference import Pose, Reference, build_reference, initial_pose
from link.runtime.config import RuntimeConfig


def load_reference(config: RuntimeConfig) -> Reference:
    """The scenario's reference sampled at the controller period (reads a CSV file if asked).

    Raises
    ------
    ParameterError
        The reference cannot be built, or its CSV file cannot be read.
    """
    sc = config.scenario
    text = None
    if sc.kind == "csv":
        try:
            text = Path(sc.csv_path).read_text(encoding="utf-8")
        except OSError as exc:
            why = f"cannot read {sc.csv_path!r}: {exc.strerror or exc}"
            raise ParameterError([("scenario.csv_path", why)]) from exc
        except UnicodeDecodeError as exc:
            why = f"{sc.csv_path!r} is not UTF-8 text (byte {exc.start})"
            raise ParameterError([("scenario.csv_path", why)]) from exc
    return build_reference(sc, config.controller.period_s, csv_text=text)


def start_pose(config: RuntimeConfig, reference: Reference) -> Pose:
    """Where odometry (and an emulated robot) starts: the reference's start plus the offsets."""
    return initial_pose(config.scenario, reference)


def build_loop(config: RuntimeConfig, reference: Reference) -> FirmwareLoop:
    """The firmware loop of ``config``, following ``reference`` from its start pose."""
    return FirmwareLoop(config.robot, config.controller, config.failsafe, reference,
                        start_pose(config, reference), estimator_cfg=config.estimator,
                        scenario_cfg=config.scenario)
