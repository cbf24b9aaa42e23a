"""What the emulated ODrive drives send: cyclic frames on their schedule, and answers to requests.

:class:`ODriveTelemetry` is the first ODrive layer of
:class:`~hil_sim.emulator.odrive.node.EmulatorNode` on the family-neutral
:class:`~hil_sim.emulator.core.EmulatorCore`: it declares the node's ODrive
state (set by the node's constructor), keeps the cyclic schedule (heartbeat,
encoder estimates, bus voltage, error; per drive, as SDO changes a drive's
rates) and encodes every drive->host frame with :mod:`link.odrive.codec`,
injected telemetry faults included (frozen encoder, heartbeat stop, voltage
sag). It acts at the node's current tick and never raises on bad input.
"""

from __future__ import annotations

import bisect
import math
import random
from collections.abc import Callable

import can

from hil_sim.emulator.core import EmulatorCore
from hil_sim.emulator.fault_config import in_window
from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import PROFILE_06
from hil_sim.emulator.odrive.stats import EmulatorStats
from hil_sim.emulator.thermal import Thermal
from link.odrive import Cmd, Codec

__all__ = ["ADDRESS_JITTER_S", "HEARTBEATS_CACHED", "PROTOCOL_VERSION_06", "ODriveTelemetry", "period_ticks"]

#: CANSimple protocol version reported by Get_Version in the 0.6 profile.
PROTOCOL_VERSION_06 = 2

#: Heartbeat payloads kept, by drive state (a handful in any run; the cache restarts beyond).
HEARTBEATS_CACHED = 64

#: Longest delay of an unaddressed drive's Address answer. ODrive delays it by a random time
#: and does not say how long; this bound is the emulator's.
ADDRESS_JITTER_S = 0.01

_TWO_PI = 2.0 * math.pi


def period_ticks(period_s: float | None, h: float) -> int | None:
    """A cyclic period in whole sub-steps (at least one); ``None`` stays off."""
    return None if period_s is None else max(1, round(period_s / h))


