"""Configuration of the drive emulator (TOML ``[emulator]``).

A section like the robot's (:mod:`firmware_model.schema`): each key declared
once, validated on construction, "disabled" is ``None``. Drive-side
quantities are in the drive's own units (turns and turns/s of the motor, as
on the wire); the robot-side ones are SI.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from firmware_model.schema import Rule, Section, rule, setting

WATCHDOG_FEED_POLICIES = ("setpoints_only", "any_frame_to_node")
INTEGRATIONS = ("exact", "substeps")


def _at_least_substep(name: str) -> Rule:
    return rule(name, "must be at least substep_s",
                lambda c: getattr(c, name) is None or getattr(c, name) >= c.substep_s, "substep_s")


def _cyclic(default: float | None, message: str) -> Any:
    """A cyclic message's period: ``None`` for not sent cyclically (still answered on request)."""
    return setting(default, unit="s", lo=0.0, lo_open=True, none_means="not sent cyclically",
                   doc=f"Period of the cyclic {message}.")


def _at_least_zero(default: float, unit: str, doc: str) -> Any:
    return setting(default, unit=unit, lo=0.0, doc=doc)


def _positive(default: float, unit: str, doc: str) -> Any:
    return setting(default, unit=unit, lo=0.0, lo_open=True, doc=doc)


