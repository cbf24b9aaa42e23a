"""What every ``difftrack drives`` sub-command on ODrive drives shares: the open bus and its monitor.

:class:`Session` is the bus of ``--bus``/``--bitrate`` with a
:class:`~link.tools.monitor.BusMonitor` on it and the robot's configuration;
:func:`fmt` and :func:`version_text` are how the sub-commands print an
endpoint value and a drive's versions.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from link.drives_config import DrivesConfig
    from link.runtime.runtime_config import RuntimeConfig
    from link.tools.monitor import BusMonitor

__all__ = ["Session", "fmt", "open_session", "version_text"]


@dataclass
class Session:
    """An open bus with a monitor on it, and the robot's configuration."""

    config: RuntimeConfig
    monitor: BusMonitor
    spec: str

    @property
    def drives(self) -> DrivesConfig:
        return self.config.drives

    def close(self) -> None:
        self.monitor.bus.shutdown()


def open_session(args: argparse.Namespace) -> Session:
    """The bus of ``--bus``/``--bitrate`` with a monitor on it, and the configuration of ``--config``/``--set``."""
    from link.bus import open_bus, parse_spec, resolve_bus, rx_clock_for
    from link.runtime.runtime_config import load_config
    from link.tools.monitor import BusMonitor

    config = load_config(args.config, args.overrides)
    spec, bitrate = resolve_bus(args.bus, fallback="udp", bitrate=args.bitrate)
    bus = open_bus(spec, bitrate=bitrate)
    monitor = BusMonitor(bus, config.drives, bus_echoes=parse_spec(spec)[0] == "udp_multicast",
                         rx_clock=rx_clock_for(spec))
    return Session(config, monitor, spec)


def fmt(value: object) -> str:
    """An endpoint value as a user reads it (float32 to 6 digits)."""
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


def version_text(monitor: BusMonitor, node: int) -> tuple[str, str]:
    """``node``'s firmware and hardware versions from its latest Get_Version answer, as text."""
    from link.odrive import Cmd
    from link.odrive.sdo import version_string

    c = monitor.client(node)
    d = None if c is None else c.latest(Cmd.GET_VERSION)
    if d is None:
        return ("n/a (0.5.6)" if monitor.codec.profile == "odrive-0.5.6" else "no reply"), "-"
    v = {k: int(x) for k, x in d.values.items()}
    return (version_string(v["fw_version_major"], v["fw_version_minor"], v["fw_version_revision"]),
            version_string(v["hw_version_major"], v["hw_version_minor"], v["hw_version_variant"]))
