"""What a ground station sees of the fusion: the fused pose in LOCAL_POSITION_NED, and EKF_STATUS_REPORT.

The deployed bridge and pose source with the real loop on the exact plant,
stepped in simulated time as the runner orders a cycle; a loopback ground
station relays a companion computer's ODOMETRY (system 1, component 197) on
its own link, as a router on the companion would.
"""

from __future__ import annotations

import math
from typing import Any

from mavproxy_util import LoopbackGcs
from pymavlink.dialects.v20 import all as M  # type: ignore[import-untyped]

from firmware_model.loop import LoopInputs
from hil_sim.plants import IdealPlant
from hil_sim.run_config import load_config
from link.mavlink.mission import LocalOrigin
from link.mavlink.records import EstimatorHealth, VehicleStatus
from link.mavlink.telemetry import Telemetry
from link.runtime.gcs import GcsBridge
from link.runtime.mavlink_pose import open_pose_sources
from link.runtime.parts import build_loop, load_reference, start_pose

NAN21 = [math.nan] * 21


def _odometry(mav: Any, t_s: float, x1: float, x2: float) -> Any:
    cov = [0.0] * 21
    cov[0] = cov[6] = 1e-4
    return M.MAVLink_odometry_message(round(t_s * 1e6), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, x1, x2, 0.0,
                                      [math.nan, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cov, NAN21, 0,
                                      M.MAV_ESTIMATOR_TYPE_VIO, 100)


def test_the_ground_station_sees_the_fused_pose_and_the_estimators_health() -> None:
    gcs = LoopbackGcs()
    config = load_config(None, [f'mavlink.url="{gcs.url}"', "localisation.enabled=true", "mavlink.input_rate_hz=50",
                                "mavlink.position_rate_hz=10", "mavlink.status_rate_hz=10",
                                "localisation.blend_tau_s=0.3"])
    loop = build_loop(config, load_reference(config))
    bridge = GcsBridge.open(config, loop, wall_clock=lambda: 1.7e9, background_planning=False)
    (source,) = open_pose_sources(config, bridge)
    plant = IdealPlant(config.robot, start_pose(config, loop.reference))
    companion = M.MAVLink(None, srcSystem=1, srcComponent=197)
    try:
        for k in range(60):   # 3 s
            now = k * config.controller.period_s
            fb = plant.sense(now)
            requests = bridge.before_step(now)   # not armed: the robot stands where the odometry says
            poses = tuple(source.drain(now))
            out = loop.step(LoopInputs(now, fb, 0, bridge.gcs_heartbeat_time_s, None, requests, None, poses))
            bridge.after_step(out, fb)
            plant.act(now, out.drive_action, out.wheel_cmd_radps)
            gcs.poll()
            if gcs.peer is not None and k % 2 == 0:   # 10 Hz: the true pose, 3 cm further north
                x1, x2, _ = plant.true_pose
                gcs.send_raw(bytes(_odometry(companion, now, x1 + 0.03, x2).pack(companion)))
    finally:
        bridge.close()
        gcs.close()
    fused = loop.estimate.fusion
    assert fused is not None and fused.counts.fused >= 25 and fused.counts.rejected == 0
    # LOCAL_POSITION_NED is the pose the controller tracks: the fused one, 3 cm north of the odometry
    # (the correction blended in with tau = 0.3 s: all but (1 + 8.3) e^-8.3 = 0.2 % of it after 2.5 s).
    local = gcs.of_type("LOCAL_POSITION_NED")[-1]
    assert abs((local.x - loop.odometry.pose[0]) - 0.03) < 0.002 and abs(local.y - loop.odometry.pose[1]) < 0.002
    ekf = gcs.of_type("EKF_STATUS_REPORT")[-1]
    assert ekf.flags & M.EKF_POS_HORIZ_ABS and ekf.flags & M.EKF_POS_HORIZ_REL
    assert not ekf.flags & M.EKF_GPS_GLITCHING and 0.0 < ekf.pos_horiz_variance < 1.0
    sys_status = gcs.of_type("SYS_STATUS")[-1]
    vision = M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert sys_status.onboard_control_sensors_present & vision and sys_status.onboard_control_sensors_health & vision


def test_ekf_status_report_says_refused_and_relative_only_and_nothing_without_fusion() -> None:
    tm = Telemetry(LocalOrigin(0.0, 0.0, 0.0), (4,), (0, 0, 0))
    assert tm.ekf_status(0, VehicleStatus()) is None
    _, fields = tm.ekf_status(0, VehicleStatus(estimator=EstimatorHealth(0.3, 0.1, 2.0, False, True))) or (None, ())
    flags, _, ratio, *_ = fields
    assert flags & M.EKF_GPS_GLITCHING and not flags & M.EKF_POS_HORIZ_ABS and ratio == 2.0
    _, (present, _, health, *_) = tm.sys_status(0, VehicleStatus(estimator=EstimatorHealth(0.3, 0.1, 2.0, True,
                                                                                             True)))
    vision = M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert present & vision and not health & vision   # refusing: present, not healthy
