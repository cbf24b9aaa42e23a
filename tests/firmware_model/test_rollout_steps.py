"""The re-join rollout's written-out step gives, to the bit, what composing the firmware's functions gives.

``roll_out`` writes its step out (errors, policy, limiter in the wheels'
coordinates, the exact model (6), the score) and reads the path's frames once
for all candidates. The reference here is the step as the functions compose
it: ``path_frame`` at each clock, ``body_to_wheels``, ``WheelLimiter``,
``wheels_to_body``, ``exact_step``. Start situations: both shipped paths at
three periods, offsets from 2 cm to 3 m, headings off by up to 0.8 rad, from
rest and with the wheels turning.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator, Sequence

import pytest

from firmware_model.improvements.rejoin import path_frame
from firmware_model.improvements.rollout import (
    ALONG_WEIGHT,
    GAINS,
    HANDOVER_M,
    HANDOVER_RAD,
    best_rollout,
    path_frames,
    roll_out,
    rollout_clocks,
)
from firmware_model.kinematics import WheelLimiter, body_to_wheels, wheels_to_body
from firmware_model.plant import exact_step
from firmware_model.reference import Reference
from firmware_model.robot_config import RobotConfig
from hil_sim.run_config import load_config
from link.runtime.parts import load_reference

Pose = tuple[float, float, float]


def _composed(reference: Reference, gains: tuple[float, float, float], clocks: Sequence[float], pose: Pose,
              wheels: tuple[float, float], *, step_s: float, robot: RobotConfig, margin: float,
              steer_speed_mps: float, stop_at_handover: bool) -> tuple[list[Pose], list[tuple[float, float]],
                                                                      float, int | None]:
    kx, ky, kth = gains
    vmax, amax = robot.max_wheel_speed_radps, robot.max_wheel_accel_radps2
    lim = WheelLimiter(None if vmax is None else margin * vmax, None if amax is None else margin * amax)
    lim.reset(*wheels)
    r_wheel, half_b = robot.wheel_radius_m, 0.5 * robot.track_width_m
    w_cap = None if vmax is None else margin * vmax
    poses, commands, cost, handover, v_prev = [pose], [], 0.0, None, 0.0
    x, y, th = pose
    T = reference.period_s
    for j in range(len(clocks) - 1):
        px, py, pth, L, kappa = path_frame(reference, clocks[j])
        dx, dy = px - x, py - y
        xe, ye = math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy
        the = math.remainder(pth - th, 2.0 * math.pi)
        v = L / T * math.cos(the) + kx * xe
        w = kappa * L / T + max(L / T, steer_speed_mps) * (ky * ye + kth * math.sin(the))
        if w_cap is not None and j > 0:
            cap = max(0.0, (w_cap - abs(v_prev) / r_wheel) * r_wheel / half_b)
            w = min(max(w, -cap), cap)
        limited = lim.limit(*body_to_wheels(v, w, robot), step_s)
        v, w2 = wheels_to_body(limited.left_radps, limited.right_radps, robot)
        v_prev = v
        x, y, th = exact_step(x, y, th, v, w2, step_s)
        commands.append((v, w2))
        poses.append((x, y, th))
        qx, qy, qth, _, _ = path_frame(reference, clocks[j + 1])
        ex, ey = x - qx, y - qy
        along, lat = ex * math.cos(qth) + ey * math.sin(qth), -ex * math.sin(qth) + ey * math.cos(qth)
        cost += (lat * lat + ALONG_WEIGHT * along * along) * step_s
        if handover is not None and stop_at_handover:
            break
        if (handover is None and j >= 1 and abs(lat) < HANDOVER_M and abs(along) < HANDOVER_M
                and abs(math.remainder(th - qth, 2.0 * math.pi)) < HANDOVER_RAD):
            handover = j + 1
    return poses, commands, cost, handover


def _situations() -> Iterator[tuple[Reference, float, Pose, tuple[float, float], RobotConfig]]:
    for T in (0.01, 0.02, 0.05):
        for kind in ("figure8", "waypoints"):
            cfg = load_config(None, [f"controller.period_s={T}", f"scenario.kind={kind}"])
            reference = load_reference(cfg)
            rng = random.Random(f"{T}{kind}")
            for n in range(6):
                s0 = rng.uniform(reference.k_min, reference.k_min + 0.6 * (len(reference.thd) - 1))
                px, py, pth, _, _ = path_frame(reference, s0)
                off = rng.choice([0.02, 0.1, 0.3, 1.0, 3.0]) * rng.choice([-1.0, 1.0])
                pose = (px - off * math.sin(pth), py + off * math.cos(pth), pth + rng.uniform(-0.8, 0.8))
                wheels = (rng.uniform(-3.0, 6.0), rng.uniform(-3.0, 6.0)) if n % 2 else (0.0, 0.0)
                yield reference, s0, pose, wheels, cfg.robot


SITUATIONS = list(_situations())


@pytest.mark.parametrize("case", range(len(SITUATIONS)))
def test_a_rollout_step_is_the_composed_functions_step_to_the_bit(case: int) -> None:
    reference, s0, pose, wheels, robot = SITUATIONS[case]
    clocks = rollout_clocks(s0, s0 + 0.5, 60)
    for gains in (GAINS[0], GAINS[-1]):
        for stop in (False, True):
            kw = {"step_s": reference.period_s, "robot": robot, "margin": 0.72, "steer_speed_mps": 0.3,
                  "stop_at_handover": stop}
            got = roll_out(reference, gains, clocks, pose, wheels, **kw)  # type: ignore[arg-type]
            # The frames handed in (as the scoring shares them) or read as the rollout goes: the same.
            shared = roll_out(reference, gains, clocks, pose, wheels, frames=path_frames(reference, clocks),
                              **kw)  # type: ignore[arg-type]
            want = _composed(reference, gains, clocks, pose, wheels, **kw)  # type: ignore[arg-type]
            for r in (got, shared):
                assert (r.poses, r.commands, r.cost, r.handover) == want
                assert r.clocks == list(clocks[: len(r.poses)])


def test_the_best_rollout_is_the_least_score_of_the_candidates_each_scored_whole() -> None:
    # best_rollout stops a candidate once it is worse than the best so far; scoring every one whole (no
    # bound) and taking the first least score among those that reach the hand-over picks the same gains.
    found = 0
    for reference, s0, pose, wheels, robot in SITUATIONS:
        T = reference.period_s
        k_sc = max(1, round(0.05 / T))
        clocks = rollout_clocks(s0, s0 + 0.5, max(3, math.ceil(4.0 / (k_sc * T))), float(k_sc))
        whole = [roll_out(reference, g, clocks, pose, wheels, step_s=k_sc * T, robot=robot, margin=0.72,
                          steer_speed_mps=0.3, stop_at_handover=False) for g in GAINS]
        reached = [(r.cost, i) for i, r in enumerate(whole) if r.handover is not None]
        got = best_rollout(reference, s0, s0 + 0.5, pose, wheels, robot=robot, margin=0.72, steer_speed_mps=0.3)
        if not reached:
            assert got is None
            continue
        winner = GAINS[min(reached)[1]]
        want = roll_out(reference, winner, rollout_clocks(s0, s0 + 0.5, max(3, math.ceil(4.0 / T))), pose, wheels,
                        step_s=T, robot=robot, margin=0.72, steer_speed_mps=0.3, stop_at_handover=True)
        if want.handover is None:
            assert got is None
            continue
        found += 1
        assert got is not None and (got.poses, got.commands) == (want.poses, want.commands)
    assert found >= 5  # the situations include re-joins that succeed, not only ones no candidate finishes
