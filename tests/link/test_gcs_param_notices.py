"""The console's parameter lines: one per parameter and switch-in, however many writes it took; the log keeps each.

A station writing a gain back and forth hundreds of times a second (a
flood) made one console line per write, written and flushed in the cycle
that switched the new parts in (about 160 in one cycle at 500 writes/s).
"""

from __future__ import annotations

import time

from gcs_rig import Rig
from pymavlink.dialects.v20 import all as M


def _set(rig: Rig, value: float) -> None:
    rig.gcs.send(M.MAVLink_param_set_message(1, 1, b"CTL_POLE_C1", value, M.MAV_PARAM_TYPE_REAL32))


def test_writes_taken_by_one_switch_in_are_one_console_line_and_each_is_in_the_log() -> None:
    rig = Rig("controller.period_s=0.01", background_planning=True)
    lines: list[str] = []
    rig.bridge.on_notice = lambda _t, text, _warning: lines.append(text)
    try:
        rig.step(5)
        writes = 20  # 0.7 -> 0.707 -> 0.7 ... : the last write sets 0.7 again (an even number)
        for i in range(writes):
            _set(rig, 0.707 if i % 2 == 0 else 0.7)
        deadline = time.monotonic() + 30.0
        while len(rig.bridge.parameter_log) < writes and time.monotonic() < deadline:
            rig.step(1)
            time.sleep(0.002)  # the builds run beside the loop
        said = [line for line in lines if line.startswith("parameter CTL_POLE_C1")]
        assert len(rig.bridge.parameter_log) == writes  # every write, in the report's log
        # Fewer lines than writes (several writes per switch-in), each naming the writes it took.
        counts = [int(line.split("the last of ")[1].split()[0]) if "the last of" in line else 1 for line in said]
        assert sum(counts) == writes and len(said) < writes
        assert said[-1].split(" -> ")[1].split(" ")[0] == "0.7"  # the value in effect at the end
    finally:
        rig.close()
