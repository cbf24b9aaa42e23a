"""The bench's configuration: the robot's sections plus the emulator's, the faults' and a seed.

:class:`RunConfig` is a :class:`~link.runtime.runtime_config.RuntimeConfig`
(what the robot runs with) with more keys that only the bench has:
``[emulator]`` (the emulated drives and robot), ``[faults]`` (fault
injection), ``[emulated_pose]`` (the true pose published as an external
pose source) and the top-level ``seed``. It is loaded by the robot's loader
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
from link.runtime.runtime_config import RuntimeConfig, dump_toml, load_sections, parse_override

__all__ = ["SECTIONS", "RunConfig", "dump_toml", "load_config", "parse_override"]


@dataclass(frozen=True, slots=True)
class RunConfig(RuntimeConfig):
    """The whole configuration of a bench run: the robot's sections and the bench's."""

    emulator: EmulatorConfig = section(EmulatorConfig)
    faults: FaultConfig = section(FaultConfig)
    emulated_pose: EmulatedPoseConfig = section(EmulatedPoseConfig)
    seed: int = setting(
        1, lo=0, doc="Seeds the emulator's noise and the fault injection: a run with the same seed and "
                     "configuration is the same run.")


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
