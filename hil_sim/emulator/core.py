"""The emulator's time, physics and bus, for any drive family: two drives on one bus and the robot they move.

:class:`EmulatorCore` keeps the node's time in sub-step ticks, moves the two
wheels and the robot between events, reads the bus and sends on it; what
the drives say and do (their protocol) is a drive family's, which derives
from it (the ODrive family: :class:`hil_sim.emulator.odrive.node.EmulatorNode`)
and provides :meth:`EmulatorCore._handle` (one received frame) and
:meth:`EmulatorCore._protocol_events` (what is due at a tick: cyclic frames,
a drive back from a reboot), keeping :attr:`EmulatorCore._frames_due`.

Time
----
The node never reads a clock in lockstep. :meth:`EmulatorCore.advance`
``(t_s)`` first handles every frame waiting on the bus (``recv(timeout=0)``
until empty) at the node's current time (in lockstep: the instant the
controller sent them), then simulates up to ``t_s`` in sub-steps, sending
each cyclic frame at its due tick with ``Message.timestamp`` set to that
time. Every event (cyclic frame, entry delay, watchdog expiry, fault edge) is
resolved to the sub-step grid; between two events the wheels and the robot
move in closed form (:meth:`~hil_sim.emulator.wheel.Wheel.advance`,
:meth:`~hil_sim.emulator.robot.RobotBody.move`), so the cost of an interval
does not grow with its length in sub-steps. :meth:`EmulatorCore.run_realtime` does the same
on a wall clock, handling each frame when it arrives.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import can

from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig, in_window
from hil_sim.emulator.robot import RobotBody
from hil_sim.emulator.wheel_motion import Phase

__all__ = ["MAX_FRAMES_PER_DRAIN", "MAX_RX_ERRORS_IN_ROW", "Axis", "EmulatorCore", "FrameHook", "FrameStats",
           "wheel_indices"]

#: Called for every frame the node sent or handled: (time_s, message, sent).
FrameHook = Callable[[float, can.Message, bool], None]

#: Frames handled per drain at most (a flooding peer cannot starve the physics).
MAX_FRAMES_PER_DRAIN = 10_000

#: A drain ends after this many failing ``recv`` in a row (a failing bus, not error frames between frames).
MAX_RX_ERRORS_IN_ROW = 32

#: The robot is moved at the latest when the wheels' motion records reach this many (bounded memory
#: when nobody reads the pose; each record is one phase of one wheel).
_MOTION_RECORDS_KEPT = 256

_WHEELS = ("left", "right")


def wheel_indices(wheel: str) -> tuple[int, ...]:
    """Drive indices of a fault's ``left`` / ``right`` / ``both``."""
    return (0, 1) if wheel == "both" else (_WHEELS.index(wheel),)


@dataclass(slots=True)
class FrameStats:
    """What the node saw and did on the bus, whatever its drives' protocol.

    Attributes
    ----------
    frames_rx
        Frames received and handed to the drives' decoder (own echoes and
        drive->host frames excluded, see ``frames_ignored``).
    frames_tx
        Frames sent successfully.
    frames_rejected
        Malformed frames for a drive (wrong DLC, NaN, illegal value, RTR where
        data is expected); dropped, counted.
    frames_ignored
        Frames for no drive of this node, unknown commands, and drive->host
        frames on the drives' ids (on a bus that loops frames back, the
        node's own echoes).
    tx_errors, rx_errors
        ``send`` / ``recv`` raised a python-can error (bus-off...).
    """

    frames_rx: int = 0
    frames_tx: int = 0
    frames_rejected: int = 0
    frames_ignored: int = 0
    tx_errors: int = 0
    rx_errors: int = 0


