"""The injected faults of a :class:`~hil_sim.emulator.cia402.emulator.Cia402Emulator` as timed actions.

:func:`schedule` turns ``[faults]`` into ``(tick, action)`` pairs in time
order; the emulator core runs each action at its tick, before the drives'
protocol events of that tick. The bus faults of ``[faults]`` are a
:class:`hil_sim.faults.FaultyBus`'s and apply unchanged. On a CiA 402 drive:

==========================  =================================================================
``[faults]`` key            on a CiA 402 drive
==========================  =================================================================
``heartbeat_stop_*``        no heartbeat during the window (PDOs and SDO go on)
``error_raise_*``           a drive fault with EMCY: the error code is ``error_raise_bits``'
                            low 16 bits (below 0x1000: 0x2310, continuous over-current); a
                            fault reset cannot clear it during the window
``frozen_encoder_*``        position and velocity actual frozen at the window's start
``silent_idle_at_s``        the drive leaves OPERATION ENABLED for SWITCH ON DISABLED with no
                            error (its enable input dropped)
``voltage_sag_*``           the DC link voltage (0x6079) is ``voltage_sag_v`` lower
``cia402_nmt_stop_*``       NMT STOPPED, as if another master stopped it (0x6007's reaction)
``cia402_reboot_*``         a reboot: off the bus, then boot-up with the stored configuration
``cia402_bus_off_*``        the node's own controller bus-off; EMCY 0x8140 on recovery
==========================  =================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from hil_sim.emulator.core import wheel_indices
from link.cia402 import profile as p
from link.cia402.profile import NmtCommand, State402

if TYPE_CHECKING:
    from hil_sim.emulator.cia402.emulator import Cia402Emulator

Action = Callable[[], None]
Events = list[tuple[int, Action]]


def _window(emu: Cia402Emulator, out: Events, start_s: float | None, duration_s: float | None,
            begin: Action, end: Action) -> None:
    if start_s is None:
        return
    out.append((emu.tick_of(start_s), begin))
    if duration_s is not None:
        out.append((emu.tick_of(start_s + duration_s), end))


def _each(emu: Cia402Emulator, wheel: str, what: Callable[[int], None]) -> Action:
    def act() -> None:
        for i in wheel_indices(wheel):
            what(i)
    return act


def _drive_faults(emu: Cia402Emulator, out: Events) -> None:
    f = emu.faults
    code = f.error_raise_bits & 0xFFFF
    if code < 0x1000:
        code = p.EMCY_CONTINUOUS_OVERCURRENT

    def raise_error(i: int) -> None:
        emu.raise_fault(i, code, persistent=True)

    def end_error(i: int) -> None:
        emu.nodes[i].drive.persistent_fault = False

    _window(emu, out, f.error_raise_start_s, f.error_raise_duration_s, _each(emu, f.error_raise_wheel, raise_error),
            _each(emu, f.error_raise_wheel, end_error))

    def mute(i: int) -> None:
        emu.nodes[i].heartbeat_muted = True

    def unmute(i: int) -> None:
        emu.nodes[i].heartbeat_muted = False

    _window(emu, out, f.heartbeat_stop_start_s, f.heartbeat_stop_duration_s, _each(emu, f.heartbeat_stop_wheel, mute),
            _each(emu, f.heartbeat_stop_wheel, unmute))

    def freeze(i: int) -> None:
        emu.nodes[i].frozen = emu.drives[i].encoder_estimates()

    def thaw(i: int) -> None:
        emu.nodes[i].frozen = None

    _window(emu, out, f.frozen_encoder_start_s, f.frozen_encoder_duration_s, _each(emu, f.frozen_encoder_wheel, freeze),
            _each(emu, f.frozen_encoder_wheel, thaw))

    def drop_out(i: int) -> None:
        emu.count("silent_idles")
        d = emu.nodes[i].drive
        if d.state in (State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE, State402.SWITCHED_ON):
            d.drop_out()

    if f.silent_idle_at_s is not None:
        out.append((emu.tick_of(f.silent_idle_at_s), _each(emu, f.silent_idle_wheel, drop_out)))


def _canopen_faults(emu: Cia402Emulator, out: Events) -> None:
    f = emu.faults

    def nmt_stop(i: int) -> None:
        emu.count("nmt_stops")
        node = emu.nodes[i]
        emu.send_frames(i, node.handle(p.NMT_COB_ID, bytes([NmtCommand.STOP, node.node_id]), False, emu.tick))

    if f.cia402_nmt_stop_at_s is not None:
        out.append((emu.tick_of(f.cia402_nmt_stop_at_s), _each(emu, f.cia402_nmt_stop_wheel, nmt_stop)))

    if f.cia402_reboot_at_s is not None:
        out.append((emu.tick_of(f.cia402_reboot_at_s), _each(emu, f.cia402_reboot_wheel, emu.reboot)))

    def bus_off(i: int) -> None:
        emu.count("bus_offs")
        emu.nodes[i].comms_lost()
        emu.set_bus_off(i, True)

    def recover(i: int) -> None:
        emu.set_bus_off(i, False)
        emu.send_frames(i, emu.nodes[i].bus_off_recovered())

    wheel = f.cia402_bus_off_wheel
    _window(emu, out, f.cia402_bus_off_start_s, f.cia402_bus_off_duration_s, _each(emu, wheel, bus_off),
            _each(emu, wheel, recover))


def schedule(emu: Cia402Emulator) -> Events:
    """Every injected fault of ``emu``'s configuration, in time order (stable: equal ticks keep the order)."""
    out: Events = []
    _drive_faults(emu, out)
    _canopen_faults(emu, out)
    out.sort(key=lambda e: e[0])
    return out
