"""ODrive CANSimple codec for both sides of the wire (host and drive emulator).

The project's own DBCs are compiled once per profile (:mod:`link.odrive.messages`);
the DBC is the source of truth for layouts, DLCs and the legal values of every
enumeration. Frames are python-can :class:`can.Message` objects with standard
11-bit ids ``node_id << 5 | cmd_id``, little-endian, float32 in turns and
turns/s. The names (:class:`~link.odrive.protocol.Cmd`, the enumerations, the
field names of every message) are in :mod:`link.odrive.protocol`.

API summary
-----------
``get_codec(profile="odrive-0.6") -> Codec``
    Cached: one compiled database per profile and process.
``Codec.decode(msg) -> Decoded | None``
    ``None`` for an id that is not a CANSimple message of this profile (and for
    29-bit ids). :class:`~link.errors.DecodeError` for a malformed frame: wrong
    DLC, NaN/inf float, value outside the protocol's range (enumerations,
    limits >= 0), RTR where a data frame is expected, error or CAN FD frame.
    An RTR frame (any DLC) or an empty data frame on a requestable id (the
    Get_ messages, not Heartbeat nor TxSdo; and Address) decodes as a request:
    ``Decoded(is_request=True, values={})``. A data frame is taken at any
    length the DBC's ``MinDLC``..``MaxDLC`` allow (:mod:`link.dbcgen`): a
    host->drive command at any length 0..8, as ODrive's firmware takes it (a
    4-byte Set_Axis_State, RxSdo cut after its value), the bytes not sent
    read as zero and any beyond the DLC ignored; a drive->host message at its
    DLC (TxSdo from 4 bytes).
``Decoded(node_id, cmd, values, is_request)``
    Frozen. ``cmd`` is a :class:`Cmd` (a ``str``: ``"Set_Input_Vel"``...),
    ``values`` a read-only mapping of snake_case signal names to numbers:
    ints for integer fields, floats for float32 fields (in turns, turns/s,
    Nm, A, V as the protocol defines them).
``Codec.encode(node_id, cmd, values) -> can.Message``
    Generic, through cantools; ``values`` must name every signal of ``cmd``
    (snake_case, as ``decode`` returns them). :class:`EncodeError` on a bad
    node id, unknown command, missing/extra key or illegal value.
Typed encoders (struct-packed, checked against cantools in the tests)
    host->drive: ``set_axis_state(node_id, state)``,
    ``set_controller_mode(node_id, control_mode, input_mode)``,
    ``set_input_vel(node_id, vel_turns_per_s, torque_ff_nm=0.0)`` (the hot path),
    ``set_limits(node_id, vel_limit_turns_per_s, current_limit_a)``,
    ``clear_errors(node_id, *, identify=False)`` (0.6: 1-byte payload; 0.5.6: none),
    ``estop(node_id)``, ``request(node_id, cmd)`` (RTR, DLC = reply length),
    ``set_input_pos(node_id, pos_turns, vel_ff_turns_per_s=0.0, torque_ff_nm=0.0)``,
    ``reboot(node_id, action=0)`` (0.6: the action byte; 0.5.6: no payload, action 0 only);
    RxSdo/TxSdo frames are built by :mod:`link.odrive.sdo`;
    drive->host: ``heartbeat(node_id, axis_error, axis_state, *, ...)``,
    ``encoder_estimates(node_id, pos_turns, vel_turns_per_s)`` (hot path),
    ``bus_voltage_current(node_id, bus_voltage_v, bus_current_a)``.
Fixed-layout decoders (the receive paths of every cycle)
    ``value_decoder(node_id, cmd)``: the frame's compiled decoder, a payload of
    its exact length to its checked values in DBC order (a tuple; no
    dictionary, no DBC lookup per frame): what ``decode`` does for that frame,
    without the :class:`Decoded` around it (:mod:`link.odrive.messages`).
Introspection
    ``Codec.profile``, ``Codec.database`` (the cantools database),
    ``Codec.commands`` / ``Codec.host_commands`` (frozensets of :class:`Cmd`),
    ``is_host_to_drive(cmd)``, ``frame_id(node_id, cmd)``, ``dlc(cmd)``,
    ``fields(cmd)``; :func:`~link.odrive.messages.dbc_path` for ``cantools decode`` & co.

Notes
-----
cantools has no notion of RTR, so requests are built by hand as
``can.Message(is_remote_frame=True, dlc=<reply length>)`` (the collision-safe
choice, reference section 1.6). Both firmware lines also answer an empty data
frame; :meth:`Codec.decode` reports that as a request too, so an emulator can
answer it.
"""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Mapping

