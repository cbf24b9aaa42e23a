"""The drive port of a robot with CiA 402 drives: :class:`Cia402Drives`, a :class:`~link.runtime.ports.DriveIO`.

The runner, the loop, the supervisor and the campaign see the same port and
the same :class:`~firmware_model.feedback.DriveFeedback` as with the ODrive
family (:class:`~link.runtime.bus_drives.BusDrives`); what differs is on the
wire (:mod:`link.cia402.pair`). Per cycle:

- :meth:`Cia402Drives.sense`: drain the bus, service the bring-up, send the
  cycle's SYNC, then (when set) let the bench's emulated drives answer it
  (the bench's ``settle`` hook, lockstep) or wait up to ``sync_window_s`` for the TPDOs
  (wall time), drain again; the newest feedback;
- :meth:`Cia402Drives.act`: the supervisor's action (arm, disarm, quick stop
  as the e-stop, fault reset as clear-errors), then RPDO1 to each drive.

Before the loop (wall time), :meth:`Cia402Drives.wait_ready` brings both
drives up (NMT, SDO configuration, NMT start) and runs the pre-flight
(:mod:`link.cia402.preflight`). In lockstep the bring-up runs inside the
first :meth:`~Cia402Drives.sense`: with ``settle`` the emulated drives
answer each SDO request at once, so it ends within that call, at time 0.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from firmware_model.supervisor_io import DriveAction
from link.bus import log_channel, open_bus, parse_spec, rx_clock_for
from link.canlog import CanLogger
from link.cia402.config import Cia402Setup
from link.cia402.pair import Cia402Pair
from link.cia402.preflight import run_preflight
from link.preflight_result import PreflightError, PreflightResult
from link.runtime.drive_port import PortHooks, port_report, shut_port
from link.runtime.ports import Feedback

if TYPE_CHECKING:
    from link.runtime.runtime_config import RuntimeConfig

__all__ = ["Cia402Drives", "open_port"]

#: Lockstep only: the bench's emulated drives advanced to ``now_s`` (they answer what was sent).
Settle = Callable[[float], None]
#: The most SDO rounds the bring-up may take inside one lockstep ``sense`` (a guard against a node that
#: never answers: the channel's time-outs end the bring-up later, on the loop's clock).
_SETTLE_ROUNDS = 200
#: Wall time: how long the first cycle may wait for its own SYNC's TPDOs.
FIRST_CYCLE_WAIT_S = 0.2
#: A SYNC a drive did not answer (lost, or its answer lost) is sent again this many times within the cycle,
#: where the cycle waits for the answers (lockstep; wall time with a sync window, after half of it).
SYNC_REPEATS = 1


class Cia402Drives:
    """Both CiA 402 drives on one python-can bus, with every frame logged (see the module docstring).

    Parameters
    ----------
    bus_spec
        A :func:`link.bus.open_bus` spec (``socketcan:can0`` on a robot).
    cfg
        The family's settings.
    log_path
        Where every frame sent and received is written (``can.log``).
    lockstep
        Simulated time: frames stamped with the poll's time (or ``sim_clock``),
        ``can.log`` written in batches.
    bitrate
        Bit rate for interfaces that set it (see :func:`link.bus.open_bus`).
    preflight_period_s
        Run the pre-flight in :meth:`wait_ready` for a loop of this period;
        ``None``: no pre-flight.
    notify
        Called with each pre-flight check's line.
    hooks
        The bench's additions (:class:`~link.runtime.drive_port.PortHooks`):
        its bus wrapper, its lockstep bus and clock, its report sections, and
        ``settle``, which advances its emulated drives to ``now_s`` after each
        SYNC and bring-up request; none on a robot.
    clock, sleep
        Wall time: the monotonic clock and sleep of :meth:`wait_ready` and of
        the sync window.

    Raises
    ------
    BusSpecError, can.CanError, OSError, MappingError
        The bus cannot be opened or the EDS read (nothing is left open then).
    """

    outputs: tuple[str, ...] = ("can.log",)

    def __init__(self, bus_spec: str, cfg: Cia402Setup, log_path: Path, *, lockstep: bool = False,
                 bitrate: int | None = None, preflight_period_s: float | None = None,
                 notify: Callable[[str], None] | None = None, hooks: PortHooks | None = None,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        interface = parse_spec(bus_spec)[0]
        hooks = hooks or PortHooks()
        self.cfg = cfg
        self._preflight_period_s = preflight_period_s
        self._notify = notify
        self._after_sync: Settle | None = hooks.settle
        self._extra_report: Callable[[], Mapping[str, object]] | None = hooks.extra_report
        self._clock = clock
        self._sleep = sleep
        self._lockstep = lockstep
        #: The pre-flight's result once it ran (in :meth:`wait_ready`).
        self.preflight: PreflightResult | None = None
        self.raw_bus = open_bus(bus_spec, bitrate=bitrate) if hooks.bus is None else hooks.bus
        opened = self.raw_bus
        try:
            if hooks.wrap_bus is not None:
                opened = hooks.wrap_bus(self.raw_bus)
            channel = log_channel(bus_spec) if Path(log_path).suffix == ".log" else None
            self.logger = CanLogger(log_path, channel=channel, write_through=not lockstep, tap=hooks.frame_tap)
            rx_clock = hooks.sim_clock if lockstep else rx_clock_for(bus_spec)
            self.drives = Cia402Pair(opened, cfg, logger=self.logger, rx_clock=rx_clock,
                                     log_clock=None if lockstep else (rx_clock or time.time),
                                     bus_echoes=interface == "udp_multicast")
        except BaseException:
            opened.shutdown()
            raise
        self.bus = opened
        self._closed = False
        self._first_cycle = True

    # ------------------------------------------------------------------ before the loop (wall time)
    def start(self, t0_s: float) -> None:
        """Nothing to start: the drives are on the bus."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Bring both drives up (polling on the monotonic clock); then the pre-flight, when asked for.

        Returns False when the drives are not up within ``timeout_s`` (the
        runner calls again until its own deadline; the bring-up goes on).

        Raises
        ------
        PreflightError
            The pre-flight refused arming (every failed check named).
        """
        deadline = self._clock() + timeout_s
        d = self.drives
        while True:
            now = self._clock()
            d.poll(now)
            d.service(now)
            if d.ready:
                break
            if now > deadline:
                return False
            self._sleep(0.002)
        if self._preflight_period_s is not None and self.preflight is None:
            result = run_preflight(d, self.cfg, period_s=self._preflight_period_s, clock=self._clock,
                                   sleep=self._sleep)
            self.preflight = result
            if self._notify is not None:
                for check in result.checks:
                    self._notify(check.line())
            if not result.ok:
                raise PreflightError(result)
        return True

    # ------------------------------------------------------------------ the cycle
    def sense(self, now_s: float) -> Feedback:
        """Drain, service the bring-up, SYNC, let the drives answer, drain again; the newest feedback."""
        d = self.drives
        d.poll(now_s)
        d.service(now_s)
        settle = self._after_sync
        if settle is not None:
            for _ in range(_SETTLE_ROUNDS):  # lockstep bring-up: each request answered at once
                if not any(a.sdo.busy for a in d.axes):
                    break
                settle(now_s)
                d.poll(now_s)
                d.service(now_s)
        d.sync(now_s)
        if settle is not None:
            self._settle_sync(now_s, settle)
        elif not self._lockstep:
            # Without a sync window a cycle uses the previous SYNC's TPDOs; before the first cycle those are
            # the pre-flight's (or none), too old to arm on: the first cycle waits for its own.
            window = FIRST_CYCLE_WAIT_S if self._first_cycle else self.cfg.cia402.sync_window_s
            if window is not None:
                self._wait_for_tpdos(now_s, window)
        self._first_cycle = False
        return d.snapshot()

    def _settle_sync(self, now_s: float, settle: Settle) -> None:
        """Lockstep: the emulated drives answer the SYNC just sent; one a drive did not answer is repeated."""
        d = self.drives
        seen = [a.view.enc_seq for a in d.axes]
        for repeat in range(1 + SYNC_REPEATS):
            if repeat:
                d.sync(now_s)
            settle(now_s)
            d.poll(now_s)
            if all(a.view.enc_seq != s for a, s in zip(d.axes, seen, strict=True)):
                return

    def _wait_for_tpdos(self, now_s: float, window_s: float) -> None:
        """Wall time: poll until both drives' encoder readings of the SYNC just sent arrived, at most
        ``window_s``; a SYNC not answered by half the window is sent again (:data:`SYNC_REPEATS`)."""
        d = self.drives
        seen = [a.view.enc_seq for a in d.axes]
        repeats = SYNC_REPEATS
        t0 = self._clock()
        while (waited := self._clock() - t0) < window_s:
            d.poll(now_s + waited)
            if all(a.view.enc_seq != s for a, s in zip(d.axes, seen, strict=True)):
                return
            if repeats and waited >= window_s / 2:
                repeats -= 1
                d.sync(now_s + waited)
            self._sleep(0.0002)

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided, then RPDO1 (controlword + target velocity) to each drive."""
        d = self.drives
        if action is DriveAction.REQUEST_ARM:
            d.arm(now_s)
        elif action is DriveAction.DISARM:
            d.disarm()
        elif action is DriveAction.ESTOP:
            d.estop()
        elif action is DriveAction.CLEAR_ERRORS:
            d.clear_errors()
        stop = action in (DriveAction.DISARM, DriveAction.ESTOP)
        d.command(None if stop else wheel_cmd, now_s)

    def encoder_arrivals(self) -> list[tuple[int, float]]:
        """None, ever: the drives sample on the loop's own SYNC, so there is no stream of theirs to lock the
        loop's phase to (``[loop] sample_sync``'s lock then leaves the grid free; docs/deploy.md)."""
        return []

    # ------------------------------------------------------------------ after the loop
    def report(self) -> dict[str, object]:
        """The ``can`` counters and the ``cia402`` section (and the pre-flight, when it ran)."""
        d = self.drives
        return port_report(d.counters(), d.traffic.counters(), self.logger, preflight=self.preflight,
                           extra_report=self._extra_report, cia402=d.cia402_section())

    def command_intervals_s(self) -> list[float] | None:
        """Not measured here: only the drives see when setpoints arrive."""
        return None

    def watchdog_trips(self) -> int | None:
        """Not measured here: a drive's RPDO deadline trips on the drive."""
        return None

    def close(self) -> None:
        """Flush the log and shut the bus (and any wrapper) down; idempotent."""
        if self._closed:
            return
        self._closed = True
        shut_port(self.logger, self.bus)


def open_port(config: RuntimeConfig, bus_spec: str, log_path: Path, *, lockstep: bool, bitrate: int | None,
              preflight_period_s: float | None, notify: Callable[[str], None] | None,
              hooks: PortHooks) -> Cia402Drives:
    """The CiA 402 family's port (``[drives] protocol = "cia402"``; see
    :func:`link.runtime.drive_port.open_drive_port`): ``[drives]``' shared keys and ``[cia402]``."""
    return Cia402Drives(bus_spec, Cia402Setup(config.drives, config.cia402), log_path, lockstep=lockstep,
                        bitrate=bitrate, preflight_period_s=preflight_period_s, notify=notify, hooks=hooks)
