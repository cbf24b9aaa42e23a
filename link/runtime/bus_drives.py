"""The drive port of a robot: the CANSimple drive client on a python-can bus.

:class:`BusDrives` is the :class:`~link.runtime.ports.DriveIO` that
``difftrack controller`` runs: it opens the bus from a spec
(:func:`link.bus.open_bus`), logs every frame both ways to ``can.log``
(:class:`~link.canlog.CanLogger`) and talks to the two drives through
:class:`~link.odrive.pair.DrivePair`. The bench builds its emulated plants on
the same class; it may hand in ``wrap_bus`` to put its own
``can.BusABC`` wrappers (fault injection, a witness) between the bus and the
drive client, and, in lockstep, a bus it opened itself (``bus``). A robot
never does.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import can

from firmware_model.robot_config import RobotConfig
from firmware_model.supervisor_io import DriveAction
from link.bus import log_channel, open_bus, parse_spec, rx_clock_for
from link.canlog import CanLogger, FrameTap
from link.drives_config import DrivesConfig
from link.odrive import DrivePair, PreflightError, PreflightResult, run_preflight
from link.runtime.drive_port import BusWrapper, PortHooks, port_report, shut_port
from link.runtime.ports import Feedback

if TYPE_CHECKING:
    from link.runtime.runtime_config import RuntimeConfig

__all__ = ["BusDrives", "BusWrapper", "open_port", "wait_for_heartbeats"]


def wait_for_heartbeats(drives: DrivePair, timeout_s: float) -> bool:
    """Poll ``drives`` on the monotonic clock until both have a heartbeat or time runs out."""
    deadline = time.monotonic() + timeout_s
    while True:
        now = time.monotonic()
        drives.poll(now)
        if all(fb.heartbeat_time_s is not None for fb in drives.snapshot()):
            return True
        if now > deadline:
            return False
        time.sleep(0.005)


class BusDrives:
    """Both drives on one python-can bus, with every frame logged.

    Parameters
    ----------
    bus_spec
        A :func:`link.bus.open_bus` spec (``socketcan:can0`` on a robot).
    drives, robot
        The ``[drives]`` and ``[robot]`` sections (node ids, profile, gear,
        limits).
    log_path
        Where every frame sent and received is written (``can.log``).
    lockstep
        True in simulated time: every frame is stamped with the poll's time
        (deterministic), unless ``sim_clock`` is given, and ``can.log`` is
        written in batches (a crash loses at most the newest batch, which a
        re-run reproduces bit for bit); False: frames stamped with their
        python-can receive time, and every record written through to the
        operating system at once.
    wrap_bus
        The bench's wrapper of the opened bus (fault injection, a witness);
        ``None`` on a robot.
    bitrate
        Bit rate for interfaces that set it (slcan, gs_usb, pcan ...); see
        :func:`link.bus.open_bus`.
    preflight_period_s
        Run the pre-flight (:mod:`link.odrive.preflight`) in :meth:`wait_ready` for a
        loop of this period; ``None``: no pre-flight (the bench, whose
        emulated drives it configures itself).
    notify
        Called with each pre-flight check's line (the controller prints them).
    sim_clock
        Simulated time only: the clock the frames' timestamps are on (the
        bench's emulator stamps them with its simulated time), for honest
        receive times in lockstep (still deterministic).
    bus
        A bus already opened for ``bus_spec``'s medium, used (and shut down)
        instead of opening one: the bench's lockstep bus
        (:class:`hil_sim.emulator.lockstep_bus.LockstepBus`); ``None`` on a
        robot.
    extra_report
        The bench's own sections of :meth:`report` (the faults it injected
        through ``wrap_bus``); ``None`` on a robot.
    frame_tap
        Sees every frame ``can.log`` records (:data:`~link.canlog.FrameTap`):
        the run's recording; ``None``: nothing.

    Raises
    ------
    BusSpecError, can.CanError, OSError
        The bus cannot be opened (nothing is left open then).
    """

    outputs: tuple[str, ...] = ("can.log",)

    def __init__(self, bus_spec: str, drives: DrivesConfig, robot: RobotConfig, log_path: Path, *,
                 lockstep: bool = False, wrap_bus: BusWrapper | None = None, bitrate: int | None = None,
                 preflight_period_s: float | None = None, notify: Callable[[str], None] | None = None,
                 sim_clock: Callable[[], float] | None = None, bus: can.BusABC | None = None,
                 extra_report: Callable[[], Mapping[str, object]] | None = None,
                 frame_tap: FrameTap | None = None) -> None:
        interface = parse_spec(bus_spec)[0]
        self._extra_report = extra_report
        self._drives_cfg = drives
        self._preflight_period_s = preflight_period_s
        self._notify = notify
        #: The pre-flight's result once it ran (in :meth:`wait_ready`).
        self.preflight: PreflightResult | None = None
        self.raw_bus = open_bus(bus_spec, bitrate=bitrate) if bus is None else bus
        bus = self.raw_bus
        try:
            if wrap_bus is not None:
                bus = wrap_bus(self.raw_bus)
            # candump's .log names the bus in every record; the other formats number channels.
            channel = log_channel(bus_spec) if Path(log_path).suffix == ".log" else None
            self.logger = CanLogger(log_path, channel=channel, write_through=not lockstep, tap=frame_tap)
        except BaseException:
            bus.shutdown()
            raise
        self.bus = bus
        rx_clock = sim_clock if lockstep else rx_clock_for(bus_spec)
        self.drives = DrivePair(bus, drives, robot, logger=self.logger,
                                rx_clock=rx_clock,
                                log_clock=None if lockstep else (rx_clock or time.time),
                                bus_echoes=interface == "udp_multicast")
        self._closed = False

    def start(self, t0_s: float) -> None:
        """Nothing to start: the drives are already on the bus."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Poll until both drives have sent a heartbeat; then the pre-flight, when asked for.

        Raises
        ------
        PreflightError
            The pre-flight refused arming (every failed check named).
        """
        if not wait_for_heartbeats(self.drives, timeout_s):
            return False
        if self._preflight_period_s is not None:
            self.preflight = run_preflight(self.drives, self._drives_cfg, period_s=self._preflight_period_s)
            if self._notify is not None:
                for check in self.preflight.checks:
                    self._notify(check.line())
            if not self.preflight.ok:
                raise PreflightError(self.preflight)
        return True

    def sense(self, now_s: float) -> Feedback:
        """Drain the bus (bounded, never blocking), ask for what is due; the newest feedback of both drives."""
        self.drives.poll(now_s)
        self.drives.send_due_requests(now_s)
        return self.drives.snapshot()

    def encoder_arrivals(self) -> list[tuple[int, float]]:
        """(wheel, receive time) of every encoder frame since the last call (the loop's phase lock)."""
        return self.drives.drain_encoder_arrivals()

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided: arming, setpoints, disarm, e-stop."""
        d = self.drives
        if action is DriveAction.REQUEST_ARM:
            d.arm(now_s)
        elif action is DriveAction.DISARM:
            d.disarm(now_s)
        elif action is DriveAction.ESTOP:
            d.estop(now_s)
        elif action is DriveAction.CLEAR_ERRORS:
            d.clear_errors(now_s)
        if wheel_cmd is not None and action is not DriveAction.DISARM and action is not DriveAction.ESTOP:
            d.command(wheel_cmd, now_s)

    def report(self) -> dict[str, object]:
        """The ``can`` counters (the drive client's and the log's)."""
        return port_report(self.drives.counters(), self.drives.traffic.counters(), self.logger,
                           preflight=self.preflight, extra_report=self._extra_report)

    def command_intervals_s(self) -> list[float] | None:
        """Not measured here: only the drives see when setpoints arrive."""
        return None

    def watchdog_trips(self) -> int | None:
        """Not measured here: a drive's watchdog trips on the drive."""
        return None

    def close(self) -> None:
        """Flush the log and shut the bus (and any wrapper) down; idempotent."""
        if self._closed:
            return
        self._closed = True
        shut_port(self.logger, self.bus)


def open_port(config: RuntimeConfig, bus_spec: str, log_path: Path, *, lockstep: bool, bitrate: int | None,
              preflight_period_s: float | None, notify: Callable[[str], None] | None,
              hooks: PortHooks) -> BusDrives:
    """The ODrive family's port (``[drives] protocol = "odrive"``; see :func:`link.runtime.drive_port.open_drive_port`).

    The drives stream on their own, so the bench's ``settle`` hook is not needed.
    """
    return BusDrives(bus_spec, config.drives, config.robot, log_path, lockstep=lockstep, wrap_bus=hooks.wrap_bus,
                     bitrate=bitrate, preflight_period_s=preflight_period_s, notify=notify,
                     sim_clock=hooks.sim_clock, bus=hooks.bus, extra_report=hooks.extra_report,
                     frame_tap=hooks.frame_tap)
