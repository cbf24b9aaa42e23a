"""New sections and missions built apart from the loop, switched in at O(1) (firmware_model.switch_in)."""

from __future__ import annotations

from dataclasses import replace

from firmware_model.controller_api import held_reference, make_controller, take_over
from firmware_model.controller_config import ControllerConfig
from firmware_model.loop import FirmwareLoop
from link.runtime.parts import build_loop, load_reference
from link.runtime.runtime_config import load_config


def _loop() -> tuple[FirmwareLoop, ControllerConfig]:
    config = load_config(None, [])
    return build_loop(config, load_reference(config)), config.controller


def test_new_gains_reuse_what_the_running_controller_derived_from_the_reference() -> None:
    loop, cfg = _loop()
    loop.controller.reset(0.0, 0.0, 0.0)
    loop.controller.step(0, 0.0, 0.0, 0.0, loop.reference)  # its first step derives the rate caps
    held = held_reference(loop.controller)
    assert held is not None and held.reference is loop.reference
    gains = replace(cfg, pole_comp_1=0.71)
    built = loop.reconfiguration_job({"controller": gains})()
    # Same wheel limits and margin: the same derivation (the very object), nothing made again.
    assert built.controller is not None and held_reference(built.controller) is held


def test_new_wheel_limits_derive_again_for_the_reference_followed() -> None:
    loop, cfg = _loop()
    loop.controller.step(0, 0.0, 0.0, 0.0, loop.reference)
    held = held_reference(loop.controller)
    robot = replace(loop.robot, max_wheel_speed_radps=5.0)
    built = loop.reconfiguration_job({"robot": robot, "controller": cfg})()
    new = held_reference(built.controller) if built.controller is not None else None
    assert new is not None and new is not held and new.reference is loop.reference


def test_a_build_for_a_reference_no_longer_followed_is_not_switched_in() -> None:
    loop, cfg = _loop()
    built = loop.reconfiguration_job({"controller": replace(cfg, pole_comp_1=0.71)})()
    controller = loop.controller
    assert loop.set_mission(((1.0, 0.0), (1.0, 1.0))) is None  # a new reference meanwhile
    assert loop.switch_in(built) is False and loop.controller is controller


def test_take_over_is_refused_across_kinds_of_controller() -> None:
    loop, cfg = _loop()
    paper = make_controller(replace(cfg, local_origin=False, rejoin=False, time_scaling=False), loop.robot)
    improved = make_controller(cfg, loop.robot)
    assert type(paper) is not type(improved)
    assert take_over(improved, paper) is False and take_over(paper, improved) is False
    assert take_over(make_controller(cfg, loop.robot), improved) is True