class Axis(Protocol):
    """What the core needs of an emulated axis (a :class:`~hil_sim.emulator.wheel.Wheel` under a
    drive family's state machine)."""

    @property
    def vel_turns_per_s(self) -> float:
        """The shaft's velocity now."""

    @property
    def at_rest(self) -> bool:
        """Not driven and stopped."""

    @property
    def motion_records(self) -> list[tuple[float, float, Phase]]:
        """The motion recorded since it was last taken."""

    def next_event_tick(self) -> int | None:
        """The next tick at which :meth:`on_tick` has something to do, if any."""

    def on_tick(self, tick: int) -> None:
        """Do what is due at ``tick`` (a state transition, a watchdog expiry)."""

    def advance(self, n: int) -> None:
        """Move the shaft ``n`` sub-steps on, recording its motion."""

    def run(self, n: int) -> list[float]:
        """Move the shaft ``n`` sub-steps on; the mean velocity of each."""

    def take_motion(self) -> list[tuple[float, float, Phase]]:
        """The motion recorded since the last call."""

    def bus_current_a(self) -> float:
        """The drive's draw from the DC bus now."""


class Sensor(Protocol):
    """A sensor on the emulator's time grid (a GNSS receiver, a gyro): see :meth:`EmulatorCore.attach`."""

    def next_time_s(self) -> float:
        """When it next has something to do (the emulator's time; ``inf``: nothing)."""
        ...

    def on_time(self, t_s: float, pose: tuple[float, float, float]) -> None:
        """Do what is due by ``t_s``, the robot truly at ``pose`` then."""
        ...


AxisT = TypeVar("AxisT", bound=Axis)
StatsT = TypeVar("StatsT", bound=FrameStats)


