"""The bench's configuration: the robot's sections plus the emulator's, the faults' and a seed.

:class:`RunConfig` is a :class:`~link.runtime.runtime_config.RuntimeConfig`
(what the robot runs with) with the keys that only the bench has:
``[emulator]`` (the emulated drives and robot), ``[emulator_gnss]`` and
``[emulator_imu]`` (its GNSS receiver and gyro), ``[faults]`` (fault
injection), ``[emulated_pose]`` (the true pose published as an external
pose source), the top-level ``seed`` and ``calibration_fit`` (the geometry
estimates checked against the truth at the run's end). It is loaded by the robot's loader
(:func:`link.runtime.runtime_config.load_sections`): the defaults in code,
then the user file and ``--set`` overrides; unknown keys are refused naming
the key.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from firmware_model.schema import section, sections_of, setting
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig
from hil_sim.emulator.pose_config import EmulatedPoseConfig
from hil_sim.emulator.sensor_config import EmulatorGnssConfig, EmulatorImuConfig
from link.runtime.runtime_config import RuntimeConfig, dump_toml, load_sections, parse_override

__all__ = ["SECTIONS", "RunConfig", "dump_toml", "load_config", "parse_override"]


@dataclass(frozen=True, slots=True)
class RunConfig(RuntimeConfig):
    """The whole configuration of a bench run: the robot's sections and the bench's."""

    emulator: EmulatorConfig = section(EmulatorConfig)
    emulator_gnss: EmulatorGnssConfig = section(EmulatorGnssConfig)
    emulator_imu: EmulatorImuConfig = section(EmulatorImuConfig)
    faults: FaultConfig = section(FaultConfig)
    emulated_pose: EmulatedPoseConfig = section(EmulatedPoseConfig)
    seed: int = setting(
        1, lo=0, doc="Seeds the emulator's noise and the fault injection: a run with the same seed and "
                     "configuration is the same run.")
    calibration_fit: bool = setting(
        False, doc="At the run's end, fit the wheel radii and track width as `difftrack calibrate` does and compare "
                   "the fit and the fusion's own estimate with the emulated robot's true geometry (report.json's "
                   "`calibration`).")


#: Section name -> dataclass for a bench run: the robot's, then the bench's. Order is the order of the dumped file.
SECTIONS: Mapping[str, type] = sections_of(RunConfig)


def load_config(path: Path | None = None, overrides: Iterable[str] = ()) -> RunConfig:
    """Build the validated bench configuration.

    Parameters
    ----------
    path
        A user TOML file, or ``None`` for the defaults alone.
    overrides
        ``section.key=value`` strings (or ``seed=N``), applied last, in order.

    Raises
    ------
    ParameterError
        Naming every bad key: unknown sections or keys, wrong types, values
        out of range, a file that is not valid TOML.
    """
    return load_sections(RunConfig, (), path, overrides)
