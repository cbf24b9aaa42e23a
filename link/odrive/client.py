"""One wheel's ODrive axis as the host sees it: the frames it is sent, the feedback it gives.

:class:`DriveClient` does no I/O: :class:`~link.odrive.pair.DrivePair` sends
the frames it builds and hands it every decoded frame of its node. It keeps
the newest heartbeat, encoder estimates and bus voltage as a
:class:`firmware_model.feedback.DriveFeedback` and says, per
:class:`DriveFault`, why the drive cannot be trusted right now.

Unit conversion at this boundary only (wheel radius is not needed):
motor turns/s = direction * wheel rad/s * gear_ratio / (2 pi), and back.

Notes
-----
* Arming confirmation (ros_odrive#26): the heartbeat has no sequence number,
  so only a heartbeat processed after the arming request *and* stamped with
  a ``now_s`` later than the request confirms CLOSED_LOOP_CONTROL
  (:meth:`DrivePair.arm <link.odrive.pair.DrivePair.arm>` drains the frames
  already received before it sends the request).
* Until confirmed, :meth:`DriveClient.setpoint_frame` is a zero setpoint (the
  drive watchdog is fed, nothing moves).
* A drive armed and confirmed whose heartbeat no longer shows
  CLOSED_LOOP_CONTROL is reported as :attr:`DriveFault.NOT_CLOSED_LOOP` even
  with a zero error word (ODrive#700).
* A motion command to this node that the host did not send is another
  master's: counted (``foreign_commands``) and stamped in
  ``DriveFeedback.foreign_command_time_s``. Heartbeats of this node id at
  more than :data:`DUPLICATE_RATE_FACTOR` times the rate of
  ``heartbeat_period_s`` are two drives on that id: counted
  (``duplicate_heartbeats``) and stamped in
  ``DriveFeedback.duplicate_node_time_s``. The supervisor turns both into
  failsafe triggers.
"""

from __future__ import annotations

import math
from collections import deque
from enum import IntFlag
from types import MappingProxyType

import can

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, DriveFeedback
from link.odrive.codec import Codec
from link.odrive.protocol import AxisState, Cmd, ControlMode, Decoded, InputMode

TWO_PI = 2.0 * math.pi
#: Receive times kept per drive and stream, for the stream periods the pre-flight measures.
STREAM_MEMORY = 64
#: Duplicate node ids: heartbeats of one node counted over this many heartbeat periods; more
#: than DUPLICATE_RATE_FACTOR times the expected number mean a second drive with that id.
DUPLICATE_WINDOW_PERIODS = 10
DUPLICATE_RATE_FACTOR = 1.5
#: Two bit-identical heartbeats closer than this are one frame the bus delivered twice,
#: not two drives (a bus that duplicates frames is tolerated).
SAME_FRAME_S = 1e-3
_ARRIVALS_KEPT = 64  # encoder receive times kept per wheel between two drains
#: Encoder samples kept per wheel for the odometry (DriveFeedback.encoder_samples):
#: 0.64 s at the default 10 ms stream, more than a period at any T the loop allows.
_ENCODER_SAMPLES_KEPT = 64


class DriveFault(IntFlag):
    """Why a drive cannot be trusted right now (0 = no fault)."""

    NONE = 0
    AXIS_ERROR = 1        # the newest heartbeat's error word is not zero
    NOT_CLOSED_LOOP = 2   # armed and confirmed, but the heartbeat left CLOSED_LOOP_CONTROL
    ARM_TIMEOUT = 4       # armed, no confirming heartbeat within arm_timeout_s


def wheel_to_motor_turns_per_s(wheel_speed_radps: float, gear_ratio: float,
                               direction: int) -> float:
    """Wheel rad/s -> motor turns/s (also rad -> turns for angles)."""
    return direction * wheel_speed_radps * gear_ratio / TWO_PI


def motor_to_wheel_radps(motor_turns_per_s: float, gear_ratio: float, direction: int) -> float:
    """Motor turns/s -> wheel rad/s (also turns -> rad for angles); inverse of the above."""
    return direction * motor_turns_per_s * TWO_PI / gear_ratio


