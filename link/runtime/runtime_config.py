"""The robot's configuration and its loader: one place, TOML, unknown keys refused.

A robot has these sections and no others: ``robot``, ``controller``,
``estimator``, ``localisation``, ``scenario``, ``failsafe``, ``loop``, ``drives``,
``cia402``, ``mavlink``: the fields of :class:`RuntimeConfig` (:data:`RUNTIME_SECTIONS`).
The bench adds its own (the emulator, fault injection, a seed) in
:mod:`hil_sim.run_config`, through the same loader: :func:`load_sections`
takes the configuration class whose keys it accepts, so a key of a section
the robot does not have (``faults.drop_rate``) is refused on the robot as
unknown.

The defaults are the code's: each key is declared once, in its section
(:func:`firmware_model.schema.setting`). The effective configuration is
those defaults, then an optional user file (``--config FILE``), then
``--set section.key=value`` overrides whose values are parsed as TOML values
(a value that is not valid TOML, such as ``circle``, is taken as a string).
Every section is a frozen, validated dataclass; every error names the full
key, and an unknown key the nearest known one.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from firmware_model.controller_config import ControllerConfig
from firmware_model.errors import ParameterError
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.fusion.config import LocalisationConfig
from firmware_model.latency import EstimatorConfig
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.schema import (
    Section,
    Violations,
    keys_of,
    raise_if,
    section,
    sections_of,
    value_violations,
)
from firmware_model.schema_toml import from_toml, nearest, section_from_mapping, unknown
from link.cia402.config import Cia402Config
from link.drives_config import DrivesConfig
from link.mavlink.mavlink_config import MavlinkConfig
from link.runtime.loop_config import LoopTimingConfig


@dataclass(frozen=True, slots=True)
class RuntimeConfig(Section):
    """What ``difftrack controller`` runs with: one validated section per component."""

    robot: RobotConfig = section(RobotConfig)
    controller: ControllerConfig = section(ControllerConfig)
    estimator: EstimatorConfig = section(EstimatorConfig)
    localisation: LocalisationConfig = section(LocalisationConfig)
    scenario: ScenarioConfig = section(ScenarioConfig)
    failsafe: FailsafeConfig = section(FailsafeConfig)
    loop: LoopTimingConfig = section(LoopTimingConfig)
    drives: DrivesConfig = section(DrivesConfig)
    cia402: Cia402Config = section(Cia402Config)
    mavlink: MavlinkConfig = section(MavlinkConfig)

    def as_dict(self) -> dict[str, Any]:
        """Plain, TOML/JSON-friendly form (tuples as lists): top-level keys, then sections."""
        out: dict[str, Any] = {k.name: _plain(getattr(self, k.name)) for k in keys_of(type(self))}
        for name in sections_of(type(self)):
            out[name] = _plain(dataclasses.asdict(getattr(self, name)))
        return out


#: Section name -> dataclass, for a robot. Order is the order of the dumped file.
RUNTIME_SECTIONS: Mapping[str, type] = sections_of(RuntimeConfig)

C = TypeVar("C", bound=RuntimeConfig)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def parse_override(text: str) -> tuple[str | None, str, Any]:
    """Split ``section.key=value`` (or a top-level ``key=value``) and parse the value as TOML.

    Returns ``(section, key, value)``, ``section`` ``None`` for a key
    without a dot.

    Raises
    ------
    ParameterError
        When the text has no ``=``.
    """
    if "=" not in text:
        raise ParameterError([(text, "an override must look like section.key=value")])
    dotted, raw = text.split("=", 1)
    dotted = dotted.strip()
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    if "." not in dotted:
        return None, dotted, value
    name, key = dotted.split(".", 1)
    return name, key, value


def dotted_keys(schema: type) -> list[str]:
    """Every key ``schema`` accepts: ``section.key``, and the top-level keys."""
    return [k.name for k in keys_of(schema)] + [f"{name}.{k.name}" for name, cls in sections_of(schema).items()
                                                 for k in keys_of(cls)]


def _merge(base: dict[str, Any], extra: Mapping[str, Any], where: str, schema: type) -> None:
    top = {k.name for k in keys_of(schema)}
    sections = sections_of(schema)
    for name, table in extra.items():
        if name in top:
            base[name] = table
            continue
        key = name if not where else f"{where}:{name}"
        if name not in sections:
            raise ParameterError([(key, unknown(name, [*sections, *top], "section or key"))])
        if not isinstance(table, Mapping):
            raise ParameterError([(key, "expected a table")])
        base.setdefault(name, {}).update(table)


def _override(table: dict[str, Any], text: str, schema: type) -> None:
    name, key, value = parse_override(text)
    top = [k.name for k in keys_of(schema)]
    if name is None:
        if key not in top:
            near = nearest(key, top)
            raise ParameterError([(key, "an override key must be section.key"
                                   + (f" (or {', '.join(top)})" if top else "")
                                   + (f"; did you mean {near}?" if near else ""))])
        table[key] = value
        return
    sections = sections_of(schema)
    if name not in sections:
        near = nearest(f"{name}.{key}", dotted_keys(schema))
        message = f"unknown section; did you mean {near}?" if near else unknown(name, sections, "section")
        raise ParameterError([(f"{name}.{key}", message)])
    table.setdefault(name, {})[key] = value


#: A configuration file larger than this is not one (``/dev/zero``, a log given by mistake).
MAX_CONFIG_BYTES = 1 << 20


def _read_config_text(path: Path) -> str:
    """The text of a configuration file, or a :class:`ParameterError` naming the file and what is wrong."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ParameterError([(str(path), "config file not found")]) from None
    except IsADirectoryError:
        raise ParameterError([(str(path), "is a directory, not a config file")]) from None
    except OSError as exc:
        raise ParameterError([(str(path), f"cannot be read: {exc.strerror or exc}")]) from exc
    if len(data) > MAX_CONFIG_BYTES:
        raise ParameterError([(str(path), f"larger than {MAX_CONFIG_BYTES} bytes: not a config file")])
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError([(str(path), f"not UTF-8 text (byte {exc.start})")]) from exc


