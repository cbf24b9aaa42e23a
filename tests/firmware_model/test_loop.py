"""The loop body's own contract: its input record, its constructor, the estimate phase's re-origin."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from firmware_model.controller_config import ControllerConfig
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.feedback import DriveFeedback
from firmware_model.guided import GuidedCommand
from firmware_model.latency import EstimatorConfig
from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.reference import build_reference, initial_pose
from firmware_model.robot_config import RobotConfig
from firmware_model.scenario_config import ScenarioConfig
from firmware_model.supervisor_io import CycleInputs, Mode, OperatorRequests, SupervisorInput

DRIVES = (DriveFeedback(), DriveFeedback())


def _names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def test_loop_and_supervisor_inputs_share_the_cycle_fields_declared_once_then_add_their_own() -> None:
    shared = _names(CycleInputs)
    assert shared == ["now_s", "drives", "consecutive_overruns", "gcs_heartbeat_time_s",
                      "guided_setpoint_time_s", "requests"]
    assert _names(LoopInputs) == [*shared, "guided", "external_poses", "yaw_rates"]
    assert _names(SupervisorInput) == [*shared, "commanded_radps", "guided_position_target", "pose_time_s",
                                       "pose_rejecting_since_s"]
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


# ------------------------------------------------------------------ constructor


T = 0.05
SCENARIO = ScenarioConfig(kind="line", duration_s=2.0, speed_mps=0.2, corner_radius_m=0.15)


def _loop(failsafe: FailsafeConfig, estimator: EstimatorConfig) -> FirmwareLoop:
    ref = build_reference(SCENARIO, T)
    return FirmwareLoop(RobotConfig(), ControllerConfig.as_published(period_s=T), failsafe, ref,
                        initial_pose(SCENARIO, ref), estimator_cfg=estimator, scenario_cfg=SCENARIO)


def test_estimator_and_scenario_sections_are_required_keyword_arguments() -> None:
    params = inspect.signature(FirmwareLoop).parameters
    for name in ("estimator_cfg", "scenario_cfg"):
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
        assert params[name].default is inspect.Parameter.empty


def test_missions_and_guided_targets_take_speed_and_corner_radius_from_the_scenario() -> None:
    loop = _loop(FailsafeConfig(), EstimatorConfig())
    assert (loop.cruise_speed_mps, loop.corner_radius_m) == (0.2, 0.15)
    assert loop.set_mission(((1.0, 0.0),)) is None
    # A straight 1 m mission from the start (0, 0.1) offset: about 1 m at 0.2 m/s, so
    # (ramps aside) at least 1 / 0.2 = 5 s of reference, not the 3.3 s 0.3 m/s would give.
    assert loop.reference.n_steps * T >= 1.0 / 0.2


# ------------------------------------------------------------------ re-origin threshold


def _reorigins_after_silence(silence_s: float, failsafe: FailsafeConfig, estimator: EstimatorConfig) -> int:
    """Re-origins after one fresh sample, then a sample whose heartbeat is ``silence_s`` old."""
    loop = _loop(failsafe, estimator)
    for now, hb in ((0.0, 0.0), (T, T - silence_s)):
        fb = DriveFeedback(heartbeat_time_s=hb, encoder_time_s=now, wheel_angle_rad=0.0)
        loop.step(LoopInputs(now, (fb, fb)))
    return loop.odometry_reorigins


@pytest.mark.parametrize("heartbeat_timeout_s", [None, 0.1, 0.35, 1.0])
def test_reorigin_silence_is_the_threshold_whatever_the_heartbeat_failsafe(heartbeat_timeout_s: float | None) -> None:
    # Threshold 0.2 s: a heartbeat 0.25 s old re-origins, one 0.15 s old does not, with the
    # heartbeat failsafe off or on at a smaller, equal or larger timeout.
    fs = FailsafeConfig(heartbeat_timeout_s=heartbeat_timeout_s)
    est = EstimatorConfig(reorigin_silence_s=0.2)
    assert _reorigins_after_silence(0.25, fs, est) == 1
    assert _reorigins_after_silence(0.15, fs, est) == 0


def test_default_reorigin_silence_is_the_default_heartbeat_timeout() -> None:
    # Both 0.35 s by default: the loop re-origins exactly where it did when it read the failsafe's timeout.
    assert _reorigins_after_silence(0.36, FailsafeConfig(), EstimatorConfig()) == 1
    assert _reorigins_after_silence(0.34, FailsafeConfig(), EstimatorConfig()) == 0