class ODriveTelemetry(EmulatorCore[DriveAxis, EmulatorStats]):
    """The drive->host side of the emulated ODrive node (see the module docstring).

    The attributes declared here are set by
    :class:`~hil_sim.emulator.odrive.node.EmulatorNode`'s constructor.
    """

    profile: str
    codec: Codec
    node_ids: list[int]
    _index: dict[int, int]
    _frozen: list[tuple[float, float] | None]
    _thermal: tuple[Thermal, Thermal]
    _offline_until: list[int | None]
    _unaddressed: list[bool]
    serial_numbers: list[int]
    _address_rng: random.Random
    _periods: list[list[int | None]]
    _next_cyclic: list[list[int | None]]
    _cyclic_senders: tuple[Callable[[int], None], ...]
    _heartbeats: dict[tuple[int | bool, ...], tuple[int, bytes]]

    # ------------------------------------------------------------------ the schedule

    def _cyclic_rescheduled(self) -> None:
        """The earliest tick a cyclic frame is due (call after any change of :attr:`_next_cyclic`)."""
        due = 2**62
        for row in self._next_cyclic:
            for t in row:
                if t is not None and t < due:
                    due = t
        self._frames_due = due

    def _protocol_events(self, tick: int) -> None:
        """A rebooted drive back on the bus; the cyclic frames due at ``tick``."""
        offline = self._offline_until
        if offline[0] is not None or offline[1] is not None:
            for i in (0, 1):
                end = offline[i]
                if end is not None and tick >= end:
                    offline[i] = None  # back on the bus after the reboot
        if self._frames_due > tick:
            return  # no cyclic frame due at this tick
        # Kind by kind, left then right: the order frames of one tick go out in. An unaddressed
        # drive (0.6, node id 0x3F) sends nothing of its own. The earliest tick due next is found
        # on the way (sending a frame changes no schedule).
        silent = self._unaddressed
        earliest = 2**62
        for row, periods, send in zip(self._next_cyclic, self._periods, self._cyclic_senders, strict=True):
            for i in (0, 1):
                due = row[i]
                if due is None:
                    continue
                if due <= tick:
                    period = periods[i]
                    assert period is not None
                    due += period
                    while due <= tick:
                        due += period
                    row[i] = due
                    if offline[i] is None and not silent[i]:
                        send(i)
                if due < earliest:
                    earliest = due
        self._frames_due = earliest

    # ------------------------------------------------------------------ the frames

    def _send_heartbeat(self, i: int) -> None:
        f = self.faults
        if f.heartbeat_stop_start_s is not None and self._fault_active(
                f.heartbeat_stop_start_s, f.heartbeat_stop_duration_s, f.heartbeat_stop_wheel, i):
            self.stats.faults_injected["heartbeats_suppressed"] += 1
            return
        d = self.drives[i]
        nid = self.node_ids[i]
        if self.profile == PROFILE_06:
            key: tuple[int | bool, ...] = (nid, d.axis_error, d.state, d.procedure_result, d.trajectory_done)
        else:
            key = (nid, d.axis_error, d.state, d.trajectory_done, bool(d.motor_error), bool(d.encoder_error),
                   bool(d.controller_error))
        # A heartbeat's payload changes only with the drive's state: encoded once per state
        # (through cantools: its bit fields), a fresh Message per frame sent.
        cached = self._heartbeats.get(key)
        if cached is None:
            if self.profile == PROFILE_06:
                msg = self.codec.heartbeat(nid, d.axis_error, d.state, procedure_result=d.procedure_result,
                                           trajectory_done=d.trajectory_done)
            else:
                msg = self.codec.heartbeat(nid, d.axis_error, d.state, trajectory_done=d.trajectory_done,
                                           motor_error_flag=bool(d.motor_error),
                                           encoder_error_flag=bool(d.encoder_error),
                                           controller_error_flag=bool(d.controller_error))
            if len(self._heartbeats) >= HEARTBEATS_CACHED:
                self._heartbeats.clear()
            cached = self._heartbeats[key] = (msg.arbitration_id, bytes(msg.data))
        self._send(can.Message(arbitration_id=cached[0], data=cached[1], is_extended_id=False))

    def _send_encoder(self, i: int) -> None:
        f = self.faults
        if f.frozen_encoder_start_s is not None and self._fault_active(
                f.frozen_encoder_start_s, f.frozen_encoder_duration_s, f.frozen_encoder_wheel, i):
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

    def _send_address(self, i: int) -> None:
        """Address: this drive's node id and serial number (an unaddressed drive's after a random
        delay of up to :data:`ADDRESS_JITTER_S`, as ODrive's do, against collisions)."""
        if not self._unaddressed[i]:
            self._address_now(i)
            return
        at = self._tick + round(self._address_rng.uniform(0.0, ADDRESS_JITTER_S) / self._h)
        bisect.insort(self._fault_events, (at, lambda: self._address_now(i)), key=lambda e: e[0])

    def _address_now(self, i: int) -> None:
        if self._offline_until[i] is None:
            self._send(self.codec.encode(self.node_ids[i], Cmd.ADDRESS, {
                "node_id": self.node_ids[i], "serial_number": self.serial_numbers[i]}))

    # ------------------------------------------------------------------ requests

    def _answer(self, i: int, cmd: Cmd) -> None:
        if self._unaddressed[i] and cmd is not Cmd.ADDRESS:
            self.stats.frames_ignored += 1  # an unaddressed drive answers Address only
            return
        answers: dict[Cmd, Callable[[int], None]] = {
            Cmd.GET_ENCODER_ESTIMATES: self._send_encoder, Cmd.GET_BUS_VOLTAGE_CURRENT: self._send_bus_voltage,
            Cmd.GET_ERROR: self._send_error, Cmd.GET_MOTOR_ERROR: self._send_error,
            Cmd.GET_VERSION: self._send_version, Cmd.GET_IQ: self._send_iq,
            Cmd.GET_TEMPERATURE: self._send_temperature, Cmd.GET_TORQUES: self._send_torques,
            Cmd.GET_POWERS: self._send_powers, Cmd.GET_ENCODER_ERROR: self._send_encoder_error,
            Cmd.GET_CONTROLLER_ERROR: self._send_controller_error, Cmd.ADDRESS: self._send_address,
        }
        send = answers.get(cmd)
        if send is None:
            self.stats.frames_ignored += 1
            return
        send(i)
        self.stats.requests_answered += 1

    def _send_iq(self, i: int) -> None:
        setpoint, measured = self.drives[i].iq_a()
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_IQ,
                                     {"iq_setpoint": setpoint, "iq_measured": measured}))

    def _send_temperature(self, i: int) -> None:
        fet, motor = self._thermal[i].update(self.time_s, self.drives[i].iq_a()[1])
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_TEMPERATURE,
                                     {"fet_temperature": fet, "motor_temperature": motor}))

    def _send_torques(self, i: int) -> None:
        d = self.drives[i]
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_TORQUES, {
            "torque_target": d.torque_target_nm(), "torque_estimate": d.torque_estimate_nm()}))

    def _send_powers(self, i: int) -> None:
        """Electrical: bus voltage x this drive's bus current; mechanical: torque x shaft speed."""
        d = self.drives[i]
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_POWERS, {
            "electrical_power": self.battery_voltage_v * d.bus_current_a(),
            "mechanical_power": d.torque_estimate_nm() * d.vel_turns_per_s * _TWO_PI}))

    def _send_encoder_error(self, i: int) -> None:
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_ENCODER_ERROR,
                                     {"encoder_error": self.drives[i].encoder_error}))

    def _send_controller_error(self, i: int) -> None:
        self._send(self.codec.encode(self.node_ids[i], Cmd.GET_CONTROLLER_ERROR,
                                     {"controller_error": self.drives[i].controller_error}))
