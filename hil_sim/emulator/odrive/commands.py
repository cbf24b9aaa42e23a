"""What the emulated ODrive drives do with what they receive: every host->drive CANSimple command.

:class:`ODriveCommands` is the node's layer that decodes each received frame
(:mod:`link.odrive.codec`) and acts on it: setpoints (Set_Input_Vel, Set_Input_Pos,
Set_Input_Torque, which feed a ``setpoints_only`` watchdog), requests (answered
by :class:`~hil_sim.emulator.odrive.telemetry.ODriveTelemetry`), and the other
commands, each one row of :data:`DRIVE_COMMANDS` (the addressed drive alone)
or :data:`NODE_COMMANDS` (the node: the board, its configuration, its clock).
It acts at the node's current tick and never raises on bad input.

The setpoint of every cycle (Set_Input_Vel to the drives a frame reaches) is
decoded with its fixed-layout decoder
(:meth:`~link.odrive.codec.Codec.value_decoder`, found once: one layout for
every node id, which a host may change) instead of
:meth:`~link.odrive.codec.Codec.decode`: the same counts, hook and watchdog
feed, without a :class:`~link.odrive.protocol.Decoded`; any other such frame
(another length, RTR, a value refused) goes the general way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import can

from hil_sim.emulator.odrive.axis import DriveAxis
from hil_sim.emulator.odrive.codes import PROFILE_06
from hil_sim.emulator.odrive.endpoints import ENTER_DFU, REBOOT, ODriveEndpoints
from link.errors import DecodeError
from link.odrive import Cmd, Decoded, sdo
from link.odrive.messages import ValueDecoder
from link.odrive.protocol import BROADCAST_NODE_ID

__all__ = ["DRIVE_COMMANDS", "NODE_COMMANDS", "ODriveCommands"]

#: Setpoint messages (they feed a ``setpoints_only`` watchdog).
_SETPOINTS = frozenset({Cmd.SET_INPUT_VEL, Cmd.SET_INPUT_POS, Cmd.SET_INPUT_TORQUE})

#: The targets of a frame to one drive (no tuple built per frame).
_ONE = ((0,), (1,))

Values = Mapping[str, int | float]


class ODriveCommands(ODriveEndpoints):
    """The host->drive side of the emulated ODrive node (see the module docstring).

    ``_input_vel_cmd_id`` and ``_input_vel_decode`` (set by the node's
    constructor): Set_Input_Vel's command id (the low 5 bits of its frame id)
    and its fixed-layout decoder, the same for every node id.
    """

    _input_vel_cmd_id: int
    _input_vel_decode: ValueDecoder

    def _targets(self, node_id: int) -> tuple[int, ...]:
        """The drives a frame to ``node_id`` reaches: its own (if on the bus and addressed), or
        every drive on the bus for the broadcast id (0.6: 0x3F)."""
        offline = self._offline_until
        if node_id == BROADCAST_NODE_ID and self.profile == PROFILE_06:
            return tuple(j for j in (0, 1) if offline[j] is None)
        i = self._index.get(node_id)
        if i is None or offline[i] is not None:
            return ()
        return _ONE[i]

    def _handle(self, msg: can.Message) -> None:
        """Handle one received frame at the current tick; never raises on bad input.

        The frame is decoded once and acted on by each drive it reaches; each of them counts it
        as a frame received (what feeds its watchdog with the ``any_frame_to_node`` policy, as
        ODrive's firmware feeds it before it looks at the command), malformed frames and
        unknown commands included; drive->host frames (our own echoes) are not frames to it.
        """
        stats = self.stats
        if msg.is_extended_id or msg.is_error_frame:
            stats.frames_ignored += 1
            return
        targets = self._targets(msg.arbitration_id >> 5)
        if not targets:  # no such node, or rebooting
            stats.frames_ignored += 1
            return
        tick = self._tick
        if ((msg.arbitration_id & 0x1F) == self._input_vel_cmd_id and len(msg.data) == 8
                and not (msg.is_remote_frame or msg.is_fd)):  # the setpoint of every cycle: the short path
            try:
                vel, torque_ff = self._input_vel_decode(msg.data)
            except DecodeError:
                pass  # refused: the general path counts it
            else:
                stats.frames_rx += 1
                self._hook_rx(msg)
                for i in targets:  # what _for_drive does with a Set_Input_Vel
                    self.drives[i].frame_received(tick, is_setpoint=self._input_vel(i, vel, torque_ff))
                return
        try:
            dec = self.codec.decode(msg)
        except DecodeError:
            self._not_decoded(msg, True, targets, tick)
            return
        if dec is None:
            self._not_decoded(msg, False, targets, tick)
            return
        if not dec.is_request and dec.cmd not in self.codec.host_commands:
            stats.frames_ignored += 1  # a drive->host frame: our own echo, or a node with our id
            return
        if dec.cmd is Cmd.ADDRESS and not dec.is_request and self._own_address(dec):
            stats.frames_ignored += 1  # a drive's own Address answer, looped back by the bus
            return
        stats.frames_rx += 1
        self._hook_rx(msg)
        if dec.cmd is Cmd.RX_SDO:
            self._sdo_frame_len = len(msg.data)
        for i in targets:
            self._for_drive(i, dec, tick)

    def _not_decoded(self, msg: can.Message, rejected: bool, targets: tuple[int, ...], tick: int) -> None:
        """A frame to the drives that is malformed (``rejected``: a length, a value or an RTR they do
        not take) or of a command this profile does not know: counted, dropped, still a frame to them."""
        stats = self.stats
        stats.frames_rx += 1
        if rejected:
            stats.frames_rejected += 1
        else:
            stats.frames_ignored += 1
        for i in targets:
            self.drives[i].frame_received(tick, is_setpoint=False)
        self._hook_rx(msg)

    def _for_drive(self, i: int, dec: Decoded, tick: int) -> None:
        """What drive ``i`` does with a decoded host frame."""
        drive = self.drives[i]
        cmd = dec.cmd
        if cmd in _SETPOINTS:
            accepted = self._setpoint(i, dec)
            drive.frame_received(tick, is_setpoint=accepted)
            return
        drive.frame_received(tick, is_setpoint=False)
        if dec.is_request:
            self._answer(i, cmd)
        elif not self._command(i, dec):
            self.stats.frames_ignored += 1

    def _own_address(self, dec: Decoded) -> bool:
        """An Address frame that says what one of our drives is (node id and serial number)."""
        pair = (int(dec.values["node_id"]), int(dec.values["serial_number"]))
        return any(pair == (self.node_ids[j], self.serial_numbers[j]) for j in (0, 1))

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
        """Reboot (0.6: with its action, and only from IDLE, as ODrive's DBC says; 0.5.6: at once,
        the whole board)."""
        action = int(dec.values.get("action", REBOOT))
        if action == ENTER_DFU:
            return False  # no bootloader here
        if self.profile == PROFILE_06 and not self._idle(i):
            return False
        for j in (i,) if self.profile == PROFILE_06 else (0, 1):  # 0.5.6: the whole board
            self._reboot(j, action)
        return True

    def _rx_sdo(self, i: int, dec: Decoded) -> bool:
        self._sdo(i, dec)
        return True

    def _address(self, i: int, dec: Decoded) -> bool:
        """Address from the host (0.6): the drive with that serial number (0: any) takes the node id;
        another drive on that node id leaves it (unaddressed, 0x3F); any other ignores it."""
        node_id, serial = int(dec.values["node_id"]), int(dec.values["serial_number"])
        if node_id > BROADCAST_NODE_ID:
            return False
        if serial in (0, self.serial_numbers[i]):
            return self._set_setting(i, sdo.NODE_ID, node_id)
        if self.node_ids[i] == node_id:
            return self._set_setting(i, sdo.NODE_ID, BROADCAST_NODE_ID)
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
    Cmd.ADDRESS: ODriveCommands._address,
}
