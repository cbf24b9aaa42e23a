"""The drive port of the family on the bus: ``[drives] protocol`` picks it, nothing else needs to know.

:func:`open_drive_port` is what ``difftrack controller`` (and the bench's
emulated plants) call for the robot's :class:`~link.runtime.ports.DriveIO`:
:data:`FAMILIES` names, for each ``protocol``, the module and factory that
build it, imported only when that family is asked for (the CiA 402 family
needs ``canopen``, which a robot on ODrives does not install), in the way
python-can's ``BACKENDS`` names its interfaces. The runner, the loop and the
supervisor see the port alone.

The bench hands in what it adds to a deployed port (:class:`PortHooks`); a
robot hands in none.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import can

from link.canlog import CanLogger, FrameTap
from link.errors import LinkError

if TYPE_CHECKING:
    from link.runtime.ports import DriveIO
    from link.runtime.runtime_config import RuntimeConfig

BusWrapper = Callable[[can.BusABC], can.BusABC]
"""Wraps the opened bus in another ``can.BusABC`` (python-can's pattern); owns the inner bus."""


@dataclass(frozen=True, slots=True)
class PortHooks:
    """What the bench, or the run's recording, adds to a deployed drive port (every field ``None`` on a robot
    that records nothing).

    Attributes
    ----------
    wrap_bus
        Its wrapper of the opened bus (fault injection, a witness).
    bus
        A bus it opened itself (its lockstep bus), used instead of opening one.
    sim_clock
        Lockstep: the clock received frames are stamped on (the emulator's).
    extra_report
        Its own sections of the port's report (the faults it injected).
    settle
        Lockstep: advance its emulated drives to ``now_s``, so that they answer
        what the port just sent within the same cycle. A family whose drives
        answer a request of the master's (CiA 402: the SYNC, and the bring-up's
        SDO) calls it; one whose drives stream on their own (ODrive) does not
        need it.
    frame_tap
        Sees every frame ``can.log`` records (:data:`~link.canlog.FrameTap`): the
        run's recording (``run.mcap``, on a robot too).
    """

    wrap_bus: BusWrapper | None = None
    bus: can.BusABC | None = None
    sim_clock: Callable[[], float] | None = None
    extra_report: Callable[[], Mapping[str, object]] | None = None
    settle: Callable[[float], None] | None = None
    frame_tap: FrameTap | None = None


class _AsDict(Protocol):
    def as_dict(self) -> dict[str, object]: ...


def port_report(counters: Mapping[str, object], traffic: Mapping[str, object], logger: CanLogger, *,
                preflight: _AsDict | None, extra_report: Callable[[], Mapping[str, object]] | None,
                **sections: object) -> dict[str, object]:
    """A drive port's report: the ``can`` counters (the client's, the log's, the traffic's), the family's own
    ``sections``, the pre-flight when it ran, then the bench's sections (:attr:`PortHooks.extra_report`)."""
    out: dict[str, object] = {"can": {**counters, "log_records": logger.records_written,
                                      "log_write_errors": logger.write_errors, **traffic}, **sections}
    if preflight is not None:
        out["preflight"] = preflight.as_dict()
    if extra_report is not None:
        out.update(extra_report())
    return out


def shut_port(logger: CanLogger, bus: can.BusABC) -> None:
    """Flush and close a port's ``can.log``, then shut its bus (and any wrapper) down."""
    logger.close()
    try:
        bus.shutdown()
    except Exception:  # noqa: BLE001 - shutting down, nothing to do about it
        pass


class PortFactory(Protocol):
    """How a family builds its port (each family's module has one, named in :data:`FAMILIES`)."""

    def __call__(self, config: RuntimeConfig, bus_spec: str, log_path: Path, *, lockstep: bool,
                 bitrate: int | None, preflight_period_s: float | None, notify: Callable[[str], None] | None,
                 hooks: PortHooks) -> DriveIO:
        ...


#: ``[drives] protocol`` -> (module, factory): the port of each drive family, imported when asked for.
FAMILIES: Mapping[str, tuple[str, str]] = {
    "odrive": ("link.runtime.bus_drives", "open_port"),
    "cia402": ("link.runtime.cia402_drives", "open_port"),
}


class FamilyUnavailable(LinkError, ImportError):
    """The family's package is not installed (``canopen`` for ``cia402``)."""


def port_factory(protocol: str) -> PortFactory:
    """The factory of ``protocol``'s port.

    Raises
    ------
    FamilyUnavailable
        A package the family needs is not installed (the message says which extra installs it).
    KeyError
        An unknown protocol (the configuration refuses one first).
    """
    module, name = FAMILIES[protocol]
    try:
        factory: PortFactory = getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        raise FamilyUnavailable(f"[drives] protocol = {protocol!r} needs {exc.name}: "
                                f"pip install 'difftrack[{protocol}]'") from exc
    return factory


def open_drive_port(config: RuntimeConfig, bus_spec: str, log_path: Path, *, lockstep: bool = False,
                    bitrate: int | None = None, preflight_period_s: float | None = None,
                    notify: Callable[[str], None] | None = None, hooks: PortHooks | None = None) -> DriveIO:
    """The drive port of ``config.drives.protocol`` on ``bus_spec``, every frame logged to ``log_path``.

    Parameters
    ----------
    config
        The robot's configuration (``[drives]``, ``[robot]``, ``[cia402]``).
    bus_spec, bitrate
        The bus (see :func:`link.bus.open_bus`).
    log_path
        ``can.log``.
    lockstep
        Simulated time (frames stamped with the poll's time, the log written in batches).
    preflight_period_s
        Run the family's pre-flight before arming, for a loop of this period; ``None``: none.
    notify
        Called with each pre-flight check's line.
    hooks
        The bench's additions and the recording's tap; ``None``: none.

    Raises
    ------
    FamilyUnavailable
        The family's package is not installed.
    BusSpecError, can.CanError, OSError
        The bus cannot be opened (nothing is left open then).
    """
    factory = port_factory(config.drives.protocol)
    return factory(config, bus_spec, log_path, lockstep=lockstep, bitrate=bitrate,
                   preflight_period_s=preflight_period_s, notify=notify, hooks=hooks or PortHooks())