@dataclass(frozen=True, slots=True)
class EmulatorConfig(Section):
    """Two ODrive-like drives, the battery they share, and the robot they move."""

    substep_s: float = setting(
        0.001, unit="s", lo=1e-5, hi=0.01,
        doc="The emulator's time grid: every event (cyclic frame, frame handled, state change, watchdog expiry, "
            "fault edge) is resolved to it; between events the physics is integrated as `integration` says.",
        details="The grid sets when things happen, not the accuracy of the motion.")
    integration: str = setting(
        "exact", choices=INTEGRATIONS,
        doc="How the physics moves between events: `exact` in closed form (the wheels' velocity lag with its "
            "acceleration limit and coasting, the robot's path), at a cost that does not grow with the interval; "
            "`substeps` steps everything at `substep_s`.",
        details="In `exact`, position control and slip noise (drawn per sub-step) are still stepped; `substeps` "
                "holds each sub-step's speed (first-order hold), a reference whose error shrinks with the sub-step.")
    # Keep [drives] heartbeat_period_s at the heartbeat period: heartbeats
    # more than 1.5 times faster than the robot expects read as two drives on
    # one node id (duplicate_node_<side>).
    heartbeat_period_s: float | None = _cyclic(0.1, "Heartbeat")
    encoder_period_s: float | None = _cyclic(0.01, "Get_Encoder_Estimates")
    encoder_phase_s: float = setting(
        0.0, unit="s", lo=0.0,
        doc="Time of the first cyclic Get_Encoder_Estimates (then every `encoder_period_s`): the stream's phase "
            "against a loop whose grid starts at time 0 (lockstep); resolved to the sub-step.")
    bus_voltage_period_s: float | None = _cyclic(None, "Get_Bus_Voltage_Current")
    error_period_s: float | None = _cyclic(None, "error message (Get_Error in 0.6, Get_Motor_Error in 0.5.6)")
    closed_loop_entry_delay_s: float = _at_least_zero(
        0.02, "s", "Time from Set_Axis_State(CLOSED_LOOP_CONTROL) to the axis being in it.")
    calibrated: bool = setting(
        True, doc="`false` simulates a drive that refuses closed loop until a calibration state has been run "
                  "(`calibration_duration_s`).")
    calibration_duration_s: float = _at_least_zero(1.0, "s", "How long the emulated calibration state takes.")
    # On by default because the bench's runs rely on it.
    watchdog_enabled: bool = setting(
        True, doc="The drives' own comms watchdog (`enable_watchdog`) as each drive starts (SDO changes it per drive "
                  "at run time); `false` is a factory drive.")
    watchdog_timeout_s: float = _positive(
        0.25, "s", "The drives' comms watchdog timeout (`watchdog_timeout`) as each drive starts.")
    watchdog_feed_policy: str = setting(
        "any_frame_to_node", choices=WATCHDOG_FEED_POLICIES,
        doc="Which frames feed the drive's comms watchdog: `any_frame_to_node` (as ODrive's firmware: every frame "
            "to the axis, requests and refused frames included, in any state) or `setpoints_only` (valid "
            "Set_Input_Vel / Set_Input_Pos / Set_Input_Torque frames only: a stricter bench that catches a host "
            "which only polls).")
    reboot_duration_s: float = setting(
        1.0, unit="s", lo=0.0, hi=60.0,
        doc="A Reboot (or `save_configuration`) takes the drive off the bus this long: no frame is answered or "
            "sent, then it comes back as after a power cycle.")
    vel_limit_turns_per_s: float = _positive(2.0, "turn/s", "Start value of the velocity limit Set_Limits changes.")
    current_limit_a: float = _positive(10.0, "A", "Start value of the current limit Set_Limits changes.")
    overspeed_tolerance: float | None = setting(
        1.2, lo=1.0, none_means="no overspeed error",
        doc="Overspeed error when `|vel| > tolerance x vel_limit` (ODrive's vel_limit_tolerance).")
    vel_ramp_rate_turns_per_s2: float = _positive(
        1.0, "turn/s²",
        "Setpoint slew rate in the VEL_RAMP input mode, unless `[drives] vel_ramp_rate_radps2` sets it.")
    vel_lag_tau_s: float | None = setting(
        0.01, unit="s", lo=0.0, lo_open=True, none_means="the wheel follows the setpoint at once",
        doc="Time constant of the closed velocity loop (first-order lag).")
    accel_limit_turns_per_s2: float | None = setting(
        20.0, unit="turn/s²", lo=0.0, lo_open=True, none_means="unlimited",
        doc="Largest wheel acceleration the motor can give (torque saturation).")
    idle_decel_turns_per_s2: float | None = setting(
        10.0, unit="turn/s²", lo=0.0, lo_open=True, none_means="the wheel stops within one sub-step",
        doc="Coast-down deceleration once disarmed (friction).")
    counts_per_turn: int | None = setting(
        8192, lo=1, none_means="not quantised", doc="Encoder resolution: reported positions are whole counts.")
    encoder_pos_noise_counts: float = _at_least_zero(
        0.0, "counts", "Standard deviation of white noise on the reported position, before quantisation; 0: off.")
    encoder_vel_noise_turns_per_s: float = _at_least_zero(
        0.0, "turn/s", "Standard deviation of white noise on the reported velocity; 0: off.")
    # A model error, not another robot: within a factor 2 of the nominal geometry.
    wheel_radius_scale: tuple[float, float] = setting(
        (1.0, 1.0), lo=0.5, hi=2.0,
        doc="True wheel radii over the nominal one (`[robot]`), (left, right): 1.02 means the true wheel is 2 % "
            "larger than the controller believes.")
    track_width_scale: float = setting(
        1.0, lo=0.5, hi=2.0, doc="True track width over the nominal one (`[robot]`).")
    slip_ratio: tuple[float, float] = setting(
        (0.0, 0.0), lo=0.0, hi=1.0, hi_open=True,
        doc="Mean longitudinal slip (left, right): each wheel's ground speed is its rim speed times `1 - s`, "
            "`s = slip_ratio + N(0, slip_noise)` drawn every sub-step.")
    slip_noise: float = _at_least_zero(
        0.0, "", "Standard deviation of the slip drawn every sub-step (> 0 makes runs seed-dependent).")
    battery_voltage_v: float = _positive(
        24.0, "V", "Open-circuit voltage of the shared battery: `vbus = battery_voltage_v - R ibus` (and any injected "
                   "sag).")
    battery_resistance_ohm: float = _at_least_zero(0.1, "Ω", "Internal resistance `R` of the shared battery.")
    bus_current_idle_a: float = _at_least_zero(0.05, "A", "Per-drive bus current model: the constant draw.")
    bus_current_per_turn_per_s_a: float = _at_least_zero(
        0.3, "A/(turn/s)", "Per-drive bus current model: the term in `|vel|` (running load).")
    bus_current_per_turn_per_s2_a: float = _at_least_zero(
        0.02, "A/(turn/s²)", "Per-drive bus current model: the term in `|accel|` while armed.")
    # 8.27 / KV; 0.083 is a 100 KV motor.
    torque_constant_nm_per_a: float = _positive(
        0.083, "N·m/A", "Motor model behind Get_Iq, Get_Torques and Get_Powers: current = torque / this.")
    inertia_nm_per_turn_per_s2: float = _at_least_zero(
        0.03, "N·m/(turn/s²)", "Motor model: shaft torque = this x acceleration + friction x velocity (at the motor).")
    friction_nm_per_turn_per_s: float = _at_least_zero(
        0.02, "N·m/(turn/s)", "Motor model: the viscous friction term of the shaft torque.")
    phase_resistance_ohm: float = _at_least_zero(
        0.1, "Ω", "Thermal model behind Get_Temperature: copper loss iq^2 R heats the motor (and half of it the FETs).")
    ambient_temperature_c: float = setting(
        25.0, unit="°C", lo=-60.0, hi=150.0, doc="Thermal model: the temperature the motor and FETs start at and "
                                                 "cool towards.")
    motor_thermal_resistance_c_per_w: float = _at_least_zero(
        5.0, "°C/W", "Thermal model: the motor's temperature rise per watt of loss.")
    fet_thermal_resistance_c_per_w: float = _at_least_zero(
        2.0, "°C/W", "Thermal model: the FETs' temperature rise per watt of loss.")
    thermal_time_constant_s: float = _positive(
        60.0, "s", "Thermal model: the time constant towards ambient + resistance x loss.")
    # 6.2.0 (ODrive Micro X4) with firmware 0.6.10: the pair whose endpoint ids
    # ship in link/endpoints/ (SDO is answered only for a shipped table).
    hw_version: tuple[int, int, int] = setting(
        (6, 2, 0), lo=0, hi=255, doc="What Get_Version (0.6 profile) reports as the hardware: (major, minor, variant).")
    fw_version: tuple[int, int, int] = setting(
        (0, 6, 10), lo=0, hi=255,
        doc="What Get_Version (0.6 profile) reports as the firmware: (major, minor, revision).")
    serial_numbers: tuple[int, int] = setting(
        (0xD1F700000001, 0xD1F700000002), lo=1, hi=2**48 - 1,
        doc="The drives' serial numbers (left, right), 48 bit: what Address (0.6 profile) answers and matches, "
            "and the `serial_number` endpoint.")
    endpoints_path: str | None = setting(
        None, none_means="the endpoints of the shipped table for `fw_version` on `hw_version`",
        doc="ODrive's `flat_endpoints.json` the drives answer SDO with (0.6 profile), for `fw_version` on "
            "`hw_version`: every endpoint is read and written with its type; the modelled ones act on the "
            "drive (`emulator.json` lists them), the others are stored and kept by `save_configuration`.")

    RULES: ClassVar[tuple[Rule, ...]] = (
        *(_at_least_substep(name)
          for name in ("heartbeat_period_s", "encoder_period_s", "bus_voltage_period_s", "error_period_s")),
        rule("encoder_phase_s", "must be below encoder_period_s",
             lambda c: c.encoder_period_s is None or c.encoder_phase_s < c.encoder_period_s, "encoder_period_s"),
        rule("encoder_pos_noise_counts", "needs counts_per_turn (the noise is in encoder counts)",
             lambda c: not c.encoder_pos_noise_counts or c.counts_per_turn is not None, "counts_per_turn"),
        rule("serial_numbers", "the two drives need different serial numbers",
             lambda c: c.serial_numbers[0] != c.serial_numbers[1]),
    )
