"""What an emulated ODrive keeps in its configuration, how SDO reads and writes it, and its reboot.

:class:`DriveSettings` is the part of an ODrive's configuration that
CANSimple 0.6 can reach by SDO and that the emulator puts in force: node id,
watchdog, the cyclic message rates, one row each of :data:`ENDPOINTS` (an
endpoint's path -> how it is read and written). The node keeps three copies
per drive, as a drive does: the *factory* settings (from ``[emulator]``),
the *saved* ones (``save_configuration``; a reboot loads them) and the
*live* ones (what SDO writes change, lost at a reboot unless saved); the
same three of every endpoint the emulator only stores
(:class:`~hil_sim.emulator.odrive.endpoint_store.EndpointStore`), and the
saved axis configuration (velocity and current limits, modes).

:class:`ODriveEndpoints` is the node's layer that answers RxSdo for every
endpoint of the drive's table (:mod:`link.odrive.sdo`; ODrive's
``flat_endpoints.json`` when ``[emulator] endpoints_path`` gives it): a
modelled one acts on the model
(:mod:`~hil_sim.emulator.odrive.endpoint_model`), any other is stored;
it puts live settings in force and reboots a drive.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.odrive.codes import AXIS_STATE_IDLE, PROFILE_06
from hil_sim.emulator.odrive.endpoint_model import FUNCTIONS, MODELLED
from hil_sim.emulator.odrive.endpoint_store import EndpointStore, decode_value, pack_outputs, stored_value_u32
from hil_sim.emulator.odrive.telemetry import ODriveTelemetry, period_ticks
from link.odrive import Cmd, Decoded, sdo
from link.odrive.protocol import BROADCAST_NODE_ID

__all__ = ["ENDPOINTS", "ERASE_CONFIGURATION", "ENTER_DFU", "REBOOT", "SAVE_CONFIGURATION", "SDO_WRITE_CONFIRM_FW",
           "DriveSettings", "ODriveEndpoints"]

#: Reboot actions (0.6 Reboot's byte; 0.5.6 has only a plain reboot).
REBOOT, SAVE_CONFIGURATION, ERASE_CONFIGURATION, ENTER_DFU = 0, 1, 2, 3

#: Firmware from which a drive confirms an SDO write with a TxSdo (ODriveResources' example).
SDO_WRITE_CONFIRM_FW = (0, 6, 11)


@dataclass(slots=True)
class DriveSettings:
    """One drive's configuration as SDO sees it (periods in s, ``None`` = message off)."""

    node_id: int
    watchdog_enabled: bool
    watchdog_timeout_s: float
    heartbeat_period_s: float | None
    encoder_period_s: float | None
    bus_voltage_period_s: float | None = None
    error_period_s: float | None = None

    @classmethod
    def factory(cls, cfg: EmulatorConfig, node_id: int) -> DriveSettings:
        """The settings a drive starts with."""
        return cls(node_id, cfg.watchdog_enabled, cfg.watchdog_timeout_s, cfg.heartbeat_period_s,
                   cfg.encoder_period_s, cfg.bus_voltage_period_s, cfg.error_period_s)

    @property
    def periods_s(self) -> tuple[float | None, float | None, float | None, float | None]:
        """The cyclic periods, in the node's order: heartbeat, encoder, bus voltage, error."""
        return (self.heartbeat_period_s, self.encoder_period_s, self.bus_voltage_period_s, self.error_period_s)

    def copy(self) -> DriveSettings:
        """An independent copy."""
        return dataclasses.replace(self)

    @property
    def watchdog_s(self) -> float | None:
        """The watchdog timeout in force, ``None`` when it is off."""
        return self.watchdog_timeout_s if self.watchdog_enabled else None

    def get(self, path: str) -> sdo.Value | None:
        """The value of endpoint ``path``, ``None`` for one not modelled here."""
        endpoint = ENDPOINTS.get(path)
        return None if endpoint is None else endpoint[0](self)

    def set(self, path: str, value: sdo.Value) -> bool:
        """Write endpoint ``path``; False when it is not modelled or the value is refused
        (a node id above 63, a negative or non-finite timeout); the setting is then unchanged."""
        endpoint = ENDPOINTS.get(path)
        return endpoint is not None and endpoint[1](self, value)


def _ms(period_s: float | None) -> int:
    return 0 if period_s is None else round(period_s * 1000.0)


def _period(ms: int) -> float | None:
    return None if ms <= 0 else ms / 1000.0


def _set_watchdog_enable(st: DriveSettings, value: sdo.Value) -> bool:
    st.watchdog_enabled = bool(value)
    return True