class DriveClient:
    """One wheel's drive (one CANSimple node): its frames and its feedback.

    Does no I/O; :class:`~link.odrive.pair.DrivePair` sends what it builds and feeds it
    what arrives.

    Parameters
    ----------
    codec
        Codec of the drive's protocol profile.
    node_id
        CAN node id of the axis.
    gear_ratio
        Motor turns per wheel turn.
    direction
        +1 or -1 (wheel forward -> motor sign).
    arm_timeout_s
        Time allowed for the confirming heartbeat.
    heartbeat_period_s
        The drive's heartbeat period: heartbeats at more than
        :data:`DUPLICATE_RATE_FACTOR` times its rate are evidence of a second
        drive with this node id (``None``: not checked).
    """

    def __init__(self, codec: Codec, node_id: int, *, gear_ratio: float, direction: int,
                 arm_timeout_s: float, heartbeat_period_s: float | None = None) -> None:
        self.codec = codec
        self.node_id = node_id
        self.gear_ratio = gear_ratio
        self.direction = direction
        self.arm_timeout_s = arm_timeout_s
        self.armed = False
        self._confirmed = False
        self._arm_time_s: float | None = None
        self._hb_time_s: float | None = None
        self._axis_state = int(AxisState.UNDEFINED)
        self._axis_error = 0
        self._enc_time_s: float | None = None
        self._angle_rad = 0.0
        self._speed_radps = 0.0
        self._bus_time_s: float | None = None
        self._bus_v: float | None = None
        self._bus_a: float | None = None
        self._latest: dict[Cmd, Decoded] = {}
        # -- second master / duplicate node evidence, stream times, SDO replies (see the methods)
        self._foreign_time_s: float | None = None
        self._duplicate_time_s: float | None = None
        self.foreign_commands = 0
        self.duplicate_heartbeats = 0
        self.heartbeat_period_s = heartbeat_period_s
        self._hb_window: deque[float] = deque()
        self._hb_last: tuple[float, bytes] | None = None
        self._encoder_times: deque[float] = deque(maxlen=STREAM_MEMORY)
        self.stream_times: dict[Cmd, deque[float]] = {
            Cmd.HEARTBEAT: deque(maxlen=STREAM_MEMORY), Cmd.GET_ENCODER_ESTIMATES: self._encoder_times}
        # The newest encoder estimates as received (turns, turns/s), and their Decoded when there is one.
        self._enc_raw: tuple[float, float] | None = None
        self._enc_decoded: Decoded | None = None
        self._sdo_replies: deque[Decoded] = deque(maxlen=32)
        #: Receive times of the encoder frames since the last drain (the loop's phase lock reads them).
        self.encoder_arrivals: deque[float] = deque(maxlen=_ARRIVALS_KEPT)
        self._encoder_samples: deque[tuple[float, float]] = deque(maxlen=_ENCODER_SAMPLES_KEPT)

    # ---------------------------------------------------------------- frames
    def arming_frames(self, *, input_mode: InputMode, vel_limit_turns_per_s: float | None,
                      current_limit_a: float) -> list[can.Message]:
        """Clear_Errors, Set_Controller_Mode(VELOCITY, input_mode), Set_Limits
        (when a velocity limit is given), Set_Axis_State(CLOSED_LOOP_CONTROL)."""
        c, n = self.codec, self.node_id
        frames = [c.clear_errors(n),
                  c.set_controller_mode(n, ControlMode.VELOCITY_CONTROL, input_mode)]
        if vel_limit_turns_per_s is not None:
            frames.append(c.set_limits(n, vel_limit_turns_per_s, current_limit_a))
        frames.append(c.set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))
        return frames

    def setpoint_frame(self, wheel_speed_radps: float) -> can.Message:
        """Set_Input_Vel for a wheel speed; zero until arming is confirmed.

        Raises
        ------
        EncodeError
            Non-finite or float32-overflowing speed (the pair replaces it by 0).
        """
        if not self._confirmed:
            wheel_speed_radps = 0.0
        return self.codec.set_input_vel(
            self.node_id, wheel_to_motor_turns_per_s(wheel_speed_radps, self.gear_ratio,
                                                     self.direction))

    # ----------------------------------------------------------------- state
    def mark_arm_requested(self, now_s: float) -> None:
        """The arming frames were sent at ``now_s``."""
        self.armed = True
        self._confirmed = False
        self._arm_time_s = now_s

    def mark_disarmed(self) -> None:
        """Disarm or Estop was sent; stop streaming setpoints."""
        self.armed = False
        self._confirmed = False

    @property
    def closed_loop_confirmed(self) -> bool:
        """A heartbeat after the newest arming request showed CLOSED_LOOP_CONTROL."""
        return self._confirmed

    def handle(self, decoded: Decoded, now_s: float, raw: bytes = b"") -> None:
        """Take one decoded drive->host frame of this node, received at ``now_s``
        (``raw``: its payload, to tell a frame delivered twice from two drives)."""
        self._latest[decoded.cmd] = decoded
        times = self.stream_times.get(decoded.cmd)
        if times is not None:
            times.append(now_s)
        v = decoded.values
        if decoded.cmd == Cmd.TX_SDO:
            self._sdo_replies.append(decoded)
        elif decoded.cmd == Cmd.HEARTBEAT:
            self._count_heartbeat(now_s, raw)
            self._hb_time_s = now_s
            self._axis_state = int(v["axis_state"])
            self._axis_error = int(v["axis_error"])
            if (self.armed and not self._confirmed and self._arm_time_s is not None
                    and now_s > self._arm_time_s
                    and self._axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL):
                self._confirmed = True
        elif decoded.cmd == Cmd.GET_ENCODER_ESTIMATES:
            self._encoder(now_s, float(v["pos_estimate"]), float(v["vel_estimate"]))
            self._enc_decoded = decoded
        elif decoded.cmd == Cmd.GET_BUS_VOLTAGE_CURRENT:
            self._bus_time_s = now_s
            self._bus_v = float(v["bus_voltage"])
            self._bus_a = float(v["bus_current"])

    def encoder_estimates(self, now_s: float, pos_turns: float, vel_turns_per_s: float) -> None:
        """Take one Get_Encoder_Estimates of this node received at ``now_s``, its values already checked.

        What :meth:`handle` does with such a frame, for the receive path that
        decodes it with the fixed-layout decoder
        (:meth:`~link.odrive.codec.Codec.value_decoder`): no
        :class:`Decoded` is built unless :meth:`latest` asks for it.
        """
        self._encoder_times.append(now_s)
        self._encoder(now_s, pos_turns, vel_turns_per_s)
        self._enc_decoded = None

    def _encoder(self, now_s: float, pos_turns: float, vel_turns_per_s: float) -> None:
        self._enc_time_s = now_s
        self.encoder_arrivals.append(now_s)
        self._enc_raw = (pos_turns, vel_turns_per_s)
        # motor_to_wheel_radps inline (the same arithmetic in the same order): every encoder frame.
        d, g = self.direction, self.gear_ratio
        angle = self._angle_rad = d * pos_turns * TWO_PI / g
        self._encoder_samples.append((now_s, angle))
        self._speed_radps = d * vel_turns_per_s * TWO_PI / g

    def latest(self, cmd: Cmd) -> Decoded | None:
        """Newest decoded frame of ``cmd`` from this drive (Get_Error, Get_Version...)."""
        if cmd is Cmd.GET_ENCODER_ESTIMATES and self._enc_raw is not None:
            if self._enc_decoded is None:  # taken by encoder_estimates: built once, when asked for
                pos, vel = self._enc_raw
                self._enc_decoded = Decoded(self.node_id, cmd, MappingProxyType(
                    {"pos_estimate": pos, "vel_estimate": vel}), False)
            return self._enc_decoded
        return self._latest.get(cmd)

    def feedback(self) -> DriveFeedback:
        """Frozen snapshot of the newest feedback."""
        return DriveFeedback(
            heartbeat_time_s=self._hb_time_s, axis_state=self._axis_state,
            axis_error=self._axis_error, closed_loop_confirmed=self._confirmed,
            arm_request_time_s=self._arm_time_s, encoder_time_s=self._enc_time_s,
            wheel_angle_rad=self._angle_rad, wheel_speed_radps=self._speed_radps,
            bus_time_s=self._bus_time_s, bus_voltage_v=self._bus_v, bus_current_a=self._bus_a,
            foreign_command_time_s=self._foreign_time_s, duplicate_node_time_s=self._duplicate_time_s,
            encoder_samples=tuple(self._encoder_samples))

    def fault(self, now_s: float) -> DriveFault:
        """Faults at ``now_s`` (staleness is left to the caller, who has the times)."""
        f = DriveFault.NONE
        if self._axis_error != 0:
            f |= DriveFault.AXIS_ERROR
        if self.armed:
            if self._confirmed:
                if self._axis_state != AXIS_STATE_CLOSED_LOOP_CONTROL:
                    f |= DriveFault.NOT_CLOSED_LOOP
            elif self._arm_time_s is not None and now_s - self._arm_time_s > self.arm_timeout_s:
                f |= DriveFault.ARM_TIMEOUT
        return f

    # ------------------------------------------- second master, duplicate node id, streams
    def foreign_command(self, now_s: float) -> None:
        """A motion command to this node that this controller did not send arrived at ``now_s``."""
        self.foreign_commands += 1
        self._foreign_time_s = now_s

    def _count_heartbeat(self, now_s: float, raw: bytes) -> None:
        """Heartbeat rate check: more than the factor times the expected count in the window
        is a second drive answering with this node id (evidence stamped ``now_s``)."""
        period = self.heartbeat_period_s
        last = self._hb_last
        self._hb_last = (now_s, raw)
        if period is None:
            return
        if last is not None and raw and raw == last[1] and abs(now_s - last[0]) < SAME_FRAME_S:
            return  # one frame delivered twice by the bus
        window_s = DUPLICATE_WINDOW_PERIODS * period
        hb = self._hb_window
        hb.append(now_s)
        while hb and hb[0] < now_s - window_s:
            hb.popleft()
        if len(hb) > DUPLICATE_RATE_FACTOR * DUPLICATE_WINDOW_PERIODS:
            self.duplicate_heartbeats += 1
            self._duplicate_time_s = now_s

    def take_sdo_replies(self) -> list[Decoded]:
        """TxSdo frames received since the last call, oldest first."""
        out = list(self._sdo_replies)
        self._sdo_replies.clear()
        return out

    def stream_period_s(self, cmd: Cmd) -> float | None:
        """Median interval of the newest received frames of ``cmd`` (Heartbeat or
        Get_Encoder_Estimates); ``None`` with fewer than three."""
        times = self.stream_times.get(cmd)
        if times is None or len(times) < 3:
            return None
        gaps = sorted(b - a for a, b in zip(times, list(times)[1:], strict=False))
        return gaps[len(gaps) // 2]

    def clear_streams(self) -> None:
        """Forget the stream times (a measurement starts afresh)."""
        for times in self.stream_times.values():
            times.clear()
