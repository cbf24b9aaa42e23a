"""The fault campaign's drive-family axis: its bus and drive rows again on another drive family.

The campaign's rows (:mod:`hil_sim.campaign.cases`) are written for the
default family, ODrive CANSimple; the campaign itself never asks which family
is on the bus (the plant picks it from ``[drives] protocol``). A
:class:`FamilyAxis` says how the same rows read on another family: the
``--set`` that selects it (in each row's setup, so each row is judged
against a baseline of the same family), the row overrides whose values are
the family's (the node ids a second master commands, the ids garbage keeps
off), the configuration keys of the mechanisms that bound a row (the drives'
comms watchdog is another key), and the rows only that family has.
:func:`family_cases` builds them; ``difftrack bench faults --drives`` picks
the families.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from hil_sim.campaign.cases import Case, sim_cases

__all__ = ["BUS_AND_DRIVE_ROWS", "FAMILIES", "FamilyAxis", "family_cases"]

#: The rows about the bus and the drives: what a second drive family must pass too. (The ground station,
#: the loop's overruns and the disk are the runtime's, whatever the drives.)
BUS_AND_DRIVE_ROWS = frozenset({
    "loss_1pct", "loss_5pct", "loss_20pct", "burst_0.5s", "delay_2T", "duplicate_10pct", "reorder_10pct",
    "corrupt_1pct", "garbage_1e4", "bus_off_1s", "frozen_encoder_1s", "heartbeat_stop_1s", "error_raise",
    "silent_idle", "voltage_sag", "error_frames_1000", "second_master", "duplicate_node"})


@dataclass(frozen=True, slots=True)
class FamilyAxis:
    """How the campaign's rows read on one drive family.

    Attributes
    ----------
    name, title
        ``[drives] protocol``, and what a row's title says of it.
    select
        The overrides that select the family, and what it needs set besides (put in each row's setup).
    keys
        A row's ``detect`` / ``stop_by`` key -> the key of the same mechanism on this family.
    fault, setup
        Row name -> overrides that replace those of the row's fault / setup with the same key (or are added).
    triggers
        Row name -> trigger prefixes the row also expects or allows on this family.
    own
        The rows only this family has (``own(quick)``: the quick campaign's on its shorter path).
    """

    name: str
    title: str
    select: tuple[str, ...]
    keys: Mapping[str, str]
    fault: Mapping[str, tuple[str, ...]]
    setup: Mapping[str, tuple[str, ...]]
    triggers: Mapping[str, tuple[str, ...]]
    own: Callable[[bool], list[Case]]


def _merged(base: tuple[str, ...], changes: tuple[str, ...]) -> tuple[str, ...]:
    """``base`` with each override of ``changes`` in place of the one with the same key (or added)."""
    new = {c.split("=", 1)[0]: c for c in changes}
    out = [new.pop(o.split("=", 1)[0], o) for o in base]
    return (*out, *new.values())


def _on(case: Case, axis: FamilyAxis) -> Case:
    """``case`` on ``axis``'s family: named ``name@family``, selected in its setup, its keys the family's."""
    return dataclasses.replace(
        case, name=f"{case.name}@{axis.name}", title=f"{case.title} [{axis.title}]",
        fault=_merged(case.fault, axis.fault.get(case.name, ())),
        setup=(*axis.select, *_merged(case.setup, axis.setup.get(case.name, ()))),
        triggers=(*case.triggers, *axis.triggers.get(case.name, ())),
        detect=axis.keys.get(case.detect, case.detect) if case.detect is not None else None,
        stop_by=axis.keys.get(case.stop_by, case.stop_by) if case.stop_by is not None else None)


def family_cases(axis: FamilyAxis, *, quick: bool = False) -> list[Case]:
    """The bus and drive rows of the campaign on ``axis``'s family, then its own rows."""
    shared = [_on(c, axis) for c in sim_cases(quick=quick) if c.name in BUS_AND_DRIVE_ROWS]
    own = [dataclasses.replace(c, setup=(*axis.select, *c.setup)) for c in axis.own(quick)]
    return [*shared, *own]


def _cia402_own(quick: bool) -> list[Case]:
    """What only a CANopen node does: stopped by NMT, rebooting, its own controller bus-off."""
    tf = 3.02 if quick else 8.02  # as the campaign's own rows: off the 0.1 s heartbeat grid
    return [
        Case("nmt_stop@cia402", "left drive stopped by NMT [CiA 402]", (f"faults.cia402_nmt_stop_at_s={tf:g}",),
              start_s=tf, response="stop", triggers=("drive_not_closed_loop_left", "encoder_stale_left"),
              detect="drives.heartbeat_period_s", counted=("nmt_stops", 1),
              note="its PDOs stop; enabled, it faults (0x6007); the master brings it up again, the operator "
                   "re-arms"),
        Case("node_reboot@cia402", "left drive reboots [CiA 402]", (f"faults.cia402_reboot_at_s={tf:g}",),
              start_s=tf, response="stop", triggers=("encoder_stale_left", "heartbeat_lost_left",
                                                     "drive_not_closed_loop_left"),
              detect="failsafe.encoder_timeout_s", counted=("node_reboots", 1),
              note="off the bus for the reboot, then boot-up: the master brings it up again"),
        Case("node_bus_off@cia402", "left drive's own controller bus-off 0.5 s [CiA 402]",
              (f"faults.cia402_bus_off_start_s={tf:g}", "faults.cia402_bus_off_duration_s=0.5"),
              start_s=tf, duration_s=0.5, response="stop",
              triggers=("encoder_stale_left", "heartbeat_lost_left", "drive_error_left"),
              detect="failsafe.encoder_timeout_s", counted=("bus_offs", 1),
              note="it hears and says nothing; the 0x6007 reaction faults it; EMCY 0x8140 once back"),
    ]


CIA402 = FamilyAxis(
    # The drives sample once per SYNC, one SYNC per cycle: one TPDO lost makes the loop's newest sample 2T old
    # in wall time (T in lockstep, where the drives answer within the cycle), which the default encoder
    # time-out (0.1 s = 2T) already calls stale. A CANopen robot sets it to 3T (docs/deploy.md).
    "cia402", "CiA 402", ("drives.protocol=cia402", "failsafe.encoder_timeout_s=0.15"),
    # The drives' comms watchdog is RPDO1's deadline, which the bring-up writes; the DC link voltage is read
    # by SDO every bus_voltage_request_period_s (an ODrive streams it every emulator.bus_voltage_period_s).
    # Its heartbeat period is the one the bring-up writes ([drives] heartbeat_period_s).
    keys={"emulator.watchdog_timeout_s": "cia402.rpdo_deadline_s",
          "emulator.bus_voltage_period_s": "drives.bus_voltage_request_period_s",
          "emulator.heartbeat_period_s": "drives.heartbeat_period_s"},
    # CANopen node ids are the identifier's low 7 bits (0: NMT, SYNC, TIME); the drives are nodes 1 and 2.
    fault={"garbage_1e4": ("faults.garbage_exclude_nodes=[0, 1, 2]",),
           "second_master": ("faults.foreign_setpoint_nodes=[1, 2]",)},
    setup={"voltage_sag": ("drives.bus_voltage_request_period_s=0.1",)},
    # A wheel's motion reaches the loop through three delayed frames (the RPDO that commands it, the SYNC,
    # the TPDO that answers), up to 3 x 2T = 0.3 s with every frame held back up to 2T: a commanded wheel
    # can show no motion for longer than encoder_frozen_timeout_s (0.2 s), data really stale.
    triggers={"delay_2T": ("encoder_frozen_",)},
    own=_cia402_own)

#: ``--drives`` name -> its axis (the default family, ``odrive``, is the campaign's own rows).
FAMILIES: dict[str, FamilyAxis] = {"cia402": CIA402}