def _set_watchdog_timeout(st: DriveSettings, value: sdo.Value) -> bool:
    if not (math.isfinite(float(value)) and float(value) > 0.0):
        return False
    st.watchdog_timeout_s = float(value)
    return True


def _set_node_id(st: DriveSettings, value: sdo.Value) -> bool:
    if not 0 <= int(value) <= 63:
        return False
    st.node_id = int(value)
    return True


def _set_heartbeat_rate(st: DriveSettings, value: sdo.Value) -> bool:
    st.heartbeat_period_s = _period(int(value))
    return True


def _set_encoder_rate(st: DriveSettings, value: sdo.Value) -> bool:
    st.encoder_period_s = _period(int(value))
    return True


def _set_bus_voltage_rate(st: DriveSettings, value: sdo.Value) -> bool:
    st.bus_voltage_period_s = _period(int(value))
    return True


def _set_error_rate(st: DriveSettings, value: sdo.Value) -> bool:
    st.error_period_s = _period(int(value))
    return True


#: The endpoints modelled: path -> (read, write); a write returns False when it refuses the value.
ENDPOINTS: dict[str, tuple[Callable[[DriveSettings], sdo.Value], Callable[[DriveSettings, sdo.Value], bool]]] = {
    sdo.WATCHDOG_ENABLE: (lambda st: st.watchdog_enabled, _set_watchdog_enable),
    sdo.WATCHDOG_TIMEOUT: (lambda st: st.watchdog_timeout_s, _set_watchdog_timeout),
    sdo.NODE_ID: (lambda st: st.node_id, _set_node_id),
    sdo.HEARTBEAT_RATE_MS: (lambda st: _ms(st.heartbeat_period_s), _set_heartbeat_rate),
    sdo.ENCODER_RATE_MS: (lambda st: _ms(st.encoder_period_s), _set_encoder_rate),
    "axis0.config.can.bus_voltage_msg_rate_ms": (lambda st: _ms(st.bus_voltage_period_s), _set_bus_voltage_rate),
    "axis0.config.can.error_msg_rate_ms": (lambda st: _ms(st.error_period_s), _set_error_rate),
}


