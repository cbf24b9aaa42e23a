"""The loop body's own contract: its input record, its constructor, the estimate phase's re-origin."""

from __future__ import annotations

import dataclasses

from firmware_model.feedback import DriveFeedback
from firmware_model.loop import GuidedCommand, LoopInputs
from firmware_model.supervisor import CycleInputs, Mode, OperatorRequests, SupervisorInput

DRIVES = (DriveFeedback(), DriveFeedback())


def _names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def test_loop_and_supervisor_inputs_share_the_cycle_fields_declared_once_then_add_one_each() -> None:
    shared = _names(CycleInputs)
    assert shared == ["now_s", "drives", "consecutive_overruns", "gcs_heartbeat_time_s",
                      "guided_setpoint_time_s", "requests"]
    assert _names(LoopInputs) == [*shared, "guided"]
    assert _names(SupervisorInput) == [*shared, "commanded_radps"]
    assert issubclass(LoopInputs, CycleInputs) and issubclass(SupervisorInput, CycleInputs)


def test_loop_inputs_construct_positionally_as_before_and_replace_keeps_the_rest() -> None:
    req = OperatorRequests(arm=True, mode=Mode.AUTO)
    guided = GuidedCommand(speed_mps=0.1)
    inp = LoopInputs(1.0, DRIVES, 2, 0.9, 0.8, req, guided)
    assert (inp.now_s, inp.consecutive_overruns, inp.gcs_heartbeat_time_s, inp.guided_setpoint_time_s,
            inp.requests, inp.guided) == (1.0, 2, 0.9, 0.8, req, guided)
    later = dataclasses.replace(inp, gcs_heartbeat_time_s=1.0)
    assert later.gcs_heartbeat_time_s == 1.0 and later.guided is guided and later.requests is req
    bare = LoopInputs(0.0, DRIVES)
    assert (bare.consecutive_overruns, bare.requests, bare.guided) == (0, OperatorRequests(), None)
