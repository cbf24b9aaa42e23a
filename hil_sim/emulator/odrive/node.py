"""The ODrive family's node: two ODrive-like drives on one python-can bus and the robot they move.

:class:`EmulatorNode` puts the ODrive layers on the family-neutral
:class:`~hil_sim.emulator.core.EmulatorCore` (time, physics, robot, battery,
the bus): :mod:`~hil_sim.emulator.odrive.telemetry` (what the drives send),
:mod:`~hil_sim.emulator.odrive.endpoints` (their configuration, SDO, reboot)
and :mod:`~hil_sim.emulator.odrive.commands` (what they do with what they
receive), each drive a :class:`~hil_sim.emulator.odrive.axis.DriveAxis`.
Its constructor sets the state every layer declares, and it schedules the
emulator faults that act on a drive's state (an error raised, a silent IDLE).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import can

from firmware_model.robot_config import RobotConfig
from hil_sim.emulator.core import FrameHook, wheel_indices
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig
from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import PROFILE_06
from hil_sim.emulator.odrive.commands import ODriveCommands
from hil_sim.emulator.odrive.endpoint_model import FUNCTIONS, MODELLED
from hil_sim.emulator.odrive.endpoint_store import EndpointStore
from hil_sim.emulator.odrive.endpoints import DriveSettings
from hil_sim.emulator.odrive.stats import EmulatorStats
from hil_sim.emulator.odrive.telemetry import period_ticks
from hil_sim.emulator.robot import RobotBody
from hil_sim.emulator.thermal import Thermal
from link.drives_config import DrivesConfig
from link.odrive import Cmd, get_codec, sdo
from link.odrive.protocol import BROADCAST_NODE_ID

__all__ = ["EmulatorNode", "endpoint_table"]

_TWO_PI = 2.0 * math.pi
_WHEELS = ("left", "right")


def endpoint_table(cfg: EmulatorConfig) -> sdo.EndpointTable | None:
    """The endpoints the 0.6 drives answer: ``cfg.endpoints_path`` (ODrive's ``flat_endpoints.json``),
    else the shipped table for ``cfg.fw_version`` on ``cfg.hw_version`` (``None`` if none ships).

    Raises
    ------
    ValueError
        ``endpoints_path`` cannot be read, or describes another firmware or hardware.
    """
    fw, hw = sdo.version_string(*cfg.fw_version), sdo.version_string(*cfg.hw_version)
    if cfg.endpoints_path is None:
        return sdo.find_table(fw, hw)
    try:
        table = sdo.load_endpoint_table(cfg.endpoints_path)
    except sdo.SdoError as exc:
        raise ValueError(f"emulator.endpoints_path: {exc}") from exc
    if not table.matches(fw, hw):
        raise ValueError(f"emulator.endpoints_path: {cfg.endpoints_path} is for firmware {table.fw_version} on "
                         f"hardware {table.hw_version}; the emulated drives are {fw} on {hw} (emulator.fw_version, "
                         "emulator.hw_version)")
    return table


class EmulatorNode(ODriveCommands):
    """Two ODrive-like drives (left, right) and the robot they move, on one bus.

    Parameters
    ----------
    bus
        Any python-can bus (possibly a :class:`hil_sim.faults.FaultyBus`);
        the caller owns it.
    emulator_cfg
        Dynamics, cyclic periods, encoder, battery, true geometry.
    drives_cfg
        Profile, node ids, gear ratio, direction signs and the VEL_RAMP rate
        (the settings the real drives would be given; their watchdog is the
        emulator's own, ``emulator_cfg.watchdog_*``).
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
        h = emulator_cfg.substep_s
        gear = drives_cfg.gear_ratio
        ramp = (None if drives_cfg.vel_ramp_rate_radps2 is None
                else drives_cfg.vel_ramp_rate_radps2 * gear / _TWO_PI)
        # Each drive's configuration: factory, saved (what a reboot loads), live (SDO writes).
        self._factory = [DriveSettings.factory(emulator_cfg, nid) for nid in drives_cfg.node_ids]
        self._saved = [st.copy() for st in self._factory]
        self._live = [st.copy() for st in self._factory]
        drives: tuple[DriveAxis, DriveAxis] = tuple(  # type: ignore[assignment]
            DriveAxis(emulator_cfg, drives_cfg.profile, random.Random(f"{seed}:encoder:{w}"),
                      watchdog_timeout_s=self._live[i].watchdog_s, vel_ramp_rate_turns_per_s2=ramp)
            for i, w in enumerate(_WHEELS))
        super().__init__(
            bus, emulator_cfg, drives, RobotBody(robot_cfg, emulator_cfg, random.Random(f"{seed}:slip"), initial_pose),
            # Motor turns/s -> wheel rad/s.
            to_wheel=(_TWO_PI * drives_cfg.direction_left / gear, _TWO_PI * drives_cfg.direction_right / gear),
            faults=fault_cfg if fault_cfg is not None else FaultConfig(), stats=EmulatorStats(),
            frame_hook=frame_hook, timestamp_offset_s=timestamp_offset_s)
        self.drives_cfg = drives_cfg
        self.profile = drives_cfg.profile
        self.codec = get_codec(drives_cfg.profile)
        self.node_ids = list(drives_cfg.node_ids)
        self._index = {nid: i for i, nid in enumerate(self.node_ids)}
        # Set_Input_Vel's command id and decoder (one layout whatever the node id, which may change).
        self._input_vel_cmd_id = self.codec.frame_id(0, Cmd.SET_INPUT_VEL)
        self._input_vel_decode = self.codec.value_decoder(0, Cmd.SET_INPUT_VEL)
        self._thermal = (Thermal(emulator_cfg), Thermal(emulator_cfg))
        self._offline_until = [None, None]  # a rebooting drive is off the bus until
        self._reboot_ticks = max(1, math.ceil(emulator_cfg.reboot_duration_s / h - 1e-9))
        self.serial_numbers = list(emulator_cfg.serial_numbers)
        self._unaddressed = [self.profile == PROFILE_06 and nid == BROADCAST_NODE_ID for nid in self.node_ids]
        self._address_rng = random.Random(f"{seed}:address")
        self._sdo_frame_len = 8
        self.endpoint_table = endpoint_table(emulator_cfg) if self.profile == PROFILE_06 else None
        table = self.endpoint_table
        self._sdo_by_id = {} if table is None else {ep.endpoint_id: ep for ep in table.endpoints.values()}
        stored = {ep.endpoint_id: ep.type for ep in self._sdo_by_id.values()
                  if not ep.is_function and ep.path not in MODELLED}
        self._stores = [[EndpointStore(stored)] for _ in _WHEELS]
        for copies in self._stores:
            copies += [copies[0].copy(), copies[0].copy()]  # factory, saved, live
        self._axis_saved = [{}, {}]
        self._schedule_cyclic(emulator_cfg)
        self._heartbeats = {}
        self._frozen = [None, None]
        self._last_cmd_tick = [None, None]
        self._fault_events = self._schedule_faults(self.faults)

    def _schedule_cyclic(self, cfg: EmulatorConfig) -> None:
        """Cyclic messages (heartbeat, encoder, bus voltage, error) x (left, right): period and next
        due tick, per drive because SDO changes a drive's rates."""
        self._periods = [
            [period_ticks(period, self._h)] * 2 for period in (cfg.heartbeat_period_s, cfg.encoder_period_s,
                                                              cfg.bus_voltage_period_s, cfg.error_period_s)]
        self._next_cyclic = [[0 if p is not None else None for p in row] for row in self._periods]
        self._cyclic_senders = (self._send_heartbeat, self._send_encoder, self._send_bus_voltage, self._send_error)
        if self._next_cyclic[1][0] is not None:  # the encoder stream's phase
            self._next_cyclic[1] = [self._tick_of(cfg.encoder_phase_s)] * 2
        self._cyclic_rescheduled()

    # ------------------------------------------------------------------ public state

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
            "set_input_vel_frames": list(s.set_input_vel_frames),
            "faults_injected": dict(s.faults_injected),
            "reboots": list(s.reboots),
            "sdo": {"reads": s.sdo_reads, "writes": s.sdo_writes, "unknown": s.sdo_unknown,
                    "refused": s.sdo_refused},
            "endpoints": self.endpoints_summary(),
        }

    def endpoints_summary(self) -> dict[str, object]:
        """Which endpoint table the drives answer SDO with, and which of its endpoints are modelled."""
        table = self.endpoint_table
        if table is None:
            return {"table": None, "count": 0, "modelled": [], "stored": 0}
        modelled = sorted(p for p in table.endpoints if p in MODELLED or p in FUNCTIONS)
        return {"table": table.source, "fw_version": table.fw_version, "hw_version": table.hw_version,
                "count": len(table.endpoints), "modelled": modelled,
                "stored": len(self._stores[0][0].values),
                "functions": sum(1 for ep in table.endpoints.values() if ep.is_function)}

    # ------------------------------------------------------------------ emulator faults

    def _schedule_faults(self, f: FaultConfig) -> list[tuple[int, Callable[[], None]]]:
        events: list[tuple[int, Callable[[], None]]] = []
        if f.error_raise_start_s is not None:
            idx = wheel_indices(f.error_raise_wheel)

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
            idx_idle = wheel_indices(f.silent_idle_wheel)

            def silent_idle() -> None:
                for i in idx_idle:
                    self.drives[i].silent_idle()
                    self.stats.faults_injected["silent_idles"] += 1

            events.append((self._tick_of(f.silent_idle_at_s), silent_idle))
        events.sort(key=lambda e: e[0])  # stable: equal ticks keep the order above
        return events
