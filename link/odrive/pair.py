"""The wheel drives as the firmware loop sees them: two ODrive axes on one bus.

:class:`DrivePair` owns the bus traffic of the left and right drive
(:class:`~link.odrive.client.DriveClient`, one per wheel): it drains received
frames without blocking (:class:`~link.odrive.receiver.FrameReceiver`),
dispatches them by node id, sends the arming sequence, one
Set_Input_Vel per wheel per cycle while armed, Estop and disarm, and keeps a
:class:`firmware_model.feedback.DriveFeedback` per wheel. It never reads a
clock of its own: every call takes ``now_s`` from the caller (simulated or
monotonic time), which stamps log records and, by default, received
feedback. In wall time the caller may also pass the clock python-can stamps
received frames with (``rx_clock=time.time``): each frame's feedback is then
stamped with its honest receive time on the loop's time base (see
:meth:`DrivePair.poll`), so the age of the encoder sample the loop uses is
measured, not assumed zero.

Typical cycle (PX4 order: inputs first, outputs last)::

    pair.poll(now_s)                       # newest feedback, never blocks
    left_fb, right_fb = pair.snapshot()
    faults = pair.faults(now_s)
    ...                                    # control law -> wheel speeds
    pair.command((w_left_radps, w_right_radps), now_s)

Unit conversion at this boundary only (wheel radius is not needed):
motor turns/s = direction * wheel rad/s * gear_ratio / (2 pi), and back.

Notes
-----
* Arming (:meth:`DrivePair.arm`) first drains the frames already received, so
  that no heartbeat from before the request can confirm it (see
  :mod:`link.odrive.client`); until confirmed, :meth:`DrivePair.command`
  sends zero setpoints.
* Buses that loop a node's own frames back (``udp``) are handled: received
  copies of frames this pair sent are recognised (:class:`link.receive.EchoMemory`),
  counted as ``frames_echo`` and neither logged nor dispatched.
* :meth:`DrivePair.send_due_requests` (once per cycle) asks a drive with an
  RTR request for a Get_ message it has not sent for a configured period
  (:mod:`link.odrive.requests`); a drive that streams it is never asked.
* Every frame both ways is counted in :attr:`DrivePair.traffic` (frames,
  data bytes, worst-case bits on the wire: :mod:`link.busload`), and every
  encoder frame's receive time is kept until
  :meth:`DrivePair.drain_encoder_arrivals` (the loop's phase lock).
* Nothing here raises into the loop: bad frames are counted
  (``frames_rejected``, ``frames_unknown``, ``error_frames``), a ``recv``
  that raises is counted and skipped (``rx_errors``), frames too old to use
  are logged and counted (``frames_stale``), bus send errors are counted
  (``send_errors``), non-finite setpoints are replaced by zero and counted
  (``setpoints_invalid``).
* A motion command to one of our node ids that this pair did not send (not
  its own echo) is another master's, and heartbeats of one node id at too
  high a rate are two drives on that id: each client counts and stamps them
  (:mod:`link.odrive.client`).
* For tools and the pre-flight (never the loop): :meth:`DrivePair.send_frame`,
  :meth:`DrivePair.client`, :meth:`DrivePair.take_sdo_replies` (an
  :class:`link.odrive.sdo.SdoBus`), and each client's measured stream periods.
"""

from __future__ import annotations

from collections.abc import Callable

import can

from firmware_model.feedback import DriveFeedback
from firmware_model.robot_config import RobotConfig
from link.busload import BusTraffic
from link.canlog import CanLogger
from link.drives_config import DrivesConfig
from link.odrive.client import DriveClient, DriveFault, wheel_to_motor_turns_per_s
from link.odrive.codec import EncodeError, get_codec
from link.odrive.protocol import AxisState, Cmd, Decoded, InputMode
from link.odrive.receiver import FrameReceiver, Route
from link.odrive.requests import periodic_requests
from link.receive import EchoMemory, ReceiveTimes


