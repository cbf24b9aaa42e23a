"""What the ``difftrack drives`` sub-commands share: the bus opened with a monitor on it, and how values read.

(:mod:`link.tools.drives_cli` and :mod:`link.tools.drives_configure` both
stand on it.)
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from link.drives_config import DrivesConfig
    from link.runtime.runtime_config import RuntimeConfig
    from link.tools.monitor import BusMonitor

__all__ = ["DEFAULT_ENCODER_MS", "DriveSession", "fmt_value", "open_session", "version_text"]

#: Default encoder message period written by ``configure`` (ODrive's own default).
DEFAULT_ENCODER_MS = 10


@dataclass
class DriveSession:
    """An open bus with a monitor on it, and the robot's configuration."""

    config: RuntimeConfig
    monitor: BusMonitor
    spec: str

    @property
    def drives(self) -> DrivesConfig:
        """``[drives]``."""
        return self.config.drives

    def close(self) -> None:
        """Shut the bus."""
        self.monitor.bus.shutdown()


def open_session(args: argparse.Namespace) -> DriveSession:
    """The bus of ``--bus``/``--bitrate`` with a monitor on it, and the configuration of ``--config``/``--set``."""
    from link.bus import open_bus, parse_spec, resolve_bus, rx_clock_for
    from link.runtime.runtime_config import load_config
    from link.tools.monitor import BusMonitor

    config = load_config(args.config, args.overrides)
    spec, bitrate = resolve_bus(args.bus, fallback="udp", bitrate=args.bitrate)
    bus = open_bus(spec, bitrate=bitrate)
    monitor = BusMonitor(bus, config.drives, bus_echoes=parse_spec(spec)[0] == "udp_multicast",
                         rx_clock=rx_clock_for(spec))
    return DriveSession(config, monitor, spec)


def fmt_value(value: object) -> str:
    """An endpoint value as a user reads it (float32 to 6 digits)."""
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


def version_text(monitor: BusMonitor, node: int) -> tuple[str, str]:
    """(firmware, hardware) version of ``node`` as its Get_Version reply gives them."""
    from link.odrive import Cmd
    from link.odrive.sdo import version_string

    c = monitor.client(node)
    d = None if c is None else c.latest(Cmd.GET_VERSION)
    if d is None:
        return ("n/a (0.5.6)" if monitor.codec.profile == "odrive-0.5.6" else "no reply"), "-"
    v = {k: int(x) for k, x in d.values.items()}
    return (version_string(v["fw_version_major"], v["fw_version_minor"], v["fw_version_revision"]),
            version_string(v["hw_version_major"], v["hw_version_minor"], v["hw_version_variant"]))
