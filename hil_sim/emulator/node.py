"""The bus side of the emulator: two ODrive-like drives on one python-can bus.

:class:`EmulatorNode` owns the two :class:`~hil_sim.emulator.drive.DriveAxis`
(left, right), the :class:`~hil_sim.emulator.robot.RobotBody` they move, and
the shared battery. It decodes the frames addressed to its node ids with
:mod:`link.cansimple`, answers requests, and sends the cyclic frames.

Time
----
The node never reads a clock in lockstep. :meth:`EmulatorNode.advance`
``(t_s)`` first handles every frame waiting on the bus (``recv(timeout=0)``
until empty) at the node's current time (in lockstep: the instant the
controller sent them), then simulates up to ``t_s`` in sub-steps, sending
each cyclic frame at its due tick with ``Message.timestamp`` set to that
time. Every event (cyclic frame, entry delay, watchdog expiry, fault edge) is
resolved to the sub-step grid. :meth:`EmulatorNode.run_realtime` does the same
on a wall clock, handling each frame when it arrives.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from firmware_model.params import RobotConfig
from hil_sim.emulator.drive import PROFILE_06, DriveAxis
from hil_sim.emulator.params import EmulatorConfig, FaultConfig, in_window
from hil_sim.emulator.robot import RobotBody
from link.cansimple import Cmd, get_codec
from link.errors import DecodeError
from link.params import DrivesConfig

#: Called for every frame the node sent or handled: (time_s, message, sent).
FrameHook = Callable[[float, can.Message, bool], None]

#: CANSimple protocol version reported by Get_Version in the 0.6 profile.
PROTOCOL_VERSION_06 = 2

#: Frames handled per drain at most (a flooding peer cannot starve the physics).
MAX_FRAMES_PER_DRAIN = 10_000

_TWO_PI = 2.0 * math.pi
_WHEELS = ("left", "right")


@dataclass(slots=True)
class EmulatorStats:
    """What the emulator saw and did, measured on its side of the bus.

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
    requests_answered
        RTR (or empty data frame) requests answered.
    command_intervals_s
        (left, right): time between consecutive Set_Input_Vel frames of each
        drive, one sample per frame after the first.
    faults_injected
        Emulator faults applied: ``frozen_encoder_frames``,
        ``heartbeats_suppressed``, ``errors_raised``, ``silent_idles``,
        ``voltage_sag_frames`` (bus voltage frames sent during a sag).
    """

    frames_rx: int = 0
    frames_tx: int = 0
    frames_rejected: int = 0
    frames_ignored: int = 0
    tx_errors: int = 0
    rx_errors: int = 0
    requests_answered: int = 0
    command_intervals_s: tuple[list[float], list[float]] = field(default_factory=lambda: ([], []))
    faults_injected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("frozen_encoder_frames", "heartbeats_suppressed", "errors_raised", "silent_idles",
         "voltage_sag_frames"), 0))


def _ticks(period_s: float | None, h: float) -> int | None:
    return None if period_s is None else max(1, round(period_s / h))


def _wheel_indices(wheel: str) -> tuple[int, ...]:
    return (0, 1) if wheel == "both" else (_WHEELS.index(wheel),)


class EmulatorNode:
    """Two ODrive-like drives (left, right) and the robot they move, on one bus.

    Parameters
    ----------
    bus
        Any python-can bus (possibly a :class:`hil_sim.faults.FaultyBus`);
        the caller owns it.
    emulator_cfg
        Dynamics, cyclic periods, encoder, battery, true geometry.
    drives_cfg
        Profile, node ids, gear ratio, direction signs, watchdog timeout and
        the VEL_RAMP rate (the settings the real drives would be given).
    robot_cfg
        The nominal geometry; the true one is it times the emulator's scales.
    seed
        Seeds every random stream (encoder noise per drive, slip).
    fault_cfg
        Emulator faults (frozen encoder, heartbeat stop, error raised, silent
        IDLE, voltage sag); ``None`` = none. Its bus faults are not applied
        here (wrap the bus in a FaultyBus for those).
    initial_pose
        True (x_m, y_m, theta_rad) at time 0.
    frame_hook
        Called as ``hook(t_s, msg, sent)`` for every frame sent (``sent`` True,
        at its due time) and every frame handled (``sent`` False, at the time
        it was handled); own echoes are not reported.
    timestamp_offset_s
        Added to the node's time in ``Message.timestamp`` of the frames sent.
    """

    def __init__(self, bus: can.BusABC, emulator_cfg: EmulatorConfig, drives_cfg: DrivesConfig,
                 robot_cfg: RobotConfig, seed: int, *, fault_cfg: FaultConfig | None = None,
                 initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 frame_hook: FrameHook | None = None, timestamp_offset_s: float = 0.0) -> None:
        self.bus = bus
        self.cfg = emulator_cfg
        self.drives_cfg = drives_cfg
        self.faults = fault_cfg if fault_cfg is not None else FaultConfig()
        self.profile = drives_cfg.profile
        self.codec = get_codec(drives_cfg.profile)
        self.frame_hook = frame_hook
        self.timestamp_offset_s = timestamp_offset_s
        self.stats = EmulatorStats()
        h = emulator_cfg.substep_s
        self._h = h
        gear = drives_cfg.gear_ratio
        ramp = (None if drives_cfg.vel_ramp_rate_radps2 is None
                else drives_cfg.vel_ramp_rate_radps2 * gear / _TWO_PI)
        self.drives: tuple[DriveAxis, DriveAxis] = tuple(  # type: ignore[assignment]
            DriveAxis(emulator_cfg, self.profile, random.Random(f"{seed}:encoder:{w}"),
                      watchdog_timeout_s=drives_cfg.watchdog_timeout_s, vel_ramp_rate_turns_per_s2=ramp)
            for w in _WHEELS)
        self.robot = RobotBody(robot_cfg, emulator_cfg, random.Random(f"{seed}:slip"), initial_pose)
        self.node_ids = drives_cfg.node_ids
        self._index = {nid: i for i, nid in enumerate(self.node_ids)}
        # Motor turns/s -> wheel rad/s.
        self._to_wheel = (_TWO_PI * drives_cfg.direction_left / gear, _TWO_PI * drives_cfg.direction_right / gear)
        self._tick = 0
        self._done_tick = -1  # events of this tick already handled
        self._periods = (_ticks(emulator_cfg.heartbeat_period_s, h), _ticks(emulator_cfg.encoder_period_s, h),
                         _ticks(emulator_cfg.bus_voltage_period_s, h), _ticks(emulator_cfg.error_period_s, h))
        self._next_cyclic = [0 if p is not None else None for p in self._periods]
        if self._next_cyclic[1] is not None:  # the encoder stream's phase
            self._next_cyclic[1] = self._tick_of(emulator_cfg.encoder_phase_s)
        self._frozen: list[tuple[float, float] | None] = [None, None]
        self._last_cmd_tick: list[int | None] = [None, None]
        self._fault_events = self._schedule_faults(self.faults)

    # ------------------------------------------------------------------ public state

    @property
    def time_s(self) -> float:
        """The node's simulated time (a multiple of the sub-step)."""
        return self._tick * self._h

    @property
    def pose(self) -> tuple[float, float, float]:
        """True (x_m, y_m, theta_rad) of the robot."""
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

    def summary(self) -> dict[str, object]:
        """Plain-data counters for the run report."""
        s = self.stats
        return {
            "frames_rx": s.frames_rx, "frames_tx": s.frames_tx, "frames_rejected": s.frames_rejected,
            "frames_ignored": s.frames_ignored, "tx_errors": s.tx_errors, "rx_errors": s.rx_errors,
            "requests_answered": s.requests_answered,
            "watchdog_trips": [d.watchdog_trips for d in self.drives],
            "refused_state_requests": [d.refused_requests for d in self.drives],
            "rejected_inputs": [d.rejected_inputs for d in self.drives],
            "set_input_vel_frames": [len(c) + (t is not None) for c, t in
                                     zip(s.command_intervals_s, self._last_cmd_tick, strict=True)],
            "faults_injected": dict(s.faults_injected),
        }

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
        plus its time at the call.
        Physics is caught up to the clock before each frame is handled, so a
        frame is handled at its arrival time (to the sub-step); between
        frames the loop blocks in ``recv`` until the next cyclic frame is due
        or ``max_wait_s`` passes.
        """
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
        nxt = limit
        for t in self._next_cyclic:
            if t is not None and t < nxt:
                nxt = t
        for d in self.drives:
            t = d.next_event_tick()
            if t is not None and t < nxt:
                nxt = t
        if self._fault_events and self._fault_events[0][0] < nxt:
            nxt = self._fault_events[0][0]
        return max(nxt, self._tick + 1)

    def _physics(self, n: int) -> None:
        """``n`` sub-steps of both wheels and the robot."""
        left, right = self.drives
        if left.at_rest and right.at_rest:
            return  # nothing moves; the robot's pose and the encoders stay put
        self.robot.run(left.run(n), right.run(n), self._h, scale=self._to_wheel)

    def _events(self, tick: int) -> None:
        for d in self.drives:
            d.on_tick(tick)
        while self._fault_events and self._fault_events[0][0] <= tick:
            _, action = self._fault_events.pop(0)
            action()
        hb, enc, bus, err = self._next_cyclic
        if hb is not None and hb <= tick:
            self._next_cyclic[0] = self._next_due(hb, self._periods[0], tick)
            for i in (0, 1):
                self._send_heartbeat(i)
        if enc is not None and enc <= tick:
            self._next_cyclic[1] = self._next_due(enc, self._periods[1], tick)
            for i in (0, 1):
                self._send_encoder(i)
        if bus is not None and bus <= tick:
            self._next_cyclic[2] = self._next_due(bus, self._periods[2], tick)
            for i in (0, 1):
                self._send_bus_voltage(i)
        if err is not None and err <= tick:
            self._next_cyclic[3] = self._next_due(err, self._periods[3], tick)
            for i in (0, 1):
                self._send_error(i)

    @staticmethod
    def _next_due(due: int, period: int | None, tick: int) -> int:
        assert period is not None
        while due <= tick:
            due += period
        return due

    # ------------------------------------------------------------------ emulator faults

    def _schedule_faults(self, f: FaultConfig) -> list[tuple[int, Callable[[], None]]]:
        events: list[tuple[int, Callable[[], None]]] = []
        if f.error_raise_start_s is not None:
            idx = _wheel_indices(f.error_raise_wheel)

            def raise_error() -> None:
                for i in idx:
                    self.drives[i].raise_fault(f.error_raise_bits, persistent=True)
                    self.stats.faults_injected["errors_raised"] += 1

            def end_error() -> None:
                for i in idx:
                    self.drives[i].end_persistent_fault()

            events.append((self._tick_of(f.error_raise_start_s), raise_error))
            if f.error_raise_duration_s is not None:
                events.append((self._tick_of(f.error_raise_start_s + f.error_raise_duration_s), end_error))
        if f.silent_idle_at_s is not None:
            idx_idle = _wheel_indices(f.silent_idle_wheel)

            def silent_idle() -> None:
                for i in idx_idle:
                    self.drives[i].silent_idle()
                    self.stats.faults_injected["silent_idles"] += 1

            events.append((self._tick_of(f.silent_idle_at_s), silent_idle))
        events.sort(key=lambda e: e[0])  # stable: equal ticks keep the order above
        return events

    def _fault_active(self, start_s: float | None, duration_s: float | None, wheel: str, i: int) -> bool:
        return i in _wheel_indices(wheel) and in_window(self.time_s, start_s, duration_s)

    # ------------------------------------------------------------------ sending

    def _send(self, msg: can.Message) -> None:
        t = self.time_s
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

    def _send_heartbeat(self, i: int) -> None:
        f = self.faults
        if self._fault_active(f.heartbeat_stop_start_s, f.heartbeat_stop_duration_s, f.heartbeat_stop_wheel, i):
            self.stats.faults_injected["heartbeats_suppressed"] += 1
            return
        d = self.drives[i]
        nid = self.node_ids[i]
        if self.profile == PROFILE_06:
            msg = self.codec.heartbeat(nid, d.axis_error, d.state, procedure_result=d.procedure_result,
                                       trajectory_done=True)
        else:
            msg = self.codec.heartbeat(nid, d.axis_error, d.state, trajectory_done=True,
                                       motor_error_flag=bool(d.motor_error),
                                       encoder_error_flag=bool(d.encoder_error),
                                       controller_error_flag=bool(d.controller_error))
        self._send(msg)

    def _send_encoder(self, i: int) -> None:
        f = self.faults
        if self._fault_active(f.frozen_encoder_start_s, f.frozen_encoder_duration_s, f.frozen_encoder_wheel, i):
            if self._frozen[i] is None:
                self._frozen[i] = self.drives[i].encoder_estimates()
            pos, vel = self._frozen[i]  # type: ignore[misc]
            self.stats.faults_injected["frozen_encoder_frames"] += 1
        else:
            self._frozen[i] = None
            pos, vel = self.drives[i].encoder_estimates()
        self._send(self.codec.encoder_estimates(self.node_ids[i], pos, vel))

    def _send_bus_voltage(self, i: int) -> None:
        f = self.faults
        if in_window(self.time_s, f.voltage_sag_start_s, f.voltage_sag_duration_s):
            self.stats.faults_injected["voltage_sag_frames"] += 1
        if self.profile == PROFILE_06:
            current = self.drives[i].bus_current_a()
        else:  # one v3.x board carries both axes: its bus current is theirs together
            current = self.drives[0].bus_current_a() + self.drives[1].bus_current_a()
        self._send(self.codec.bus_voltage_current(self.node_ids[i], self.battery_voltage_v, current))

    def _send_error(self, i: int) -> None:
        d = self.drives[i]
        if self.profile == PROFILE_06:
            msg = self.codec.encode(self.node_ids[i], Cmd.GET_ERROR,
                                    {"active_errors": d.axis_error, "disarm_reason": d.disarm_reason})
        else:
            msg = self.codec.encode(self.node_ids[i], Cmd.GET_MOTOR_ERROR, {"motor_error": d.motor_error})
        self._send(msg)

    def _send_version(self, i: int) -> None:
        hw = self.cfg.hw_version
        fw = self.cfg.fw_version
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_VERSION, {
            "protocol_version": PROTOCOL_VERSION_06, "hw_version_major": hw[0], "hw_version_minor": hw[1],
            "hw_version_variant": hw[2], "fw_version_major": fw[0], "fw_version_minor": fw[1],
            "fw_version_revision": fw[2], "fw_version_unreleased": 0}))

    # ------------------------------------------------------------------ receiving

    def _drain(self) -> None:
        recv = self.bus.recv
        for _ in range(MAX_FRAMES_PER_DRAIN):
            try:
                msg = recv(timeout=0.0)
            except can.CanError:
                self.stats.rx_errors += 1
                return
            if msg is None:
                return
            self._handle(msg)

    def _handle(self, msg: can.Message) -> None:
        """Handle one received frame at the current tick; never raises on bad input."""
        stats = self.stats
        if msg.is_extended_id or msg.is_error_frame:
            stats.frames_ignored += 1
            return
        i = self._index.get(msg.arbitration_id >> 5)
        if i is None:
            stats.frames_ignored += 1
            return
        drive = self.drives[i]
        tick = self._tick
        try:
            dec = self.codec.decode(msg)
        except DecodeError:
            dec = None
            stats.frames_rx += 1
            stats.frames_rejected += 1
            drive.frame_received(tick, is_setpoint=False)
            self._hook_rx(msg)
            return
        if dec is None:  # a command this profile does not know: still a frame to the node
            stats.frames_rx += 1
            stats.frames_ignored += 1
            drive.frame_received(tick, is_setpoint=False)
            self._hook_rx(msg)
            return
        cmd = dec.cmd
        if not dec.is_request and not self.codec.is_host_to_drive(cmd):
            stats.frames_ignored += 1  # a drive->host frame: our own echo, or a node with our id
            return
        stats.frames_rx += 1
        self._hook_rx(msg)
        v = dec.values
        if cmd is Cmd.SET_INPUT_VEL:
            if drive.set_input_vel(v["input_vel"], v["input_torque_ff"]):
                drive.frame_received(tick, is_setpoint=True)
                last = self._last_cmd_tick[i]
                if last is not None:
                    stats.command_intervals_s[i].append((tick - last) * self._h)
                self._last_cmd_tick[i] = tick
            else:
                drive.frame_received(tick, is_setpoint=False)
            return
        drive.frame_received(tick, is_setpoint=False)
        if dec.is_request:
            self._answer(i, cmd)
        elif cmd is Cmd.SET_AXIS_STATE:
            drive.request_state(int(v["axis_requested_state"]), tick)
        elif cmd is Cmd.SET_CONTROLLER_MODE:
            drive.set_controller_mode(int(v["control_mode"]), int(v["input_mode"]))
        elif cmd is Cmd.SET_LIMITS:
            drive.set_limits(float(v["velocity_limit"]), float(v["current_limit"]))
        elif cmd is Cmd.ESTOP:
            drive.estop()
        elif cmd is Cmd.CLEAR_ERRORS:
            if self.profile == PROFILE_06:
                drive.clear_errors()
            else:  # 0.5.6 clears the whole board, both axes
                for d in self.drives:
                    d.clear_errors()
        else:
            stats.frames_ignored += 1

    def _answer(self, i: int, cmd: Cmd) -> None:
        if cmd is Cmd.GET_ENCODER_ESTIMATES:
            self._send_encoder(i)
        elif cmd is Cmd.GET_BUS_VOLTAGE_CURRENT:
            self._send_bus_voltage(i)
        elif cmd in (Cmd.GET_ERROR, Cmd.GET_MOTOR_ERROR):
            self._send_error(i)
        elif cmd is Cmd.GET_VERSION:
            self._send_version(i)
        else:
            self.stats.frames_ignored += 1
            return
        self.stats.requests_answered += 1

    def _hook_rx(self, msg: can.Message) -> None:
        if self.frame_hook is not None:
            self.frame_hook(self.time_s, msg, False)

