"""What the emulated ODrive drives do with what they receive: every host->drive CANSimple command.

:class:`ODriveCommands` is the node's layer that decodes each received frame
(:mod:`link.odrive.codec`) and acts on it: setpoints (Set_Input_Vel, Set_Input_Pos,
Set_Input_Torque, which feed a ``setpoints_only`` watchdog), requests (answered
by :class:`~hil_sim.emulator.odrive.telemetry.ODriveTelemetry`), and the other
commands, each one row of :data:`DRIVE_COMMANDS` (the addressed drive alone)
or :data:`NODE_COMMANDS` (the node: the board, its configuration, its clock).
It acts at the node's current tick and never raises on bad input.

The setpoint of every cycle (Set_Input_Vel to one of the node's drives) is
decoded with its fixed-layout decoder
(:meth:`~link.odrive.codec.Codec.value_decoder`, a table by frame id built
once) instead of :meth:`~link.odrive.codec.Codec.decode`: the same counts,
hook and watchdog feed, without a :class:`~link.odrive.protocol.Decoded`;
any other such frame (another length, a value refused) goes the general way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import can

from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import PROFILE_06
from hil_sim.emulator.odrive.endpoints import ENTER_DFU, REBOOT, ODriveEndpoints
from link.errors import DecodeError
from link.odrive import Cmd, Decoded
from link.odrive.messages import ValueDecoder

__all__ = ["DRIVE_COMMANDS", "NODE_COMMANDS", "ODriveCommands"]

#: Setpoint messages (they feed a ``setpoints_only`` watchdog).
_SETPOINTS = frozenset({Cmd.SET_INPUT_VEL, Cmd.SET_INPUT_POS, Cmd.SET_INPUT_TORQUE})

Values = Mapping[str, int | float]


class ODriveCommands(ODriveEndpoints):
    """The host->drive side of the emulated ODrive node (see the module docstring).

    ``_input_vel_decoders`` (set by the node's constructor): by standard frame
    id, the Set_Input_Vel decoder of the node's drive with that id, else ``None``.
    """

    _input_vel_decoders: list[ValueDecoder | None]

    def _handle(self, msg: can.Message) -> None:
        """Handle one received frame at the current tick; never raises on bad input."""
        stats = self.stats
        if msg.is_extended_id or msg.is_error_frame:
            stats.frames_ignored += 1
            return
        i = self._index.get(msg.arbitration_id >> 5)
        if i is None or self._offline_until[i] is not None:  # no such node, or rebooting
            stats.frames_ignored += 1
            return
        drive = self.drives[i]
        tick = self._tick
        decode = self._input_vel_decoders[msg.arbitration_id]  # a node's id: a standard one
        if decode is not None and len(msg.data) == 8 and not (msg.is_remote_frame or msg.is_fd):
            try:
                vel, torque_ff = decode(msg.data)
            except DecodeError:
                pass  # refused: the general path counts it
            else:
                stats.frames_rx += 1
                self._hook_rx(msg)
                drive.frame_received(tick, is_setpoint=self._input_vel(i, vel, torque_ff))
                return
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
        if not dec.is_request and cmd not in self.codec.host_commands:
            stats.frames_ignored += 1  # a drive->host frame: our own echo, or a node with our id
            return
        stats.frames_rx += 1
        self._hook_rx(msg)
        if cmd in _SETPOINTS:
            accepted = self._setpoint(i, dec)
            drive.frame_received(tick, is_setpoint=accepted)
            return
        drive.frame_received(tick, is_setpoint=False)
        if dec.is_request:
            self._answer(i, cmd)
        elif not self._command(i, dec):
            stats.frames_ignored += 1

    def _setpoint(self, i: int, dec: Decoded) -> bool:
        """Set_Input_Vel / Set_Input_Pos / Set_Input_Torque; False when refused (not finite)."""
        drive, v = self.drives[i], dec.values
        if dec.cmd is Cmd.SET_INPUT_VEL:
            return self._input_vel(i, v["input_vel"], v["input_torque_ff"])
        if dec.cmd is Cmd.SET_INPUT_POS:
            return drive.set_input_pos(float(v["input_pos"]), float(v["vel_ff"]))
        torque = float(v["input_torque"])
        if not math.isfinite(torque):
            drive.rejected_inputs += 1
            return False
        drive.input_torque_nm = torque
        return True

    def _input_vel(self, i: int, vel_turns_per_s: float, torque_ff_nm: float) -> bool:
        """Set_Input_Vel to drive ``i``; False when refused (not finite)."""
        if not self.drives[i].set_input_vel(vel_turns_per_s, torque_ff_nm):
            return False
        last = self._last_cmd_tick[i]
        self.stats.set_input_vel_frames[i] += 1
        if last is not None:
            self.stats.command_intervals_s[i].append((self._tick - last) * self._h)
        self._last_cmd_tick[i] = self._tick
        return True

    def _command(self, i: int, dec: Decoded) -> bool:
        """Act on a host->drive command other than a setpoint; False for one not modelled."""
        act = DRIVE_COMMANDS.get(dec.cmd)
        if act is not None:
            act(self.drives[i], dec.values)
            return True
        handler = NODE_COMMANDS.get(dec.cmd)
        return handler is not None and handler(self, i, dec)

    def _set_axis_state(self, i: int, dec: Decoded) -> bool:
        self.drives[i].request_state(int(dec.values["axis_requested_state"]), self._tick)
        return True

    def _clear_errors(self, i: int, dec: Decoded) -> bool:
        for d in (self.drives[i],) if self.profile == PROFILE_06 else self.drives:  # 0.5.6: the whole board
            d.clear_errors()
        return True

    def _set_linear_count(self, i: int, dec: Decoded) -> bool:
        self.drives[i].set_absolute_position(int(dec.values["position"]) / (self.cfg.counts_per_turn or 8192))
        return True

    def _reboot_command(self, i: int, dec: Decoded) -> bool:
        action = int(dec.values.get("action", REBOOT))
        if action == ENTER_DFU:
            return False  # no bootloader here
        for j in (i,) if self.profile == PROFILE_06 else (0, 1):  # 0.5.6: the whole board
            self._reboot(j, action)
        return True

    def _rx_sdo(self, i: int, dec: Decoded) -> bool:
        self._sdo(i, dec)
        return True


#: Commands that act on the addressed drive alone: command -> action(drive, values).
DRIVE_COMMANDS: dict[Cmd, Callable[[DriveAxis, Values], object]] = {
    Cmd.SET_CONTROLLER_MODE: lambda d, v: d.set_controller_mode(int(v["control_mode"]), int(v["input_mode"])),
    Cmd.SET_LIMITS: lambda d, v: d.set_limits(float(v["velocity_limit"]), float(v["current_limit"])),
    Cmd.ESTOP: lambda d, v: d.estop(),
    Cmd.SET_ABSOLUTE_POSITION: lambda d, v: d.set_absolute_position(float(v["position"])),
    Cmd.SET_POS_GAIN: lambda d, v: d.set_gains(pos_gain=float(v["pos_gain"])),
    Cmd.SET_VEL_GAINS: lambda d, v: d.set_gains(vel_gain=float(v["vel_gain"]),
                                                vel_integrator_gain=float(v["vel_integrator_gain"])),
    Cmd.SET_TRAJ_VEL_LIMIT: lambda d, v: d.set_trajectory(vel_limit=float(v["traj_vel_limit"])),
    Cmd.SET_TRAJ_ACCEL_LIMITS: lambda d, v: d.set_trajectory(accel_limit=float(v["traj_accel_limit"]),
                                                             decel_limit=float(v["traj_decel_limit"])),
    Cmd.SET_TRAJ_INERTIA: lambda d, v: d.set_trajectory(inertia=float(v["traj_inertia"])),
}

#: Commands the node acts on (the board, its clock, its configuration): command -> handler, which
#: returns False for a variant not modelled.
NODE_COMMANDS: dict[Cmd, Callable[[ODriveCommands, int, Decoded], bool]] = {
    Cmd.SET_AXIS_STATE: ODriveCommands._set_axis_state,
    Cmd.CLEAR_ERRORS: ODriveCommands._clear_errors,
    Cmd.SET_LINEAR_COUNT: ODriveCommands._set_linear_count,
    Cmd.REBOOT: ODriveCommands._reboot_command,
    Cmd.RX_SDO: ODriveCommands._rx_sdo,
}