import can
import cantools
from cantools.database.can import Database as CanDatabase

from link.errors import DecodeError, LinkError
from link.odrive.messages import EMPTY_VALUES, FrameSpec, ValueDecoder, check_values, decode_payload, load_profile
from link.odrive.protocol import CMD_IDS, DEFAULT_PROFILE, MAX_NODE_ID, PROFILES, Cmd, Decoded


class EncodeError(LinkError, ValueError):
    """A frame could not be encoded (bad node id, command or value)."""


#: Frames decoded through cantools kept for reuse (see :meth:`Codec.decode`).
_DECODED_KEPT = 1024

_F32X2 = struct.Struct("<ff")
_U32X2 = struct.Struct("<II")
_U32_PAD = struct.Struct("<I4x")


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class Codec:
    """CANSimple encoder/decoder for one protocol profile. Get one with :func:`get_codec`."""

    def __init__(self, profile: str = DEFAULT_PROFILE) -> None:
        self.profile: str = profile
        self.database: CanDatabase
        self.database, self._by_id = load_profile(profile)
        self.commands: frozenset[Cmd] = frozenset(e.cmd for e in self._by_id.values())
        self.host_commands: frozenset[Cmd] = frozenset(
            e.cmd for e in self._by_id.values() if e.host_to_drive)
        self._clear_errors_dlc = self._by_id[CMD_IDS[Cmd.CLEAR_ERRORS]].dlc
        self._decoded: dict[tuple[int, bytes], Decoded] = {}

    # ------------------------------------------------------------------ lookup
    def _entry(self, node_id: int, cmd: Cmd | str) -> FrameSpec:
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 0 <= node_id <= MAX_NODE_ID:
            raise EncodeError(f"node_id must be an int in 0..{MAX_NODE_ID}, got {node_id!r}")
        try:
            c = Cmd(cmd)
        except ValueError:
            raise EncodeError(f"unknown command {cmd!r}") from None
        entry = self._by_id.get(node_id << 5 | CMD_IDS[c])
        if entry is None or entry.cmd != c:
            raise EncodeError(f"{c} is not a message of profile {self.profile}")
        return entry

    def frame_id(self, node_id: int, cmd: Cmd | str) -> int:
        """The 11-bit id of ``cmd`` for ``node_id`` (checked against this profile)."""
        return self._entry(node_id, cmd).message.frame_id

    def dlc(self, cmd: Cmd | str) -> int:
        """Data length of ``cmd`` in this profile."""
        return self._entry(0, cmd).dlc

    def fields(self, cmd: Cmd | str) -> tuple[str, ...]:
        """snake_case signal names of ``cmd`` (the keys of ``encode``/``decode``)."""
        return tuple(snake for _, snake in self._entry(0, cmd).names)

    def value_decoder(self, node_id: int, cmd: Cmd | str) -> ValueDecoder:
        """The compiled decoder of ``cmd``'s data frame of exactly :meth:`dlc` bytes (see the module docstring).

        It raises :class:`~link.errors.DecodeError` where :meth:`decode`
        would, with the same message.

        Raises
        ------
        EncodeError
            ``cmd`` has no fixed layout (a bit field, a scaled value) or is not this profile's.
        """
        entry = self._entry(node_id, cmd)
        if entry.values is None:
            raise EncodeError(f"{entry.cmd} has no fixed layout in {self.profile}")
        return entry.values

    # ------------------------------------------------------------------ decode
    def decode(self, msg: can.Message) -> Decoded | None:
        """Decode one frame; see the module docstring for the rules.

        Raises
        ------
        DecodeError
            Malformed frame of a known id (never for an unknown id).
        """
        if msg.is_error_frame:
            raise DecodeError("error frame")
        if msg.is_extended_id:
            return None
        entry = self._by_id.get(msg.arbitration_id)
        if entry is None:
            return None
        if msg.is_fd:
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): CAN FD frame")
        if msg.is_remote_frame:
            if entry.requestable:
                return Decoded(entry.node_id, entry.cmd, EMPTY_VALUES, True)
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): remote frame where "
                              f"a data frame is expected")
        data = bytes(msg.data)
        if len(data) != entry.dlc:
            if not data and entry.requestable:
                return Decoded(entry.node_id, entry.cmd, EMPTY_VALUES, True)
            if entry.min_dlc <= len(data) <= entry.max_dlc:
                # A frame cut short (or longer than the DLC): what a drive reads of it.
                return decode_payload(entry, data[:entry.dlc].ljust(entry.dlc, b"\0"))
            raise DecodeError(f"{entry.cmd} (id {msg.arbitration_id:#05x}): DLC {len(data)}, "
                              f"expected {entry.dlc}" + (f" ({entry.min_dlc}..{entry.max_dlc} taken)"
                                                         if entry.min_dlc != entry.max_dlc else ""))
        if entry.fast is None and entry.names:
            # Bit fields (the heartbeat) go through cantools, ~10x the cost of a struct layout;
            # a drive repeats the same few payloads, and a Decoded is immutable: decode each once.
            key = (msg.arbitration_id, data)
            hit = self._decoded.get(key)
            if hit is None:
                hit = decode_payload(entry, data)
                if len(self._decoded) >= _DECODED_KEPT:
                    self._decoded.clear()
                self._decoded[key] = hit
            return hit
        return decode_payload(entry, data)

    def is_host_to_drive(self, cmd: Cmd | str) -> bool:
        """True for commands the host sends (Set_*, Estop, Clear_Errors)."""
        return self._entry(0, cmd).host_to_drive

    # ------------------------------------------------------------------ encode
    def encode(self, node_id: int, cmd: Cmd | str,
               values: Mapping[str, int | float] | None = None) -> can.Message:
        """Encode a data frame through cantools (all signals of ``cmd`` required).

        Raises
        ------
        EncodeError
            Bad node id, unknown command, missing or extra key, illegal value.
        """
        entry = self._entry(node_id, cmd)
        vals = dict(values or {})
        expected = {snake for _, snake in entry.names}
        if set(vals) != expected:
            raise EncodeError(f"{entry.cmd} needs exactly {sorted(expected)}, got {sorted(vals)}")
        for key, val in vals.items():
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise EncodeError(f"{entry.cmd}.{key} must be a number, got {val!r}")
            if key not in entry.floats and not float(val).is_integer():
                raise EncodeError(f"{entry.cmd}.{key} must be an integer, got {val!r}")
        why = check_values(entry, vals)
        if why is not None:
            raise EncodeError(why)
        try:
            data = entry.message.encode({dbc: vals[snake] for dbc, snake in entry.names},
                                        scaling=True, strict=True) if entry.names else b""
        except (cantools.database.EncodeError, OverflowError, ValueError) as exc:
            raise EncodeError(f"{entry.cmd}: {exc}") from exc
        return can.Message(arbitration_id=entry.message.frame_id, data=data,
                           is_extended_id=False)

    def request(self, node_id: int, cmd: Cmd | str) -> can.Message:
        """RTR request for a Get_ message, DLC = the reply's length."""
        entry = self._entry(node_id, cmd)
        if not entry.requestable:
            raise EncodeError(f"{entry.cmd} cannot be requested")
        return can.Message(arbitration_id=entry.message.frame_id, is_remote_frame=True,
                           dlc=entry.dlc, is_extended_id=False)

    # ---------------------------------------------------- typed, host -> drive
    @staticmethod
    def _node(node_id: int) -> int:
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 0 <= node_id <= MAX_NODE_ID:
            raise EncodeError(f"node_id must be an int in 0..{MAX_NODE_ID}, got {node_id!r}")
        return node_id << 5

    def set_input_vel(self, node_id: int, vel_turns_per_s: float,
                      torque_ff_nm: float = 0.0) -> can.Message:
        """Set_Input_Vel (0x0D): velocity setpoint and torque feed-forward."""
        return self._f32_pair(node_id, 0x0D, "Set_Input_Vel", vel_turns_per_s, torque_ff_nm)

    def _f32_pair(self, node_id: int, cmd_id: int, name: str, a: float, b: float) -> can.Message:
        """A frame of two little-endian float32 (the hot-path encoders, struct-packed)."""
        if not (math.isfinite(a) and math.isfinite(b)):
            raise EncodeError(f"{name} values must be finite, got {a!r}, {b!r}")
        data = bytearray(8)  # the Message keeps a bytearray as it is (no copy)
        try:
            _F32X2.pack_into(data, 0, a, b)
        except (OverflowError, struct.error) as exc:
            raise EncodeError(f"{name}: {exc}") from exc
        # _node's check inline for a plain int (any other type takes _node: the same answer or error).
        node = node_id << 5 if type(node_id) is int and 0 <= node_id <= MAX_NODE_ID else self._node(node_id)
        # Positional (timestamp, id, extended, remote, error, channel, dlc, data): what the keywords
        # would set, without binding them by name for every frame.
        return can.Message(0.0, node | cmd_id, False, False, False, None, 8, data)

    def set_axis_state(self, node_id: int, state: int) -> can.Message:
        """Set_Axis_State (0x07): requested AxisState."""
        entry = self._entry(node_id, Cmd.SET_AXIS_STATE)
        if state not in entry.choices["axis_requested_state"] or isinstance(state, bool):
            raise EncodeError(f"Set_Axis_State: {state!r} is not an AxisState of {self.profile}")
        return can.Message(arbitration_id=entry.message.frame_id, data=_U32_PAD.pack(state),
                           is_extended_id=False)

    def set_controller_mode(self, node_id: int, control_mode: int,
                            input_mode: int) -> can.Message:
        """Set_Controller_Mode (0x0B)."""
        entry = self._entry(node_id, Cmd.SET_CONTROLLER_MODE)
        if control_mode not in entry.choices["control_mode"] or \
                input_mode not in entry.choices["input_mode"]:
            raise EncodeError(f"Set_Controller_Mode: illegal modes {control_mode!r}, {input_mode!r}")
        return can.Message(arbitration_id=entry.message.frame_id,
                           data=_U32X2.pack(control_mode, input_mode), is_extended_id=False)

    def set_limits(self, node_id: int, vel_limit_turns_per_s: float,
                   current_limit_a: float) -> can.Message:
        """Set_Limits (0x0F): velocity limit and current limit, both >= 0."""
        if not (_finite(vel_limit_turns_per_s, current_limit_a)
                and vel_limit_turns_per_s >= 0.0 and current_limit_a >= 0.0):
            raise EncodeError(f"Set_Limits values must be finite and >= 0, got "
                              f"{vel_limit_turns_per_s!r}, {current_limit_a!r}")
        try:
            data = _F32X2.pack(vel_limit_turns_per_s, current_limit_a)
        except (OverflowError, struct.error) as exc:
            raise EncodeError(f"Set_Limits: {exc}") from exc
        return can.Message(arbitration_id=self._node(node_id) | 0x0F, data=data,
                           is_extended_id=False)

    def clear_errors(self, node_id: int, *, identify: bool = False) -> can.Message:
        """Clear_Errors (0x18): 0.6 carries the identify byte, 0.5.6 no payload."""
        if self._clear_errors_dlc == 0:
            if identify:
                raise EncodeError(f"Clear_Errors has no identify flag in {self.profile}")
            data = b""
        else:
            data = b"\x01" if identify else b"\x00"
        return can.Message(arbitration_id=self._node(node_id) | 0x18, data=data,
                           is_extended_id=False)

    def estop(self, node_id: int) -> can.Message:
        """Estop (0x02), no payload."""
        return can.Message(arbitration_id=self._node(node_id) | 0x02, data=b"",
                           is_extended_id=False)

    def set_input_pos(self, node_id: int, pos_turns: float, vel_ff_turns_per_s: float = 0.0,
                      torque_ff_nm: float = 0.0) -> can.Message:
        """Set_Input_Pos (0x0C): position setpoint, feed-forwards in steps of 0.001."""
        return self.encode(node_id, Cmd.SET_INPUT_POS, {
            "input_pos": pos_turns, "vel_ff": vel_ff_turns_per_s, "torque_ff": torque_ff_nm})

    def reboot(self, node_id: int, action: int = 0) -> can.Message:
        """Reboot (0x16). 0.6: ``action`` 0 reboot, 1 save_configuration, 2
        erase_configuration, 3 enter DFU; 0.5.6 has no payload (action 0 only)."""
        if self.dlc(Cmd.REBOOT) == 0:
            if action != 0:
                raise EncodeError(f"Reboot has no action byte in {self.profile}")
            return self.encode(node_id, Cmd.REBOOT, {})
        return self.encode(node_id, Cmd.REBOOT, {"action": action})

    # ---------------------------------------------------- typed, drive -> host
    def encoder_estimates(self, node_id: int, pos_turns: float,
                          vel_turns_per_s: float) -> can.Message:
        """Get_Encoder_Estimates (0x09) reply / cyclic frame."""
        return self._f32_pair(node_id, 0x09, "Get_Encoder_Estimates", pos_turns, vel_turns_per_s)

    def bus_voltage_current(self, node_id: int, bus_voltage_v: float,
                            bus_current_a: float) -> can.Message:
        """Get_Bus_Voltage_Current (0x17) reply / cyclic frame."""
        return self.encode(node_id, Cmd.GET_BUS_VOLTAGE_CURRENT,
                           {"bus_voltage": bus_voltage_v, "bus_current": bus_current_a})

    def heartbeat(self, node_id: int, axis_error: int, axis_state: int, *,
                  procedure_result: int = 0, trajectory_done: bool = False,
                  motor_error_flag: bool = False, encoder_error_flag: bool = False,
                  controller_error_flag: bool = False) -> can.Message:
        """Heartbeat (0x01). ``procedure_result`` is 0.6 only; the three error
        flags are 0.5.6 only (a non-default value for the other profile raises)."""
        values: dict[str, int | float] = {"axis_error": axis_error, "axis_state": axis_state,
                                          "trajectory_done_flag": int(trajectory_done)}
        if self.profile == "odrive-0.6":
            if motor_error_flag or encoder_error_flag or controller_error_flag:
                raise EncodeError("the 0.6 heartbeat has no error flags")
            values["procedure_result"] = procedure_result
        else:
            if procedure_result:
                raise EncodeError("the 0.5.6 heartbeat has no procedure_result")
            values.update(motor_error_flag=int(motor_error_flag),
                          encoder_error_flag=int(encoder_error_flag),
                          controller_error_flag=int(controller_error_flag))
        return self.encode(node_id, Cmd.HEARTBEAT, values)


_CODECS: dict[str, Codec] = {}
_CODECS_LOCK = threading.Lock()


def get_codec(profile: str = DEFAULT_PROFILE) -> Codec:
    """The process-wide :class:`Codec` of ``profile`` (the DBC is compiled once)."""
    codec = _CODECS.get(profile)
    if codec is not None:
        return codec
    if profile not in PROFILES:
        raise LinkError(f"unknown CANSimple profile {profile!r} (known: {', '.join(PROFILES)})")
    with _CODECS_LOCK:  # an emulator thread and the loop may ask at the same time
        if profile not in _CODECS:
            _CODECS[profile] = Codec(profile)
        return _CODECS[profile]