class DrivePair:
    """Left and right drive on one bus; the only object the loop talks to.

    Parameters
    ----------
    bus
        Any python-can bus (see :func:`link.bus.open_bus`); the caller owns it
        and shuts it down.
    drives
        Node ids, profile, gear ratio, direction signs, input mode, limits.
    robot
        Wheel limits: ``max_wheel_speed_radps`` becomes the drives' velocity
        limit (Set_Limits at arming; not sent when ``None``).
    logger
        Optional frame log; every frame sent and received (except own echoes)
        is written with its own time: see ``log_clock``.
    max_frames_per_poll
        Bound on frames drained by one :meth:`poll`; the rest wait for the next.
    rx_clock
        The clock ``msg.timestamp`` of received frames is on, read once per
        :meth:`poll`: ``time.time`` for python-can's virtual (stamped at
        send), udp_multicast (kernel receive time) and socketcan (kernel
        receive time) buses. ``None`` (lockstep simulated time, or an
        interface whose timestamps are on another base): every frame is
        stamped with the poll's ``now_s``, as if it had just arrived.
    max_rx_age_s
        Largest age a frame's timestamp may imply (with ``rx_clock``). A
        larger one, a timestamp more than a millisecond in the future, or one
        not finite is taken for a clock step or a foreign time base, not a
        frame that old: the frame is stamped ``now_s`` (as without
        ``rx_clock``) and counted in ``rx_time_suspect``.
    bus_echoes
        The bus loops our own frames back to us (python-can's udp_multicast
        does): such a frame, identical to one just sent, is counted in
        ``frames_echo`` and dropped. Off for buses that do not echo (virtual,
        socketcan without receive_own_messages), where an identical frame is
        another node's and is received like any other.
    log_clock
        The clock of the log's records. ``None`` (lockstep simulated time):
        the loop's time base, a frame sent at the ``now_s`` of the cycle that
        sent it and a frame received at its receive time on that base (as
        :meth:`poll` stamps its feedback; ``now_s`` without ``rx_clock``):
        deterministic. A clock (``time.time`` in wall time and on a robot:
        the epoch, as ``candump -L`` writes): a frame sent at the clock's
        time when it was sent, a frame received at the bus's own timestamp
        when ``rx_clock`` is this clock and the timestamp is plausible (see
        ``max_rx_age_s``), at the clock's time when it was taken otherwise.
    route
        Which client a node id means (:data:`~link.odrive.receiver.Route`);
        ``None``: the two drives of ``drives`` only. The bus monitor of the
        drives tool follows every node heard.
    """

    def __init__(self, bus: can.BusABC, drives: DrivesConfig, robot: RobotConfig, *,
                 logger: CanLogger | None = None, max_frames_per_poll: int = 256,
                 rx_clock: Callable[[], float] | None = None, max_rx_age_s: float = 1.0,
                 bus_echoes: bool = False, log_clock: Callable[[], float] | None = None,
                 route: Route | None = None) -> None:
        if max_frames_per_poll < 1:
            raise ValueError("max_frames_per_poll must be >= 1")
        #: Receive and log times of frames, and the frames whose times cannot be used.
        self.rx_times = ReceiveTimes(rx_clock, log_clock, max_rx_age_s)
        self._echoes = EchoMemory(bus_echoes)
        self.bus = bus
        self.config = drives
        self.codec = get_codec(drives.profile)
        self.logger = logger
        self.max_frames_per_poll = max_frames_per_poll
        self.left = self._wheel(drives.node_id_left, drives.direction_left)
        self.right = self._wheel(drives.node_id_right, drives.direction_right)
        self._by_node = {self.left.node_id: self.left, self.right.node_id: self.right}
        self._input_mode = (InputMode.VEL_RAMP if drives.input_mode == "vel_ramp"
                            else InputMode.PASSTHROUGH)
        self._vel_limit_turns_per_s = (
            None if robot.max_wheel_speed_radps is None
            else abs(wheel_to_motor_turns_per_s(robot.max_wheel_speed_radps,
                                                drives.gear_ratio, 1)))
        #: Frames, bytes and worst-case wire bits per direction (the run's bus load).
        self.traffic = BusTraffic()
        self._requests = periodic_requests(drives, len(self.clients))
        self._rx = FrameReceiver(bus, self.codec, _own_nodes(self._by_node) if route is None else route,
                                 times=self.rx_times, echoes=self._echoes, traffic=self.traffic, logger=logger,
                                 fast=self._by_node if route is None else None)
        self.frames_tx = 0
        self.send_errors = 0
        self.setpoints_invalid = 0

    def _wheel(self, node_id: int, direction: int) -> DriveClient:
        d = self.config
        return DriveClient(self.codec, node_id, gear_ratio=d.gear_ratio, direction=direction,
                           arm_timeout_s=d.arm_timeout_s, heartbeat_period_s=d.heartbeat_period_s)

    @property
    def clients(self) -> tuple[DriveClient, DriveClient]:
        """(left, right)."""
        return (self.left, self.right)

    @property
    def rx_time_suspect(self) -> int:
        """Frames stamped ``now_s`` because their timestamp was implausible (see ``max_rx_age_s``)."""
        return self.rx_times.suspect

    @property
    def frames_stale(self) -> int:
        """Frames older than ``max_rx_age_s`` when taken: logged, not used as feedback."""
        return self.rx_times.stale

    # ------------------------------------------------------------------- rx
    def poll(self, now_s: float) -> int:
        """Drain up to ``max_frames_per_poll`` received frames without blocking.

        Returns the number of frames taken from the bus. Never raises for bad
        frames or receive errors (:class:`~link.odrive.receiver.FrameReceiver`):
        a ``recv`` that raises (python-can's udp_multicast does on an error
        frame or a datagram it cannot unpack) is counted in ``rx_errors``,
        uses one frame of the budget, and the drain goes on, so a flood of
        them cannot keep the feedback behind it from being read; only
        :data:`~link.receive.MAX_CONSECUTIVE_RX_ERRORS` errors in a
        row (a failing bus) end the drain early.

        Each frame's feedback is stamped with its receive time on the loop's
        time base (:meth:`link.receive.ReceiveTimes.feedback_time`): ``now_s``
        without ``rx_clock``; with it, ``now_s - (rx_clock() - msg.timestamp)``,
        never later than ``now_s``. A frame older than ``max_rx_age_s`` is
        logged but not used (``frames_stale``): its data is old, and
        re-stamping it as fresh would hide that. Log records keep ``now_s``
        (the cycle that took the frame).
        """
        return self._rx.drain(now_s, self.max_frames_per_poll)

    @property
    def frames_rx(self) -> int:
        """Frames received from the bus (not our own echoes)."""
        return self._rx.frames_rx

    @property
    def frames_rejected(self) -> int:
        """Frames of a known id the codec refused (malformed): logged, skipped."""
        return self._rx.frames_rejected

    @property
    def frames_unknown(self) -> int:
        """Frames of an id that is not the profile's: logged, skipped."""
        return self._rx.frames_unknown

    @property
    def frames_echo(self) -> int:
        """Copies of our own frames the bus looped back: neither logged nor dispatched."""
        return self._rx.frames_echo

    @property
    def rx_errors(self) -> int:
        """``recv`` raised (an error frame or datagram the interface could not unpack): skipped."""
        return self._rx.rx_errors

    @property
    def error_frames(self) -> int:
        """Error frames received as such (``is_error_frame``): logged, skipped."""
        return self._rx.error_frames

    # ------------------------------------------------------------------- tx
    def _send(self, msg: can.Message, now_s: float) -> bool:
        try:
            self.bus.send(msg, timeout=0.0)
        except (can.CanError, OSError):
            self.send_errors += 1
            return False
        self.frames_tx += 1
        self.traffic.sent(msg, now_s)
        self._echoes.sent(msg)
        if self.logger is not None:
            self.logger.write(msg, self.rx_times.sent_log_time(now_s), is_rx=False)
        return True

    def arm(self, now_s: float) -> None:
        """Send the arming sequence to both drives (non-blocking).

        Frames already received are drained first so that no heartbeat from
        before the request can confirm it; watch
        :attr:`closed_loop_confirmed` and :meth:`faults` afterwards.
        """
        self.poll(now_s)
        for client in self.clients:
            for frame in client.arming_frames(input_mode=self._input_mode,
                                              vel_limit_turns_per_s=self._vel_limit_turns_per_s,
                                              current_limit_a=self.config.current_limit_a):
                self._send(frame, now_s)
            client.mark_arm_requested(now_s)

    def command(self, wheel_speed_radps: tuple[float, float], now_s: float) -> bool:
        """One Set_Input_Vel per wheel, (left, right) in rad/s at the wheel.

        Does nothing (returns False) unless armed; sends zeros until arming is
        confirmed. A non-finite speed is replaced by 0 and counted.
        """
        if not (self.left.armed and self.right.armed):
            return False
        ok = True
        for client, speed in zip(self.clients, wheel_speed_radps, strict=True):
            try:
                frame = client.setpoint_frame(speed)
            except EncodeError:
                self.setpoints_invalid += 1
                frame = client.setpoint_frame(0.0)
            ok = self._send(frame, now_s) and ok
        return ok

    def disarm(self, now_s: float) -> None:
        """Set_Axis_State(IDLE) to both drives; setpoints stop."""
        for client in self.clients:
            self._send(self.codec.set_axis_state(client.node_id, AxisState.IDLE), now_s)
            client.mark_disarmed()

    def estop(self, now_s: float) -> None:
        """Estop to both drives (they latch ESTOP_REQUESTED and go IDLE); setpoints stop."""
        for client in self.clients:
            self._send(self.codec.estop(client.node_id), now_s)
            client.mark_disarmed()

    def clear_errors(self, now_s: float) -> None:
        """Clear_Errors to both drives (identify off); arming state is unchanged.

        The drives stay IDLE afterwards; :meth:`arm` clears errors itself.
        """
        for client in self.clients:
            self._send(self.codec.clear_errors(client.node_id), now_s)

    def request(self, cmd: Cmd, now_s: float) -> None:
        """RTR request of a Get_ message from both drives (the reply arrives in a later poll).

        Raises
        ------
        EncodeError
            ``cmd`` is not requestable in this profile (a programming error).
        """
        for client in self.clients:
            self._send(self.codec.request(client.node_id, cmd), now_s)

    # --------------------------------------------------- encoder arrivals
    def drain_encoder_arrivals(self) -> list[tuple[int, float]]:
        """(wheel, receive time) of every encoder frame received since the last drain; 0 left, 1 right.

        Every frame, not only the newest: a frame that came late and was
        superseded in the same poll still tells when it arrived (the loop's
        phase lock). At most 64 per wheel.
        """
        out: list[tuple[int, float]] = []
        for wheel, client in enumerate(self.clients):
            out.extend((wheel, t) for t in client.encoder_arrivals)
            client.encoder_arrivals.clear()
        return out

    # ------------------------------------------------ periodic requests (RTR)
    def send_due_requests(self, now_s: float) -> int:
        """RTR requests of the Get_ messages a drive has not sent for a period; the number sent.

        Call once per cycle. Each periodic request (``[drives]``: today
        Get_Bus_Voltage_Current every ``bus_voltage_request_period_s``) is
        sent to a drive when no frame of that message arrived from it for a
        period and none was requested within one: a drive that streams the
        message is never asked, a silent one is asked once per period. Sent
        frames count like any other (``frames_tx``, the log, the bus load).
        """
        sent = 0
        for req in self._requests:
            client = self.clients[req.wheel]
            if req.due(client.latest(req.cmd), now_s) and \
                    self._send(self.codec.request(client.node_id, req.cmd), now_s):
                sent += 1
        return sent

    # ------------------------------------------------------------- snapshot
    def snapshot(self) -> tuple[DriveFeedback, DriveFeedback]:
        """(left, right) newest feedback."""
        return (self.left.feedback(), self.right.feedback())

    def faults(self, now_s: float) -> tuple[DriveFault, DriveFault]:
        """(left, right) faults at ``now_s``."""
        return (self.left.fault(now_s), self.right.fault(now_s))

    @property
    def armed(self) -> bool:
        """Both drives were sent the arming sequence and not disarmed since."""
        return self.left.armed and self.right.armed

    @property
    def closed_loop_confirmed(self) -> bool:
        """Both drives confirmed CLOSED_LOOP_CONTROL after the newest arming."""
        return self.left.closed_loop_confirmed and self.right.closed_loop_confirmed

    def counters(self) -> dict[str, int]:
        """The run report's ``can`` section."""
        return {
            "frames_tx": self.frames_tx,
            "frames_rx": self.frames_rx,
            "frames_rejected": self.frames_rejected,
            "frames_unknown": self.frames_unknown,
            "frames_echo": self.frames_echo,
            "send_errors": self.send_errors,
            "setpoints_invalid": self.setpoints_invalid,
            "rx_errors": self.rx_errors,
            "error_frames": self.error_frames,
            "frames_stale": self.frames_stale,
            "foreign_commands": self.left.foreign_commands + self.right.foreign_commands,
            "duplicate_heartbeats": self.left.duplicate_heartbeats + self.right.duplicate_heartbeats,
        }

    # ------------------------------------------------- tools and pre-flight (not the loop)
    def client(self, node_id: int) -> DriveClient | None:
        """The client of ``node_id``, if its node is followed (one of this pair's, or as ``route`` says)."""
        return self._rx.route(node_id, False)

    def send_frame(self, msg: can.Message, now_s: float) -> bool:
        """Send any frame (a request, an RxSdo), logged and echo-tracked like the pair's own."""
        return self._send(msg, now_s)

    def take_addresses(self) -> list[Decoded]:
        """Address data frames heard since the last call, oldest first (0.6 discovery; for tools)."""
        out = list(self._rx.addresses)
        self._rx.addresses.clear()
        return out

    def take_sdo_replies(self, node_id: int) -> list[Decoded]:
        """TxSdo frames from ``node_id`` since the last call (see :class:`link.odrive.sdo.SdoClient`)."""
        c = self.client(node_id)
        return [] if c is None else c.take_sdo_replies()


def _own_nodes(by_node: dict[int, DriveClient]) -> Route:
    """The route of a pair: its own drives only, nothing ever created (no reference to the pair,
    so that a pair nobody holds is freed at once, and its bus with it)."""
    def route(node_id: int, create: bool) -> DriveClient | None:
        del create
        return by_node.get(node_id)
    return route
