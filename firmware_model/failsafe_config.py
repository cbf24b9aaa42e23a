"""Configuration of the supervisor: failsafe triggers and actions (TOML ``[failsafe]``).

Every trigger is one parameter; ``None`` disables a timed trigger, ``False``
a boolean one. The defaults assume ODrive's default cyclic rates (a
Heartbeat every 100 ms, Get_Encoder_Estimates every 10 ms) and the timeouts
set beside each key from them. The state machine that
uses them is :mod:`firmware_model.supervisor`; ``docs/supervisor.md`` has the
table of states and triggers.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_model.schema import Section, mavlink, setting

FAILSAFE_ACTIONS = ("hold", "disarm", "estop")
#: What the external-pose triggers (``pose_source_stale``, ``pose_rejected``) do: ``continue`` on the
#: wheel odometry (with the learnt geometry) and say so, or ``hold`` (the FAILSAFE stop, whatever
#: ``failsafe_action`` says: a lost reference is no reason to cut the drives).
POSE_ACTIONS = ("continue", "hold")

#: A wheel angle that changed by less than this (rad) counts as unchanged for
#: ``encoder_frozen_<side>``: far below one count (2 pi / 8192 = 7.7e-4 rad at
#: the motor), far above float rounding of a continuous angle of ~1e4 rad.
ENCODER_FROZEN_EPSILON_RAD = 1e-9


@dataclass(frozen=True, slots=True)
class FailsafeConfig(Section):
    """Failsafe triggers, their limits and the action taken."""

    # 10 x the 10 ms encoder period, and not equal to the default period
    # T = 0.05 s, which would put the trip on a rounding boundary (a sample
    # exactly one period old).
    encoder_timeout_s: float | None = setting(
        0.1, unit="s", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_ENC_TMO", lo=0.001, hi=10.0, none_value=0.0),
        doc="An armed drive whose newest Get_Encoder_Estimates is older than this triggers the failsafe.")
    # 3.5 x the 100 ms heartbeat period, so one lost heartbeat never trips it.
    heartbeat_timeout_s: float | None = setting(
        0.35, unit="s", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_HB_TMO", lo=0.01, hi=10.0, none_value=0.0),
        doc="A drive whose newest Heartbeat is older than this is lost (failsafe while armed; arming refused).")
    drive_fault_check: bool = setting(
        True, mavlink=mavlink("FS_FAULT_CHK"),
        doc="While armed, a heartbeat with a nonzero error word, or an axis state other than CLOSED_LOOP_CONTROL, "
            "triggers the failsafe (this catches a drive that dropped to IDLE on its own, ODrive #700).")
    max_consecutive_overruns: int | None = setting(
        3, lo=0, none_means="off", mavlink=mavlink("FS_OVERRUNS", lo=0, hi=1000, none_value=-1.0),
        doc="More than this many slots skipped by overruns in a row trigger the failsafe.",
        details="Three cycles that each followed a skipped slot, or one cycle that stalled past three slots (a "
                "cycle of 4T or more without control).")
    # Off by default: ODrive 0.5.x does not send Get_Bus_Voltage_Current
    # cyclically unless configured.
    battery_low_v: float | None = setting(
        None, unit="V", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_BATT_LOW_V", lo=0.1, hi=100.0, none_value=0.0),
        doc="The lowest bus voltage reported by either drive below this triggers the failsafe and refuses arming; "
            "arming also needs a reading.")
    gcs_required: bool = setting(
        False, mavlink=mavlink("FS_GCS_ENABLE"),
        doc="Whether a ground-station link is required: when on, no GCS heartbeat within `gcs_timeout_s` triggers "
            "the failsafe and refuses arming.")
    # ArduPilot's FS_GCS_TIMEOUT is of this order; MAVLink heartbeats come at 1 Hz.
    gcs_timeout_s: float = setting(
        3.0, unit="s", lo=0.0, lo_open=True, mavlink=mavlink("FS_GCS_TMO", lo=0.5, hi=120.0),
        doc="GCS heartbeat timeout.")
    # The cmd_timeout of diff_drive_controller.
    guided_timeout_s: float | None = setting(
        0.5, unit="s", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_GUIDED_TMO", lo=0.05, hi=60.0, none_value=0.0),
        doc="In GUIDED, a velocity or turn-rate setpoint not renewed for this long stops the robot, which stays in "
            "GUIDED (ArduPilot Rover's behaviour: a stop, not a failsafe); a position target never times out.")
    failsafe_action: str = setting(
        "hold", choices=FAILSAFE_ACTIONS, mavlink=mavlink("FS_ACTION"),
        doc="`hold` (enter FAILSAFE: decelerate to zero within the wheel limits while streaming setpoints), "
            "`disarm` (drives to IDLE, the robot coasts) or `estop` (Estop to every drive, latched).")
    # ros_odrive's node waits 1 s for a fresh heartbeat.
    arming_timeout_s: float = setting(
        1.0, unit="s", lo=0.0, lo_open=True, mavlink=mavlink("FS_ARM_TMO", lo=0.05, hi=10.0),
        doc="Longest time ARMING waits for a heartbeat, received after the arming request, that shows "
            "CLOSED_LOOP_CONTROL on both drives.")
    # 2 heartbeat periods.
    command_retry_s: float = setting(
        0.2, unit="s", lo=0.0, lo_open=True, mavlink=mavlink("FS_CMD_RETRY", lo=0.01, hi=5.0),
        doc="While DISARMED or in ESTOP, a drive whose heartbeat still shows CLOSED_LOOP_CONTROL gets the IDLE (or "
            "Estop) request again, at most this often.")
    # Harder than the tracking limit robot.max_wheel_accel_radps2 (a drive
    # brakes harder than we let the controller accelerate), so that the robot
    # is stopped within the trigger's timeout plus two periods from 12 rad/s
    # at T = 0.05 s.
    stop_decel_radps2: float | None = setting(
        150.0, unit="rad/s²", lo=0.0, lo_open=True, none_means="use robot.max_wheel_accel_radps2",
        doc="Wheel deceleration of the failsafe stop ramp (HOLD action, and the hold at a path's end).")
    # 4 periods at T = 0.05 s.
    encoder_frozen_timeout_s: float | None = setting(
        0.2, unit="s", lo=0.0, lo_open=True, none_means="off",
        doc="While armed, a drive whose wheel angle has not changed at all for this long, although the wheel speed "
            "streamed to it exceeded `encoder_frozen_min_cmd_radps` over that whole time, triggers "
            "`encoder_frozen_<side>` (a stuck encoder task, a stalled or blocked wheel).",
        details="Unchanged means by no more than ENCODER_FROZEN_EPSILON_RAD (1e-9 rad): frames that keep coming with "
                "a frozen value.")
    # At 8192 counts per turn 1 rad/s is ~1300 counts/s, ~260 counts over the
    # default timeout, so an unchanged angle is no quantisation effect (and a
    # wheel the drive is still accelerating from rest moves well before that).
    encoder_frozen_min_cmd_radps: float = setting(
        1.0, unit="rad/s", lo=0.0, lo_open=True, doc="The command magnitude above which a wheel must be seen to move.")
    second_master_window_s: float | None = setting(
        1.0, unit="s", lo=0.0, lo_open=True, none_means="off",
        doc="A motion command to one of our drives that this controller did not send, received within this window, "
            "triggers `second_master_<side>`: another controller drives the same wheels.",
        details="Motion commands are setpoints, state, mode or limits (`DriveFeedback.foreign_command_time_s`); the "
                "trigger holds for the window after the last such frame.")
    duplicate_node_window_s: float | None = setting(
        1.0, unit="s", lo=0.0, lo_open=True, none_means="off",
        doc="Evidence of two drives answering with one node id within this window triggers "
            "`duplicate_node_<side>`.",
        details="The evidence is heartbeats at more than 1.5 times `[drives] heartbeat_period_s` "
                "(`DriveFeedback.duplicate_node_time_s`).")
    # 10 periods of a 10 Hz source, 2 of a 2 Hz one: one lost pose never trips it.
    pose_timeout_s: float | None = setting(
        1.0, unit="s", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_POSE_TMO", lo=0.05, hi=60.0, none_value=0.0),
        doc="With `[localisation]` on, no external pose received for longer than this (counted from the first "
            "cycle until the first pose) triggers `pose_source_stale`.")
    pose_rejected_timeout_s: float | None = setting(
        2.0, unit="s", lo=0.0, lo_open=True, none_means="off",
        mavlink=mavlink("FS_POSE_REJ_TMO", lo=0.05, hi=60.0, none_value=0.0),
        doc="With `[localisation]` on, every external pose received for longer than this refused by the fusion "
            "(innovation gate, too late, invalid) triggers `pose_rejected`.")
    pose_action: str = setting(
        "continue", choices=POSE_ACTIONS, mavlink=mavlink("FS_POSE_ACTION"),
        doc="What `pose_source_stale` and `pose_rejected` do: `continue` (track the wheel odometry with the "
            "geometry learnt so far, and say so in an event) or `hold` (enter FAILSAFE and stop, as the "
            "`hold` failsafe action does, whatever `failsafe_action` is; arming is refused meanwhile).")
