"""What the firmware loop knows of each wheel drive, in SI at the wheel.

The link layer (``link.odrive.pair``) fills one :class:`DriveFeedback` per wheel
from the newest CAN frames, stamped with the time they were received; the
loop and the supervisor read them to judge staleness, errors and state. This
module is data only: no bus, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_model.records import fast_init

AXIS_STATE_UNDEFINED = 0
AXIS_STATE_IDLE = 1
AXIS_STATE_CLOSED_LOOP_CONTROL = 8


@fast_init  # built every cycle (firmware_model.records)
@dataclass(frozen=True, slots=True)
class DriveFeedback:
    """Newest feedback of one drive (one wheel).

    Times are on the loop's own time base (simulated or monotonic) and are
    ``None`` until the first such frame arrives.

    Attributes
    ----------
    heartbeat_time_s
        Receive time of the newest Heartbeat.
    axis_state, axis_error
        AxisState and the error word of that heartbeat.
    closed_loop_confirmed
        A heartbeat showing CLOSED_LOOP_CONTROL was received *after* the
        newest arming request (the heartbeat has no sequence number, so an
        earlier one cannot confirm; ros_odrive#26).
    arm_request_time_s
        When the newest arming sequence was sent, ``None`` if never.
    encoder_samples
        The most recent Get_Encoder_Estimates as ``(receive time, wheel
        angle rad)``, oldest first (a bounded window, the newest last): the
        odometry integrates every one since its previous update, not only
        the newest (:func:`firmware_model.odometry.paired_samples`).
    encoder_time_s, wheel_angle_rad, wheel_speed_radps
        Newest Get_Encoder_Estimates, converted to the wheel (gear ratio and
        direction sign applied): angle in rad (continuous, never wrapped),
        speed in rad/s.
    bus_time_s, bus_voltage_v, bus_current_a
        Newest Get_Bus_Voltage_Current.
    foreign_command_time_s
        Receive time of the newest command to this drive that this
        controller did not send (a setpoint, state or mode request from
        another master on the bus); ``None`` if none was ever seen.
    duplicate_node_time_s
        Receive time of the newest evidence that two drives answer with this
        drive's node id (its heartbeats arriving at more than 1.5 times the
        configured rate); ``None`` if none.
    """

    heartbeat_time_s: float | None = None
    axis_state: int = AXIS_STATE_UNDEFINED
    axis_error: int = 0
    closed_loop_confirmed: bool = False
    arm_request_time_s: float | None = None
    encoder_time_s: float | None = None
    wheel_angle_rad: float = 0.0
    wheel_speed_radps: float = 0.0
    bus_time_s: float | None = None
    bus_voltage_v: float | None = None
    bus_current_a: float | None = None
    foreign_command_time_s: float | None = None
    duplicate_node_time_s: float | None = None
    encoder_samples: tuple[tuple[float, float], ...] = ()

    @property
    def in_closed_loop(self) -> bool:
        """The newest heartbeat shows CLOSED_LOOP_CONTROL with no error."""
        return self.axis_state == AXIS_STATE_CLOSED_LOOP_CONTROL and self.axis_error == 0