class EmulatorCore(Generic[AxisT, StatsT]):
    """Two drives (left, right) on one bus and the robot they move; see the module docstring.

    Parameters
    ----------
    bus
        Any python-can bus (possibly a :class:`hil_sim.faults.FaultyBus`); the caller owns it.
    cfg
        The emulator configuration (sub-step, battery, integration).
    drives
        The (left, right) axes.
    robot
        The robot they move.
    to_wheel
        (left, right) wheel rad/s per motor turn/s (gear ratio and direction signs).
    faults
        The emulator faults (the battery's voltage sag is the core's).
    stats
        The counters (a family's :class:`FrameStats`).
    frame_hook
        Called as ``hook(t_s, msg, sent)`` for every frame sent (``sent`` True,
        at its due time) and every frame handled (``sent`` False, at the time
        it was handled); own echoes are not reported.
    timestamp_offset_s
        Added to the node's time in ``Message.timestamp`` of the frames sent.
    """

    def __init__(self, bus: can.BusABC, cfg: EmulatorConfig, drives: tuple[AxisT, AxisT], robot: RobotBody, *,
                 to_wheel: tuple[float, float], faults: FaultConfig, stats: StatsT,
                 frame_hook: FrameHook | None, timestamp_offset_s: float) -> None:
        self.bus = bus
        self.cfg = cfg
        self.faults = faults
        self.frame_hook = frame_hook
        self.timestamp_offset_s = timestamp_offset_s
        self.stats = stats
        self._h = cfg.substep_s
        self.drives = drives
        self.robot = robot
        self._to_wheel = to_wheel
        # Slip noise is drawn per sub-step: the robot then needs one speed pair per sub-step.
        self._exact = cfg.integration == "exact"
        self._stepped_robot = not self._exact or cfg.slip_noise > 0.0
        # Exact: the robot moves when its pose is read, on the thread that advances the node
        # (lockstep); in wall time it moves at every step instead, so a reader on another
        # thread only reads (see run_realtime).
        self._lazy_robot = not self._stepped_robot
        self._tick = 0
        self._done_tick = -1  # events of this tick already handled
        #: The earliest tick the drive family has a frame due (it keeps this up to date).
        self._frames_due = 2**62
        #: Emulator faults to apply, (tick, action) by tick (the drive family schedules them).
        self._fault_events: list[tuple[int, Callable[[], None]]] = []
        self._sensors: list[Sensor] = []

    # ------------------------------------------------------------------ the drive family's part

    def _handle(self, msg: can.Message) -> None:  # pragma: no cover - the drive family's
        """Handle one received frame at the current tick; never raises on bad input."""
        raise NotImplementedError

    def _protocol_events(self, tick: int) -> None:  # pragma: no cover - the drive family's
        """Do what the protocol has due at ``tick`` (cyclic frames...); keep :attr:`_frames_due`."""
        raise NotImplementedError

    # ------------------------------------------------------------------ public state

    @property
    def time_s(self) -> float:
        """The node's simulated time (a multiple of the sub-step)."""
        return self._tick * self._h

    @property
    def pose(self) -> tuple[float, float, float]:
        """True (x_m, y_m, theta_rad) of the robot now."""
        if self._lazy_robot:
            self._move_robot()
        return self.robot.pose

    @property
    def wheel_speeds_radps(self) -> tuple[float, float]:
        """Actual (left, right) wheel speeds, rad/s at the wheel (forward positive)."""
        left, right = self.drives
        return (left.vel_turns_per_s * self._to_wheel[0], right.vel_turns_per_s * self._to_wheel[1])

    @property
    def battery_voltage_v(self) -> float:
        """Bus voltage now: open-circuit voltage, minus the sag from the current, minus injected sag."""
        i = self.drives[0].bus_current_a() + self.drives[1].bus_current_a()
        v = self.cfg.battery_voltage_v - self.cfg.battery_resistance_ohm * i
        f = self.faults
        if in_window(self.time_s, f.voltage_sag_start_s, f.voltage_sag_duration_s):
            v -= f.voltage_sag_v
        return max(0.0, v)

    def _fault_active(self, start_s: float | None, duration_s: float | None, wheel: str, i: int) -> bool:
        return i in wheel_indices(wheel) and in_window(self.time_s, start_s, duration_s)

    def attach(self, sensor: Sensor) -> None:
        """Run ``sensor`` on this emulator's time grid: called at each of its times with the true pose.

        A sensor's time falls on the next sub-step tick at or after it, so
        it samples the robot as it is then (lockstep: bit for bit repeatable).
        """
        self._sensors.append(sensor)

    # ------------------------------------------------------------------ lockstep

    def advance(self, t_s: float) -> None:
        """Handle waiting frames at the current time, then simulate up to ``t_s``.

        Frames due in the interval are sent at their due ticks. A ``t_s`` at
        or before the current time only handles the waiting frames.
        """
        self._drain()
        self._run_to(self._tick_of(t_s))

    def _tick_of(self, t_s: float) -> int:
        # The small epsilon absorbs float error in k * period (0.3 / 0.001 = 299.99999...).
        return int(math.floor(t_s / self._h + 1e-6))

    # ------------------------------------------------------------------ wall time

    def run_realtime(self, stop_event: threading.Event, clock: Callable[[], float] = time.monotonic, *,
                     duration_s: float | None = None, max_wait_s: float = 0.002) -> None:
        """Run on a wall clock until ``stop_event`` is set or ``duration_s`` has passed.

        For a thread or a process. The node's time is ``clock() - start``
        plus its time at the call. From here on the robot is moved at every
        step (not when its pose is read), so :attr:`pose` may be read from
        another thread.
        Physics is caught up to the clock before each frame is handled, so a
        frame is handled at its arrival time (to the sub-step); between
        frames the loop blocks in ``recv`` until the next cyclic frame is due
        or ``max_wait_s`` passes.
        """
        if self._lazy_robot:  # others read the pose while this thread moves the robot
            self._move_robot()
            self._lazy_robot = False
        t0 = clock() - self.time_s
        end_tick = None if duration_s is None else self._tick + self._tick_of(duration_s)
        def now_tick() -> int:
            t = self._tick_of(clock() - t0)
            return t if end_tick is None else min(t, end_tick)

        while not stop_event.is_set():
            self._run_to(now_tick())
            if end_tick is not None and self._tick >= end_tick:
                return
            nxt = self._next_event_tick(self._tick + 10**9)
            wait = min(max_wait_s, max(0.0, nxt * self._h - (clock() - t0)))
            try:
                msg = self.bus.recv(timeout=wait)
            except can.CanError:
                self.stats.rx_errors += 1
                stop_event.wait(wait)
                continue
            if msg is not None:
                self._run_to(now_tick())
                self._handle(msg)
                self._drain()

    # ------------------------------------------------------------------ the loop

    def _run_to(self, target: int) -> None:
        while True:
            if self._done_tick < self._tick:
                self._events(self._tick)
                self._done_tick = self._tick
            if self._tick >= target:
                return
            nxt = self._next_event_tick(target)
            self._physics(nxt - self._tick)
            self._tick = nxt

    def _next_event_tick(self, limit: int) -> int:
        nxt = self._frames_due if self._frames_due < limit else limit
        for d in self.drives:
            t = d.next_event_tick()
            if t is not None and t < nxt:
                nxt = t
        if self._fault_events and self._fault_events[0][0] < nxt:
            nxt = self._fault_events[0][0]
        for sensor in self._sensors:
            due_s = sensor.next_time_s()
            if due_s < math.inf:
                nxt = min(nxt, math.ceil(due_s / self._h - 1e-6))
        return max(nxt, self._tick + 1)

    def _physics(self, n: int) -> None:
        """``n`` sub-steps of both wheels and the robot: the wheels evaluated at the new time, the
        robot moved when its pose is read (:attr:`pose`); stepped with ``integration =
        "substeps"`` or slip noise."""
        left, right = self.drives
        if self._stepped_robot:
            if left.at_rest and right.at_rest and not self._exact:
                return  # nothing moves; the robot's pose and the encoders stay put
            still = left.at_rest and right.at_rest
            means = left.run(n), right.run(n)
            if not still:
                self.robot.run(*means, self._h, scale=self._to_wheel)
            return
        left.advance(n)
        right.advance(n)
        if not self._lazy_robot or len(left.motion_records) + len(right.motion_records) > _MOTION_RECORDS_KEPT:
            self._move_robot()

    def _move_robot(self) -> None:
        """Move the robot along what both wheels did since it last moved (exact, any length)."""
        left, right = self.drives
        self.robot.move(left.take_motion(), right.take_motion(), scale=self._to_wheel,
                        tau_s=self.cfg.vel_lag_tau_s)

    def _events(self, tick: int) -> None:
        """What is due at ``tick``: the drives' own transitions, the emulator faults, then the protocol's."""
        for d in self.drives:
            d.on_tick(tick)
        while self._fault_events and self._fault_events[0][0] <= tick:
            _, action = self._fault_events.pop(0)
            action()
        if self._sensors:
            t_s = tick * self._h
            for sensor in self._sensors:
                if sensor.next_time_s() <= t_s + 1e-9:
                    sensor.on_time(t_s, self.pose)
        self._protocol_events(tick)

    # ------------------------------------------------------------------ the bus

    def _drain(self) -> None:
        """Handle what waits; a ``recv`` that raises (an error frame) is counted and skipped,
        and only :data:`MAX_RX_ERRORS_IN_ROW` of them in a row end the drain."""
        recv = self.bus.recv
        errors_in_row = 0
        for _ in range(MAX_FRAMES_PER_DRAIN):
            try:
                msg = recv(timeout=0.0)
            except can.CanError:
                self.stats.rx_errors += 1
                errors_in_row += 1
                if errors_in_row >= MAX_RX_ERRORS_IN_ROW:
                    return
                continue
            if msg is None:
                return
            errors_in_row = 0
            self._handle(msg)

    def _send(self, msg: can.Message) -> None:
        """Send ``msg`` stamped with the node's time; a python-can error is counted, never raised."""
        t = self._tick * self._h  # time_s, inline: every frame
        msg.timestamp = self.timestamp_offset_s + t
        msg.is_rx = False
        try:
            self.bus.send(msg)
        except can.CanError:
            self.stats.tx_errors += 1
            return
        self.stats.frames_tx += 1
        if self.frame_hook is not None:
            self.frame_hook(t, msg, True)

    def _hook_rx(self, msg: can.Message) -> None:
        """Report a handled frame to the frame hook."""
        if self.frame_hook is not None:
            self.frame_hook(self.time_s, msg, False)