def build(cls: type[C], table: Mapping[str, Any]) -> C:
    """The configuration ``cls`` from a merged table (sections and top-level keys), every violation at once."""
    violations: Violations = []
    built: dict[str, Any] = {}
    for name, section_cls in sections_of(cls).items():
        try:
            built[name] = section_from_mapping(section_cls, table.get(name, {}), name)
        except ParameterError as exc:
            violations.extend(exc.violations)
    for k in keys_of(cls):
        if k.name in table:
            built[k.name] = from_toml(k, table[k.name])
            violations.extend(value_violations(k, built[k.name], k.name))
    raise_if(violations)
    return cls(**built)


def load_sections(cls: type[C], layers: Iterable[Mapping[str, Any]] = (), path: Path | None = None,
                  overrides: Iterable[str] = ()) -> C:
    """Build a validated configuration of class ``cls``: its defaults, ``layers``, a file, overrides.

    Parameters
    ----------
    cls
        :class:`RuntimeConfig` or a subclass; its sections and top-level
        keys are the keys accepted, everything else is refused.
    layers
        Tables merged over the defaults, in order (a recorded run's
        configuration, for one).
    path
        A user TOML file, or ``None``.
    overrides
        ``section.key=value`` strings, applied last, in order.

    Raises
    ------
    ParameterError
        Naming every bad key: unknown sections or keys (with the nearest
        known one), wrong types, values out of range, a file that is not
        valid TOML.
    """
    table: dict[str, Any] = {}
    for layer in layers:
        _merge(table, layer, "", cls)
    if path is not None:
        try:
            user = tomllib.loads(_read_config_text(Path(path)))
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError([(str(path), f"not valid TOML: {exc}")]) from exc
        _merge(table, user, str(path), cls)
    for text in overrides:
        _override(table, text, cls)
    return build(cls, table)


def load_config(path: Path | None = None, overrides: Iterable[str] = ()) -> RuntimeConfig:
    """The robot's validated configuration: the defaults, ``path``, ``overrides``.

    Raises
    ------
    ParameterError
        Naming every bad key (see :func:`load_sections`).
    """
    return load_sections(RuntimeConfig, (), path, overrides)


def dump_toml(config: RuntimeConfig) -> str:
    """Render a configuration as TOML text (the format ``--config`` reads).

    A disabled value (``None`` in code) is written as the string ``"none"``.
    """
    lines: list[str] = ["# difftrack run configuration. \"none\" disables a limit or timeout."]
    plain = config.as_dict()
    for k in keys_of(type(config)):
        lines.append(f"{k.name} = {toml_value(plain[k.name])}")
    lines.append("")
    for name in sections_of(type(config)):
        lines.append(f"[{name}]")
        for key, value in plain[name].items():
            lines.append(f"{key} = {toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def _toml_char(c: str) -> str:
    """One character of a TOML basic string: quotes, backslashes and control characters escaped."""
    if c in ('"', "\\"):
        return "\\" + c
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04X}"
    return c


def toml_value(value: Any) -> str:
    """A value as TOML text, as ``--set key=VALUE`` parses it back (``None`` -> ``"none"``, floats exact)."""
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + "".join(_toml_char(c) for c in value) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot render {value!r} as a configuration value")
