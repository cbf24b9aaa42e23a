"""Configuration of the drive emulator (``[emulator]``) and of injected faults (``[faults]``).

Both are frozen dataclasses validated on construction, with the TOML keys
equal to the field names. "Disabled" is ``None``. Drive-side quantities are
in the drive's own units (turns and turns/s of the motor, as on the wire);
the robot-side ones are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_model.config import Violations, check, finite_positive, raise_if

WATCHDOG_FEED_POLICIES = ("setpoints_only", "any_frame_to_node")
INTEGRATIONS = ("exact", "substeps")
WHEELS = ("left", "right", "both")
BUS_FAULT_DIRECTIONS = ("both", "tx", "rx")


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _nonneg(x: object) -> bool:
    return _finite(x) and x >= 0  # type: ignore[operator]


def _prob(x: object) -> bool:
    return _finite(x) and 0.0 <= x <= 1.0  # type: ignore[operator]


def _pos_or_none(v: Violations, key: str, x: object) -> None:
    check(v, key, x is None or finite_positive(x), f"must be > 0 or absent (off), got {x!r}")


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """Two ODrive-like drives, the battery they share, and the robot they move.

    Attributes
    ----------
    substep_s
        The emulator's time grid: every event (cyclic frame, frame handled,
        state change, watchdog expiry, fault edge) is resolved to it. Between
        events the physics is integrated exactly (``integration``), so this
        grid sets when things happen, not the accuracy of the motion; in
        [1e-5, 0.01] s.
    integration
        How the physics moves between events: ``exact`` solves the wheels'
        velocity lag with its acceleration limit (and coasting) and the
        robot's path in closed form, at a cost that does not grow with the
        interval, and ``substeps`` steps everything at ``substep_s``. In
        ``exact``, position control and slip noise (drawn per sub-step) are
        still stepped; ``substeps`` holds each sub-step's speed (first-order
        hold), a reference whose error shrinks with the sub-step.
    heartbeat_period_s, encoder_period_s, bus_voltage_period_s, error_period_s
        Cyclic Heartbeat, Get_Encoder_Estimates, Get_Bus_Voltage_Current and
        error message (Get_Error in 0.6, Get_Motor_Error in 0.5.6) periods;
        ``None`` = not sent cyclically (still answered on request). Keep
        ``[drives] heartbeat_period_s`` at the heartbeat period: heartbeats
        more than 1.5 times faster than the robot expects read as two drives
        on one node id (``duplicate_node_<side>``).
    encoder_phase_s
        Time of the first cyclic Get_Encoder_Estimates (then every
        ``encoder_period_s``), in [0, ``encoder_period_s``): the stream's phase
        against a loop whose grid starts at time 0 (lockstep); resolved to
        the sub-step.
    closed_loop_entry_delay_s
        Time from Set_Axis_State(CLOSED_LOOP_CONTROL) to the axis being in it.
    calibrated
        ``False`` simulates a drive that refuses closed loop until a
        calibration state has been run (``calibration_duration_s``).
    watchdog_enabled, watchdog_timeout_s
        The drives' own comms watchdog (``enable_watchdog``,
        ``watchdog_timeout``), as each drive starts; SDO changes it per drive
        at run time. On by default (0.25 s) because the bench's runs rely on
        it; ``watchdog_enabled = false`` is a factory drive.
    calibration_duration_s
        How long the emulated calibration state takes.
    watchdog_feed_policy
        Which frames feed the drive's comms watchdog: ``setpoints_only``
        (valid Set_Input_Vel / Set_Input_Pos / Set_Input_Torque frames) or
        ``any_frame_to_node`` (the 0.5.x firmware: every frame to the node,
        requests included).
    reboot_duration_s
        A Reboot (or ``save_configuration``) takes the drive off the bus this
        long: no frame is answered or sent, then it comes back as after a
        power cycle.
    vel_limit_turns_per_s, current_limit_a
        Start values of the limits Set_Limits changes.
    overspeed_tolerance
        Overspeed error when ``|vel| > tolerance * vel_limit`` (ODrive's
        vel_limit_tolerance); ``None`` = no overspeed error.
    vel_ramp_rate_turns_per_s2
        Setpoint slew rate in the VEL_RAMP input mode, unless ``[drives]
        vel_ramp_rate_radps2`` sets it.
    vel_lag_tau_s
        Time constant of the closed velocity loop (first-order lag); ``None``
        = the wheel follows the setpoint at once (acceleration limit only).
    accel_limit_turns_per_s2
        Largest wheel acceleration the motor can give (torque saturation);
        ``None`` = unlimited.
    idle_decel_turns_per_s2
        Coast-down deceleration once disarmed (friction); ``None`` = the
        wheel stops within one sub-step.
    counts_per_turn
        Encoder resolution: reported positions are whole counts; ``None`` =
        not quantised.
    encoder_pos_noise_counts, encoder_vel_noise_turns_per_s
        Standard deviations of white noise on the reported position (before
        quantisation) and velocity; 0 = off.
    wheel_radius_scale, track_width_scale
        True geometry over the nominal one (``[robot]``), (left, right) for
        the radii: 1.02 means the true wheel is 2 % larger than the
        controller believes; each in [0.5, 2] (a model error, not another
        robot).
    slip_ratio, slip_noise
        Longitudinal slip: each wheel's ground speed is its rim speed times
        ``1 - s`` with ``s = slip_ratio[i] + N(0, slip_noise)`` drawn every
        sub-step (``slip_noise`` > 0 makes runs seed-dependent).
    battery_voltage_v, battery_resistance_ohm
        Open-circuit voltage and internal resistance of the shared battery:
        ``vbus = battery_voltage_v - R * ibus`` (and any injected sag).
    bus_current_idle_a, bus_current_per_turn_per_s_a, bus_current_per_turn_per_s2_a
        Per-drive bus current model: a constant draw, plus a term in
        ``|vel|`` (running load) and one in ``|accel|`` while armed.
    torque_constant_nm_per_a, inertia_nm_per_turn_per_s2, friction_nm_per_turn_per_s
        Motor model behind Get_Iq, Get_Torques and Get_Powers: shaft torque =
        inertia x acceleration + friction x velocity (at the motor), current
        = torque / torque constant (8.27 / KV; 0.083 is a 100 KV motor).
    phase_resistance_ohm, ambient_temperature_c, thermal_time_constant_s
        Thermal model behind Get_Temperature: copper loss iq^2 R heats the
        motor (and half of it the FETs) towards ambient + resistance x loss,
        with this time constant.
    motor_thermal_resistance_c_per_w, fet_thermal_resistance_c_per_w
        The thermal model's resistances (temperature rise per watt of loss)
        of the motor and of the FETs.
    hw_version, fw_version
        What Get_Version (0.6 profile) reports: (major, minor, variant) and
        (major, minor, revision). The defaults, 6.2.0 (ODrive Micro X4) with
        firmware 0.6.10, are the pair whose endpoint ids ship in
        ``link/endpoints/`` (SDO is answered only for a shipped table).
    """

    substep_s: float = 0.001
    integration: str = "exact"
    heartbeat_period_s: float | None = 0.1
    encoder_period_s: float | None = 0.01
    encoder_phase_s: float = 0.0
    bus_voltage_period_s: float | None = None
    error_period_s: float | None = None
    closed_loop_entry_delay_s: float = 0.02
    calibrated: bool = True
    calibration_duration_s: float = 1.0
    watchdog_enabled: bool = True
    watchdog_timeout_s: float = 0.25
    watchdog_feed_policy: str = "setpoints_only"
    reboot_duration_s: float = 1.0
    vel_limit_turns_per_s: float = 2.0
    current_limit_a: float = 10.0
    overspeed_tolerance: float | None = 1.2
    vel_ramp_rate_turns_per_s2: float = 1.0
    vel_lag_tau_s: float | None = 0.01
    accel_limit_turns_per_s2: float | None = 20.0
    idle_decel_turns_per_s2: float | None = 10.0
    counts_per_turn: int | None = 8192
    encoder_pos_noise_counts: float = 0.0
    encoder_vel_noise_turns_per_s: float = 0.0
    wheel_radius_scale: tuple[float, float] = (1.0, 1.0)
    track_width_scale: float = 1.0
    slip_ratio: tuple[float, float] = (0.0, 0.0)
    slip_noise: float = 0.0
    battery_voltage_v: float = 24.0
    battery_resistance_ohm: float = 0.1
    bus_current_idle_a: float = 0.05
    bus_current_per_turn_per_s_a: float = 0.3
    bus_current_per_turn_per_s2_a: float = 0.02
    torque_constant_nm_per_a: float = 0.083
    inertia_nm_per_turn_per_s2: float = 0.03
    friction_nm_per_turn_per_s: float = 0.02
    phase_resistance_ohm: float = 0.1
    ambient_temperature_c: float = 25.0
    motor_thermal_resistance_c_per_w: float = 5.0
    fet_thermal_resistance_c_per_w: float = 2.0
    thermal_time_constant_s: float = 60.0
    hw_version: tuple[int, int, int] = (6, 2, 0)
    fw_version: tuple[int, int, int] = (0, 6, 10)

    def __post_init__(self) -> None:
        v: Violations = []
        check(v, "substep_s", _finite(self.substep_s) and 1e-5 <= self.substep_s <= 0.01,
              f"must be in [1e-5, 0.01] s, got {self.substep_s!r}")
        for name in ("heartbeat_period_s", "encoder_period_s", "bus_voltage_period_s", "error_period_s",
                     "vel_lag_tau_s", "accel_limit_turns_per_s2", "idle_decel_turns_per_s2"):
            _pos_or_none(v, name, getattr(self, name))
        for name in ("heartbeat_period_s", "encoder_period_s", "bus_voltage_period_s", "error_period_s"):
            p = getattr(self, name)
            check(v, name, p is None or not finite_positive(self.substep_s) or p >= self.substep_s,
                  "must be at least substep_s")
        ph, ep = self.encoder_phase_s, self.encoder_period_s
        check(v, "encoder_phase_s", _nonneg(ph) and (ep is None or not _finite(ep) or ph < ep),
              f"must be >= 0 and below encoder_period_s, got {ph!r}")
        for name in ("closed_loop_entry_delay_s", "calibration_duration_s", "encoder_pos_noise_counts",
                     "encoder_vel_noise_turns_per_s", "slip_noise", "battery_resistance_ohm",
                     "bus_current_idle_a", "bus_current_per_turn_per_s_a", "bus_current_per_turn_per_s2_a",
                     "reboot_duration_s", "inertia_nm_per_turn_per_s2", "friction_nm_per_turn_per_s",
                     "phase_resistance_ohm", "motor_thermal_resistance_c_per_w", "fet_thermal_resistance_c_per_w"):
            check(v, name, _nonneg(getattr(self, name)), "must be >= 0")
        for name in ("vel_limit_turns_per_s", "current_limit_a", "watchdog_timeout_s", "torque_constant_nm_per_a",
                     "thermal_time_constant_s", "vel_ramp_rate_turns_per_s2", "battery_voltage_v"):
            check(v, name, finite_positive(getattr(self, name)), "must be > 0")
        check(v, "watchdog_enabled", isinstance(self.watchdog_enabled, bool), "must be true or false")
        check(v, "ambient_temperature_c", _finite(self.ambient_temperature_c) and -60.0 <= self.ambient_temperature_c
              <= 150.0, "must be in [-60, 150] degC")
        check(v, "reboot_duration_s", not _nonneg(self.reboot_duration_s) or self.reboot_duration_s <= 60.0,
              "must be at most 60 s")
        check(v, "integration", self.integration in INTEGRATIONS,
              f"must be one of {INTEGRATIONS}, got {self.integration!r}")
        check(v, "watchdog_feed_policy", self.watchdog_feed_policy in WATCHDOG_FEED_POLICIES,
              f"must be one of {WATCHDOG_FEED_POLICIES}, got {self.watchdog_feed_policy!r}")
        check(v, "overspeed_tolerance", self.overspeed_tolerance is None
              or (_finite(self.overspeed_tolerance) and self.overspeed_tolerance >= 1.0),
              "must be >= 1 or absent (no overspeed error)")
        check(v, "counts_per_turn", self.counts_per_turn is None
              or (isinstance(self.counts_per_turn, int) and self.counts_per_turn > 0),
              "must be a positive integer or absent (no quantisation)")
        check(v, "encoder_pos_noise_counts", not self.encoder_pos_noise_counts or self.counts_per_turn is not None,
              "needs counts_per_turn (the noise is in encoder counts)")
        # A model error, not another robot: within a factor 2 of the nominal geometry.
        check(v, "wheel_radius_scale", len(self.wheel_radius_scale) == 2
              and all(_finite(s) and 0.5 <= s <= 2.0 for s in self.wheel_radius_scale), "both must be in [0.5, 2]")
        check(v, "track_width_scale", _finite(self.track_width_scale) and 0.5 <= self.track_width_scale <= 2.0,
              f"must be in [0.5, 2], got {self.track_width_scale!r}")
        check(v, "slip_ratio", len(self.slip_ratio) == 2
              and all(_finite(s) and 0.0 <= s < 1.0 for s in self.slip_ratio), "both must be in [0, 1)")
        for name in ("hw_version", "fw_version"):
            check(v, name, len(getattr(self, name)) == 3
                  and all(isinstance(x, int) and 0 <= x <= 255 for x in getattr(self, name)),
                  "must be three integers in 0..255")
        raise_if(v)


def _window(v: Violations, prefix: str, start: float | None, duration: float | None) -> None:
    check(v, f"{prefix}_start_s", start is None or _nonneg(start), "must be >= 0 or absent (off)")
    check(v, f"{prefix}_duration_s", duration is None or finite_positive(duration),
          "must be > 0 or absent (until the end of the run)")


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """Faults injected in one run: on the bus (:class:`hil_sim.faults.FaultyBus`) and in the emulator.

    Every windowed fault is ``*_start_s`` (``None`` = off) and
    ``*_duration_s`` (``None`` = until the end of the run), in seconds of the
    run's clock. Rates are probabilities per frame. Random choices are drawn
    from generators seeded with the run seed, one per kind of fault, so
    turning one fault on does not change the draws of another.

    Attributes
    ----------
    bus_directions
        Which way the bus faults apply, seen from the wrapped bus's owner:
        ``both``, ``tx`` (frames it sends) or ``rx`` (frames it receives).
    drop_rate
        Each frame is lost with this probability.
    drop_burst_rate, drop_burst_frames
        With probability ``drop_burst_rate`` a frame starts a burst that loses
        it and the next ``drop_burst_frames - 1`` frames of that direction.
    drop_window_start_s, drop_window_duration_s
        Every frame is lost during this window.
    delay_rate, delay_max_s
        A frame is held back with probability ``delay_rate`` for a uniform
        time in (0, delay_max_s], released once due.
    duplicate_rate
        A frame is passed on twice.
    reorder_rate, reorder_hold_s
        A frame is held back and passed on right after the next frame of its
        direction (or once ``reorder_hold_s`` has passed, whichever first).
    corrupt_rate
        One random payload bit is flipped (frames with data only).
    bus_off_start_s, bus_off_duration_s
        Bus-off: ``send`` raises ``can.CanOperationError`` and nothing is
        received (frames arriving meanwhile are lost).
    garbage_frames_per_s
        Random frames (random 11-bit id, length, payload) mixed into the
        traffic at this mean rate (Poisson), in each faulted direction; at
        most 1e5 per s.
    garbage_exclude_nodes
        Node ids (``id >> 5``) garbage never uses, to keep it off the drives.
    frozen_encoder_*, heartbeat_stop_*
        A drive (``left``/``right``/``both``) keeps sending its newest
        encoder estimate unchanged / sends no heartbeat during the window.
    error_raise_*, error_raise_bits
        The drive latches these error bits (axis error word; 0 = the
        profile's drive fault: 0.6 DRV_FAULT 0x20, 0.5.6 MOTOR_FAILED 0x40
        with motor error DRV_FAULT) at the start and disarms; during the
        window Clear_Errors cannot clear them (the cause persists).
    silent_idle_at_s, silent_idle_wheel
        The drive falls to IDLE with error 0 at this time (ODrive #700).
    voltage_sag_*, voltage_sag_v
        The battery's voltage is ``voltage_sag_v`` lower during the window.
    error_frames_per_s
        CAN error frames at this mean rate (Poisson) in the receive direction,
        as python-can's udp_multicast reports them: the ``recv`` that would
        take one raises :class:`can.CanOperationError`. Due error frames are
        interleaved one by one with the frames waiting (at most 256 wait,
        as in a socket's buffer).
    foreign_setpoints_*, foreign_setpoints_per_s, foreign_setpoint_turns_per_s, foreign_setpoint_nodes
        A second master on the bus: during the window, Set_Input_Vel at this
        value (motor turns/s) to each of these node ids at this rate; the
        drives receive them (sent on the wrapped bus) and so does the wrapped
        bus's owner (queued on the receive side), as on a shared bus.
    ghost_drive_*, ghost_drive_delay_s
        A second drive answering on the same node ids: during the window every
        Heartbeat and Get_Encoder_Estimates received is received again
        ``ghost_drive_delay_s`` later (a drive running out of phase with the
        first, one step behind it).
    """

    bus_directions: str = "both"
    drop_rate: float = 0.0
    drop_burst_rate: float = 0.0
    drop_burst_frames: int = 10
    drop_window_start_s: float | None = None
    drop_window_duration_s: float | None = None
    delay_rate: float = 0.0
    delay_max_s: float = 0.0
    duplicate_rate: float = 0.0
    reorder_rate: float = 0.0
    reorder_hold_s: float = 0.01
    corrupt_rate: float = 0.0
    bus_off_start_s: float | None = None
    bus_off_duration_s: float | None = None
    garbage_frames_per_s: float = 0.0
    garbage_exclude_nodes: tuple[int, ...] = ()
    frozen_encoder_start_s: float | None = None
    frozen_encoder_duration_s: float | None = None
    frozen_encoder_wheel: str = "left"
    heartbeat_stop_start_s: float | None = None
    heartbeat_stop_duration_s: float | None = None
    heartbeat_stop_wheel: str = "left"
    error_raise_start_s: float | None = None
    error_raise_duration_s: float | None = None
    error_raise_wheel: str = "left"
    error_raise_bits: int = 0
    silent_idle_at_s: float | None = None
    silent_idle_wheel: str = "left"
    voltage_sag_start_s: float | None = None
    voltage_sag_duration_s: float | None = None
    voltage_sag_v: float = 6.0
    error_frames_per_s: float = 0.0
    foreign_setpoints_start_s: float | None = None
    foreign_setpoints_duration_s: float | None = None
    foreign_setpoints_per_s: float = 20.0
    foreign_setpoint_turns_per_s: float = 0.0
    foreign_setpoint_nodes: tuple[int, ...] = (0, 1)
    ghost_drive_start_s: float | None = None
    ghost_drive_duration_s: float | None = None
    ghost_drive_delay_s: float = 0.037

    def __post_init__(self) -> None:
        v: Violations = []
        check(v, "bus_directions", self.bus_directions in BUS_FAULT_DIRECTIONS,
              f"must be one of {BUS_FAULT_DIRECTIONS}, got {self.bus_directions!r}")
        for name in ("drop_rate", "drop_burst_rate", "delay_rate", "duplicate_rate", "reorder_rate",
                     "corrupt_rate"):
            check(v, name, _prob(getattr(self, name)), "must be a probability in [0, 1]")
        check(v, "drop_burst_frames", isinstance(self.drop_burst_frames, int) and self.drop_burst_frames >= 1,
              "must be an integer >= 1")
        for name in ("delay_max_s", "reorder_hold_s", "voltage_sag_v"):
            check(v, name, _nonneg(getattr(self, name)), "must be >= 0")
        # A 1 Mbit/s bus carries at most ~2 x 10^4 frames/s; more garbage than 10^5/s is no bus.
        check(v, "garbage_frames_per_s", _nonneg(self.garbage_frames_per_s) and self.garbage_frames_per_s <= 1e5,
              "must be in [0, 1e5] per s")
        check(v, "error_frames_per_s", _nonneg(self.error_frames_per_s) and self.error_frames_per_s <= 1e5,
              "must be in [0, 1e5] per s")
        check(v, "foreign_setpoints_per_s", finite_positive(self.foreign_setpoints_per_s)
              and self.foreign_setpoints_per_s <= 1e4, "must be in (0, 1e4] per s")
        check(v, "foreign_setpoint_turns_per_s", _finite(self.foreign_setpoint_turns_per_s)
              and abs(self.foreign_setpoint_turns_per_s) <= 1e3, "must be finite, at most 1000 in magnitude")
        check(v, "foreign_setpoint_nodes", all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 64
                                               for n in self.foreign_setpoint_nodes), "node ids in 0..63")
        check(v, "ghost_drive_delay_s", finite_positive(self.ghost_drive_delay_s) and self.ghost_drive_delay_s <= 1.0,
              "must be in (0, 1] s")
        check(v, "delay_max_s", self.delay_rate == 0.0 or finite_positive(self.delay_max_s),
              "must be > 0 when delay_rate > 0")
        check(v, "garbage_exclude_nodes", all(isinstance(n, int) and 0 <= n < 64
                                              for n in self.garbage_exclude_nodes)
              and len(set(self.garbage_exclude_nodes)) < 64, "node ids in 0..63, not all of them")
        for prefix in ("drop_window", "bus_off", "frozen_encoder", "heartbeat_stop", "error_raise",
                       "voltage_sag", "foreign_setpoints", "ghost_drive"):
            _window(v, prefix, getattr(self, f"{prefix}_start_s"), getattr(self, f"{prefix}_duration_s"))
        check(v, "silent_idle_at_s", self.silent_idle_at_s is None or _nonneg(self.silent_idle_at_s),
              "must be >= 0 or absent (off)")
        for name in ("frozen_encoder_wheel", "heartbeat_stop_wheel", "error_raise_wheel", "silent_idle_wheel"):
            check(v, name, getattr(self, name) in WHEELS, f"must be one of {WHEELS}")
        check(v, "error_raise_bits", isinstance(self.error_raise_bits, int)
              and 0 <= self.error_raise_bits < 2**32, "must be a 32-bit error word")
        raise_if(v)

    @property
    def bus_faults_on(self) -> bool:
        """True when any bus fault is configured (a FaultyBus is needed)."""
        return bool(self.drop_rate or self.drop_burst_rate or self.drop_window_start_s is not None
                    or self.delay_rate or self.duplicate_rate or self.reorder_rate or self.corrupt_rate
                    or self.bus_off_start_s is not None or self.garbage_frames_per_s
                    or self.error_frames_per_s or self.foreign_setpoints_start_s is not None
                    or self.ghost_drive_start_s is not None)


def in_window(t_s: float, start_s: float | None, duration_s: float | None) -> bool:
    """True when ``t_s`` is inside ``[start_s, start_s + duration_s)`` (``None`` start = never)."""
    if start_s is None or t_s < start_s:
        return False
    return duration_s is None or t_s < start_s + duration_s
