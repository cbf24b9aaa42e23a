"""The bench's check of a run's geometry estimates: ``difftrack calibrate``'s fit and the fusion's, against the truth.

With ``calibration_fit = true`` (a bench key) the harness adds
:class:`CalibrationCheck` to a run's observers. When the run has ended (the
CAN log closed, the trace's truth in place) it fits the run as ``difftrack
calibrate RUN_DIR`` does (:func:`hil_sim.calibrate.fit_run`), reads what the
fusion learnt during the run (``[localisation]`` on), and compares both with
the emulated robot's true geometry (the configured one scaled by
``[emulator] wheel_radius_scale`` and ``track_width_scale``): report.json's
``calibration`` section, which a sweep collects like any field.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

from firmware_model.estimate import EncoderEstimate
from firmware_model.fusion import Geometry
from hil_sim.calibrate import fit_run
from hil_sim.calibration_data import CalibrationInputError
from hil_sim.run_config import RunConfig
from link.runtime.localisation_report import geometry_section
from link.runtime.observer import CycleRecord
from link.runtime.report import CalibrationSection

log = logging.getLogger("difftrack.bench")


def true_geometry(config: RunConfig) -> Geometry:
    """The emulated robot's geometry: the configured one scaled as ``[emulator]`` says."""
    left, right = config.robot.radii_m
    sl, sr = config.emulator.wheel_radius_scale
    return Geometry(left * sl, right * sr, config.robot.track_width_m * config.emulator.track_width_scale)


def _errors(est: Geometry, true: Geometry) -> tuple[float, float, float]:
    return (est.wheel_radius_left_m / true.wheel_radius_left_m - 1.0,
            est.wheel_radius_right_m / true.wheel_radius_right_m - 1.0,
            est.track_width_m / true.track_width_m - 1.0)


class CalibrationCheck:
    """A cycle observer whose only work is at the end (see the module docstring).

    Parameters
    ----------
    config
        The run's configuration (the true geometry, the drives' conversion).
    estimate
        The loop's estimate phase (the fusion's learnt geometry, if any).
    """

    knows_truth = False
    outputs: tuple[str, ...] = ()

    def __init__(self, config: RunConfig, estimate: EncoderEstimate) -> None:
        self.config = config
        self.estimate = estimate

    def on_cycle(self, cycle: CycleRecord) -> None:
        """Nothing during the run."""
        return None

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """The ``calibration`` section (empty when the run cannot be fitted: a straight line, no truth)."""
        true = true_geometry(self.config)
        try:
            fit = fit_run(Path(trace_path).parent, self.config).geometry
        except (CalibrationInputError, OSError, ValueError) as exc:
            log.warning("calibration check: the run cannot be fitted (%s)", exc)
            return {}
        online = self.estimate.geometry()
        on = _errors(online, true) if online is not None else (None, None, None)
        fl, fr, ft = _errors(fit, true)
        return {"calibration": CalibrationSection(
            true=geometry_section(true), fit=geometry_section(fit), fit_left_error=fl, fit_right_error=fr,
            fit_track_error=ft, online_left_error=on[0], online_right_error=on[1], online_track_error=on[2])}
