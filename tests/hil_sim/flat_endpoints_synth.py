"""Test helper: an endpoint table in ODrive's ``flat_endpoints.json`` layout, made here.

Not a test module. ODrive's own file for firmware 0.6.10 on hardware 6.2
carries no licence, so the repository does not ship it
(``link/endpoints/`` holds six of its ids as facts). The tests serve the
emulator a table made to the same shape instead: 556 endpoints with the
real file's count of each type (228 float, 140 uint32, 79 bool, 51 uint8,
9 uint16, 5 int32, 2 uint64, 2 endpoint_ref, 1 int64 and 39 functions,
some with inputs and outputs), among them, under their real paths, every
endpoint the emulator models, the rest under made-up paths; ids are
numbered as ODrive numbers them (a function's arguments take the ids after
its own). Given ``DIFFTRACK_FLAT_ENDPOINTS`` (the path of ODrive's file),
:func:`table_path` returns that file instead, so the same tests run against
the real table (see docs/emulator.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hil_sim.emulator.odrive.endpoint_model import FUNCTIONS, MODELLED

#: How many properties of each type ODrive's 0.6.10 / 6.2 file has, and how many functions.
TYPE_COUNTS = {"float": 228, "uint32": 140, "bool": 79, "uint8": 51, "uint16": 9, "int32": 5, "uint64": 2,
               "endpoint_ref": 2, "int64": 1}
FUNCTION_COUNT = 39
#: The modelled endpoints' types (as ODrive's file gives them).
MODELLED_TYPES = {
    "axis0.config.enable_watchdog": "bool", "axis0.config.watchdog_timeout": "float",
    "axis0.config.can.node_id": "uint32", "axis0.config.can.heartbeat_msg_rate_ms": "uint32",
    "axis0.config.can.encoder_msg_rate_ms": "uint32", "axis0.config.can.bus_voltage_msg_rate_ms": "uint32",
    "axis0.config.can.error_msg_rate_ms": "uint32", "axis0.controller.config.vel_limit": "float",
    "axis0.config.motor.current_soft_max": "float", "axis0.controller.config.control_mode": "uint8",
    "axis0.controller.config.input_mode": "uint8", "axis0.controller.input_vel": "float",
    "axis0.requested_state": "uint8", "vbus_voltage": "float", "ibus": "float", "serial_number": "uint64",
    "axis0.current_state": "uint8", "axis0.active_errors": "uint32", "axis0.disarm_reason": "uint32",
    "axis0.procedure_result": "uint8", "axis0.pos_estimate": "float", "axis0.vel_estimate": "float",
    "hw_version_major": "uint8", "hw_version_minor": "uint8", "hw_version_variant": "uint8",
    "fw_version_major": "uint8", "fw_version_minor": "uint8", "fw_version_revision": "uint8",
    "fw_version_unreleased": "uint8",
}
#: Functions modelled: their outputs' types.
MODELLED_FUNCTIONS = {"save_configuration": ["bool"], "erase_configuration": [], "reboot": [],
                      "clear_errors": [], "axis0.watchdog_feed": [], "enter_dfu_mode": [],
                      "enter_dfu_mode2": ["bool"]}
#: Made-up functions (inputs, outputs), cycled to fill the count.
OTHER_FUNCTIONS = [([], []), (["uint32"], ["float"]), (["float", "bool"], []), (["int32"], ["int32"]),
                   (["uint8"], ["uint64", "uint64"])]


def synthetic_table() -> dict[str, object]:
    """The table (see the module docstring), as ODrive's JSON layout."""
    assert set(MODELLED_TYPES) == set(MODELLED) and set(MODELLED_FUNCTIONS) == set(FUNCTIONS)
    left = dict(TYPE_COUNTS)
    for t in MODELLED_TYPES.values():
        left[t] -= 1
    endpoints: dict[str, dict[str, object]] = {}
    next_id = 1

    def add(path: str, entry: dict[str, object], args: int = 0) -> None:
        nonlocal next_id
        endpoints[path] = {"id": next_id, **entry}
        next_id += 1 + args

    for path, t in MODELLED_TYPES.items():
        add(path, {"type": t})
    for t, n in left.items():
        for k in range(n):
            add(f"synthetic.{t}_{k}", {"type": t})
    functions = [(p, [], outs) for p, outs in MODELLED_FUNCTIONS.items()]
    for k in range(FUNCTION_COUNT - len(functions)):
        ins, outs = OTHER_FUNCTIONS[k % len(OTHER_FUNCTIONS)]
        functions.append((f"synthetic.function_{k}", ins, outs))
    for path, ins, outs in functions:
        add(path, {"type": "function", "inputs": [{"name": f"in{j}", "type": t} for j, t in enumerate(ins)],
                   "outputs": [{"name": f"out{j}", "type": t} for j, t in enumerate(outs)]}, args=len(ins))
    return {"fw_version": "0.6.10", "hw_version": "6.2.0", "crc": 0, "endpoints": endpoints}


def table_path(tmp: Path) -> Path:
    """``DIFFTRACK_FLAT_ENDPOINTS`` when set (ODrive's own file), else the synthetic table written in ``tmp``."""
    given = os.environ.get("DIFFTRACK_FLAT_ENDPOINTS")
    if given:
        return Path(given)
    path = tmp / "flat_endpoints.json"
    path.write_text(json.dumps(synthetic_table(), indent=1), encoding="utf-8")
    return path
