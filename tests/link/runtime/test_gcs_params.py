"""Parameter changes built beside the loop: one build at a time, the newest sections, a gap between builds."""

from __future__ import annotations

import time
from dataclasses import replace

from firmware_model.controller_api import held_reference
from link.runtime.gcs_params import BUILD_GAP_S, ParameterSwitch
from link.runtime.offcycle import OffCycle
from link.runtime.parts import build_loop, load_reference
from link.runtime.runtime_config import load_config


def _wait_done(switch: ParameterSwitch, now_s: float) -> tuple[int, object]:
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        done = switch.poll(now_s)
        if done is not None:
            return done
        time.sleep(0.005)
    raise AssertionError("the build never finished")


def test_a_flood_of_changes_makes_one_build_then_the_newest_after_the_gap() -> None:
    config = load_config(None, [])
    loop = build_loop(config, load_reference(config))
    off = OffCycle(background=True)
    try:
        switch = ParameterSwitch(loop, off)
        sections = {"controller": config.controller}
        for generation in range(1, 11):  # ten writes in 10 ms of loop time
            newest = {"controller": replace(config.controller, pole_comp_1=0.70 + generation / 1000)}
            switch.request(newest if generation == 10 else sections, generation, generation * 0.001)
        assert switch.builds == 1  # the first; the other nine wait, coalesced
        generation, _ = _wait_done(switch, 0.02)
        assert generation == 1
        assert switch.poll(0.02 + BUILD_GAP_S / 2) is None and switch.builds == 1  # within the gap
        generation, built = _wait_done(switch, 0.02 + BUILD_GAP_S)
        # One more build, of the newest sections (generation 10): two builds for ten writes.
        assert generation == 10 and switch.builds == 2 and not switch.pending
        assert loop.controller is built.controller
    finally:
        off.close()


def test_in_lockstep_every_change_is_built_at_once_without_a_gap() -> None:
    config = load_config(None, [])
    loop = build_loop(config, load_reference(config))
    switch = ParameterSwitch(loop, OffCycle(background=False))
    for generation in (1, 2, 3):
        switch.request({"controller": config.controller}, generation, 0.0)
        assert switch.poll(0.0) is not None
    assert switch.builds == 3 and switch.switched_in == 3


def test_the_loop_is_built_holding_what_its_controller_derives_from_the_reference() -> None:
    # Time scaling's rate caps are O(n) in the reference: derived when the loop is built, the first tracking
    # cycle has nothing left to derive.
    config = load_config(None, ["controller.period_s=0.01"])
    reference = load_reference(config)
    loop = build_loop(config, reference)
    held = held_reference(loop.controller)
    assert held is not None and held.reference is reference
