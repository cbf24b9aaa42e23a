"""Loading the run configuration: one place, TOML, unknown keys rejected.

The effective configuration is built in three layers: the shipped defaults
(``hil_sim/defaults.toml``, which mirrors the dataclass defaults in code), an
optional user file (``--config FILE``), then ``--set section.key=value``
overrides whose values are parsed as TOML values (a value that is not valid
TOML, such as ``circle``, is taken as a string). Every section is a frozen,
validated dataclass; any error names the full key.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from firmware_model.config import section_from_mapping
from firmware_model.errors import ParameterError
from firmware_model.latency import EstimatorConfig
from firmware_model.params import ControllerConfig, RobotConfig, ScenarioConfig
from firmware_model.supervisor_params import FailsafeConfig
from hil_sim.emulator.params import EmulatorConfig, FaultConfig
from hil_sim.timing_params import LoopTimingConfig
from link.mavlink.config import MavlinkConfig
from link.params import DrivesConfig

#: Section name -> dataclass. Order is the order of the dumped file.
SECTIONS: dict[str, type] = {
    "robot": RobotConfig,
    "controller": ControllerConfig,
    "estimator": EstimatorConfig,
    "scenario": ScenarioConfig,
    "failsafe": FailsafeConfig,
    "loop": LoopTimingConfig,
    "drives": DrivesConfig,
    "emulator": EmulatorConfig,
    "faults": FaultConfig,
    "mavlink": MavlinkConfig,
}


@dataclass(frozen=True, slots=True)
class RunConfig:
    """The whole configuration of a run, one validated section per component."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    #: The paper's controller with the improvements of docs/controllers.md on
    #: (local origin, re-join, time scaling): what a robot should run. The
    #: paper as published is ``--set controller.local_origin=false
    #: --set controller.rejoin=false --set controller.time_scaling=false``
    #: (and ``ControllerConfig()`` in code).
    controller: ControllerConfig = field(default_factory=lambda: ControllerConfig(
        local_origin=True, rejoin=True, time_scaling=True))
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    loop: LoopTimingConfig = field(default_factory=LoopTimingConfig)
    drives: DrivesConfig = field(default_factory=DrivesConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    seed: int = 1

    def as_dict(self) -> dict[str, Any]:
        """Plain, TOML/JSON-friendly form (tuples as lists)."""
        out: dict[str, Any] = {"seed": self.seed}
        for name in SECTIONS:
            out[name] = _plain(dataclasses.asdict(getattr(self, name)))
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def default_table() -> dict[str, Any]:
    """The shipped default file, parsed."""
    text = resources.files("hil_sim").joinpath("defaults.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def parse_override(text: str) -> tuple[str | None, str, Any]:
    """Split ``section.key=value`` (or the top-level ``seed=N``) and parse
    the value as a TOML value.

    Raises
    ------
    ParameterError
        When the text has no ``=`` or no ``section.`` prefix.
    """
    if "=" not in text:
        raise ParameterError([(text, "an override must look like section.key=value")])
    dotted, raw = text.split("=", 1)
    dotted = dotted.strip()
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    if dotted == "seed":
        return None, "seed", value
    if "." not in dotted:
        raise ParameterError([(dotted, "an override key must be section.key (or seed)")])
    section, key = dotted.split(".", 1)
    return section, key, value


def _merge(base: dict[str, Any], extra: Mapping[str, Any], where: str) -> None:
    for name, table in extra.items():
        if name == "seed":
            base["seed"] = table
            continue
        if name not in SECTIONS:
            raise ParameterError([(name if not where else f"{where}:{name}",
                                   f"unknown section (known: {', '.join(SECTIONS)}, seed)")])
        if not isinstance(table, Mapping):
            raise ParameterError([(name, "expected a table")])
        base.setdefault(name, {}).update(table)


def load_config(path: Path | None = None, overrides: Iterable[str] = ()) -> RunConfig:
    """Build the validated run configuration.

    Parameters
    ----------
    path
        A user TOML file, or ``None`` for the shipped defaults alone.
    overrides
        ``section.key=value`` strings, applied last, in order.

    Raises
    ------
    ParameterError
        Naming every bad key: unknown sections or keys, wrong types, values
        out of range, a file that is not valid TOML.
    """
    table: dict[str, Any] = {}
    _merge(table, default_table(), "")
    if path is not None:
        try:
            user = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ParameterError([(str(path), "config file not found")]) from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError([(str(path), f"not valid TOML: {exc}")]) from exc
        _merge(table, user, str(path))
    for text in overrides:
        section, key, value = parse_override(text)
        if section is None:
            table["seed"] = value
            continue
        if section not in SECTIONS:
            raise ParameterError([(f"{section}.{key}", f"unknown section (known: {', '.join(SECTIONS)}, seed)")])
        table.setdefault(section, {})[key] = value
    violations: list[tuple[str, str]] = []
    built: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        try:
            built[name] = section_from_mapping(cls, table.get(name, {}), name)
        except ParameterError as exc:
            violations.extend(exc.violations)
    seed = table.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        violations.append(("seed", f"must be a non-negative integer, got {seed!r}"))
    if violations:
        raise ParameterError(violations)
    return RunConfig(seed=seed, **built)


def dump_toml(config: RunConfig) -> str:
    """Render a configuration as TOML text (the format ``--config`` reads).

    A disabled value (``None`` in code) is written as the string ``"none"``.
    """
    lines: list[str] = ["# difftrack run configuration. \"none\" disables a limit or timeout.",
                        f"seed = {config.seed}", ""]
    plain = config.as_dict()
    for name in SECTIONS:
        lines.append(f"[{name}]")
        for key, value in plain[name].items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot render {value!r}")