class ODriveEndpoints(ODriveTelemetry):
    """The node's configuration layer: RxSdo, live settings in force, reboot (see the module docstring).

    The attributes declared here are set by
    :class:`~hil_sim.emulator.odrive.node.EmulatorNode`'s constructor.
    """

    _factory: list[DriveSettings]
    _saved: list[DriveSettings]
    _live: list[DriveSettings]
    _stores: list[list[EndpointStore]]  # per drive: factory, saved, live
    _axis_saved: list[dict[str, sdo.Value]]
    _sdo_by_id: dict[int, sdo.Endpoint]
    _reboot_ticks: int
    _last_cmd_tick: list[int | None]
    _sdo_frame_len: int
    serial_numbers: list[int]

    def _sdo(self, i: int, dec: Decoded) -> None:
        """RxSdo: read or write an endpoint of the table (modelled or stored), call a function."""
        ep = self._sdo_by_id.get(int(dec.values["endpoint_id"]))
        if ep is None:
            self.stats.sdo_unknown += 1
            return
        read = int(dec.values["opcode"]) == sdo.OPCODE_READ
        if ep.is_function:
            done = not read and self._sdo_call(i, ep)
        elif read:
            value = self._sdo_value(i, ep)
            done = value is not None
            if value is not None:
                self.stats.sdo_reads += 1
                self._send_tx_sdo(i, ep, value)
        else:
            done = self._sdo_write(i, ep, int(dec.values["value"]))
        if not done:
            self.stats.sdo_refused += 1

    def _sdo_value(self, i: int, ep: sdo.Endpoint) -> int | None:
        """The TxSdo value field of ``ep`` now (``None``: not a value this drive has)."""
        modelled = MODELLED.get(ep.path)
        if modelled is not None:
            return stored_value_u32(ep.type, modelled.read(self, i))
        store = self._stores[i][2]
        return store.read_u32(ep.endpoint_id) if ep.endpoint_id in store else None

    def _sdo_write(self, i: int, ep: sdo.Endpoint, value_u32: int) -> bool:
        """An RxSdo write: the modelled endpoint acts, another is stored; confirmed from 0.6.11."""
        modelled = MODELLED.get(ep.path)
        if modelled is not None:
            value = decode_value(ep.type, value_u32, self._sdo_frame_len)
            ok = value is not None and modelled.write is not None and modelled.write(self, i, value)
        else:
            store = self._stores[i][2]
            ok = ep.endpoint_id in store and store.write(ep.endpoint_id, value_u32, self._sdo_frame_len)
        if not ok:
            return False
        self.stats.sdo_writes += 1
        if tuple(self.cfg.fw_version) >= SDO_WRITE_CONFIRM_FW:
            value_now = self._sdo_value(i, ep)
            if value_now is not None:
                self._send_tx_sdo(i, ep, value_now)
        return True

    def _sdo_call(self, i: int, ep: sdo.Endpoint) -> bool:
        """A function called (an RxSdo write to it): the modelled act, any other does nothing; its
        outputs (zero for one not modelled) answer in a TxSdo, ``save_configuration``'s from 0.6.11."""
        call = FUNCTIONS.get(ep.path)
        outputs = call(self, i) if call is not None else tuple(0 for _ in ep.outputs)
        if outputs is None:
            return False
        self.stats.sdo_writes += 1
        confirm = ep.path != sdo.SAVE_CONFIGURATION or tuple(self.cfg.fw_version) >= SDO_WRITE_CONFIRM_FW
        if ep.outputs and confirm:
            values = (tuple(outputs) + (0,) * len(ep.outputs))[:len(ep.outputs)]
            self._send_tx_sdo(i, ep, pack_outputs(ep.outputs, values))
        return True

    def _call_reboot(self, i: int, action: int) -> tuple[sdo.Value, ...] | None:
        """``save_configuration``, ``erase_configuration``, ``reboot``: the drive restarts (0.6 reboots
        to apply a saved configuration); refused unless the axis is IDLE."""
        if not self._idle(i):
            return None
        self._reboot(i, action)
        return (True,)

    def _idle(self, i: int) -> bool:
        """Drive ``i``'s axis is IDLE (what a Reboot and the configuration functions need)."""
        return self.drives[i].state == AXIS_STATE_IDLE

    def _set_setting(self, i: int, path: str, value: sdo.Value) -> bool:
        """Write one of drive ``i``'s own settings and put it in force."""
        if not self._live[i].set(path, value):
            return False
        self._apply(i)
        return True

    def _send_tx_sdo(self, i: int, ep: sdo.Endpoint, value_u32: int) -> None:
        self._send(self.codec.encode(self.node_ids[i], Cmd.TX_SDO, {
            "reserved0": 0, "endpoint_id": ep.endpoint_id, "reserved1": 0, "value": value_u32}))

    def _apply(self, i: int) -> None:
        """Put drive ``i``'s live settings in force: watchdog, node id, cyclic rates."""
        live, tick, h = self._live[i], self._tick, self._h
        d = self.drives[i]
        if d.watchdog_timeout_s != live.watchdog_s:
            d.set_watchdog(live.watchdog_s, tick)
        self.node_ids[i] = live.node_id
        self._index = {nid: j for j, nid in reversed(list(enumerate(self.node_ids)))}  # left wins a tie
        self._unaddressed[i] = self.profile == PROFILE_06 and live.node_id == BROADCAST_NODE_ID
        for k, period_s in enumerate(live.periods_s):
            ticks = period_ticks(period_s, h)
            if ticks != self._periods[k][i]:
                self._periods[k][i] = ticks
                self._next_cyclic[k][i] = None if ticks is None else tick + ticks
                self._cyclic_rescheduled()

    def _reboot(self, i: int, action: int) -> None:
        """Restart drive ``i``: off the bus for ``reboot_duration_s``, then as after a power cycle
        with the saved configuration (``save_configuration`` first saves the live one; erase
        restores the factory one)."""
        stores = self._stores[i]
        if action == SAVE_CONFIGURATION:
            self._saved[i] = self._live[i].copy()
            stores[1] = stores[2].copy()
            self._axis_saved[i] = {path: m.read(self, i) for path, m in MODELLED.items() if m.saved}
        elif action == ERASE_CONFIGURATION:
            self._saved[i] = self._factory[i].copy()
            stores[1] = stores[0].copy()
            self._axis_saved[i] = {}
        self._live[i] = self._saved[i].copy()
        stores[2] = stores[1].copy()
        self.drives[i].reboot()
        for path, value in self._axis_saved[i].items():
            write = MODELLED[path].write
            assert write is not None
            write(self, i, value)
        self._apply(i)
        end = self._tick + self._reboot_ticks
        self._offline_until[i] = end
        for row, periods in zip(self._next_cyclic, self._periods, strict=True):
            if periods[i] is not None:
                row[i] = end  # the first frames come when it is back
        self._cyclic_rescheduled()
        self._last_cmd_tick[i] = None
        self.stats.reboots[i] += 1
