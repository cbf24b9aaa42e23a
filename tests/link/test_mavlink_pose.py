"""External poses over MAVLink: ODOMETRY and VISION_POSITION_ESTIMATE decoded as ArduPilot takes them.

Every message here is encoded by pymavlink, as a companion computer's would
be, and decoded by the deployed path: a link's parser and filter, then
link.mavlink.pose_handlers, then link.runtime.mavlink_pose on the robot's
clock.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from memory_transport import MemoryTransport
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from firmware_model.controller_config import ControllerConfig
from firmware_model.failsafe_config import FailsafeConfig
from firmware_model.fusion.frames import SourcePose
from firmware_model.robot_config import RobotConfig
from link.mavlink import MavlinkConfig, MavlinkEndpoint, ParameterTable, VehicleStatus
from link.mavlink.companion import CompanionLink
from link.mavlink.signing import signing_timestamp
from link.runtime.mavlink_pose import EndpointFeed, MavlinkPoseSource

M = mavlink2
NAN21 = [math.nan] * 21
KEY = bytes(range(1, 33))
WALL0 = 1.7e9
SECTIONS = {"controller": ControllerConfig(), "robot": RobotConfig(), "failsafe": FailsafeConfig()}


def _sender(system: int = 1, component: int = 197, key: bytes | None = None) -> Any:
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp(WALL0)
    return mav


def _yaw_q(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _odometry(mav: Any, *, t_us: int = 1_000_000, frame: int = M.MAV_FRAME_LOCAL_NED, x: float = 1.0,
              y: float = 2.0, q: list[float] | None = None, cov: list[float] | None = None, reset: int = 0,
              quality: int = 100) -> bytes:
    return bytes(mav.odometry_encode(
        t_us, frame, M.MAV_FRAME_BODY_FRD, x, y, 0.0, q if q is not None else _yaw_q(0.3), 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, cov if cov is not None else NAN21, NAN21, reset, M.MAV_ESTIMATOR_TYPE_VIO, quality,
    ).pack(mav))


def _link(cfg: MavlinkConfig | None = None) -> tuple[CompanionLink, MemoryTransport]:
    transport = MemoryTransport()
    return CompanionLink(cfg or MavlinkConfig(), transport=transport, wall_clock=lambda: WALL0), transport


def test_odometry_in_ned_is_the_papers_frame_with_its_covariance_and_stamp() -> None:
    link, transport = _link()
    cov = [0.0] * 21
    cov[0], cov[1], cov[6], cov[20] = 4e-4, 1e-5, 9e-4, 1e-3
    transport.inbox.append(_odometry(_sender(), cov=cov, reset=3, quality=80))
    (pose,) = link.poll(5.0)
    assert (pose.x1_m, pose.x2_m) == (1.0, 2.0) and pose.theta_rad == pytest.approx(0.3, abs=1e-6)
    assert (pose.var_x1_m2, pose.cov_x1x2_m2, pose.var_x2_m2, pose.var_theta_rad2) == pytest.approx(
        (4e-4, 1e-5, 9e-4, 1e-3))
    assert (pose.time_usec, pose.reset_counter, pose.quality, pose.source, pose.received_s) == (
        1_000_000, 3, 80, (1, 197), 5.0)


@pytest.mark.parametrize(("frame", "expected"), [
    (M.MAV_FRAME_LOCAL_FRD, (1.0, 2.0, 0.3)),               # ArduPilot's frame: NED's axes
    (M.MAV_FRAME_LOCAL_ENU, (2.0, 1.0, math.pi / 2 - 0.3)),  # x east, y north, yaw from east to north
    (M.MAV_FRAME_LOCAL_FLU, (1.0, -2.0, -0.3)),              # y left, yaw to the left
])
def test_odometry_frames_map_to_north_east_and_a_heading_from_north_towards_east(
        frame: int, expected: tuple[float, float, float]) -> None:
    link, transport = _link()
    transport.inbox.append(_odometry(_sender(), frame=frame))
    (pose,) = link.poll(0.0)
    assert (pose.x1_m, pose.x2_m, pose.theta_rad) == pytest.approx(expected, abs=1e-6)


def test_refused_poses_are_counted_by_reason_and_never_passed_on() -> None:
    link, transport = _link(MavlinkConfig(pose_min_quality=50))
    transport.inbox.extend([
        _odometry(_sender(component=191)),                          # another component
        _odometry(_sender(system=7)),                               # another system
        _odometry(_sender(), frame=M.MAV_FRAME_BODY_FRD),           # not an earth-fixed frame
        _odometry(_sender(), quality=-1),                           # the odometry failed
        _odometry(_sender(), quality=20),                           # below the floor
        _odometry(_sender(), q=[0.0, 0.0, 0.0, 0.0]),               # no rotation
        _odometry(_sender(), x=math.inf),
    ])
    assert link.poll(0.0) == []
    c = link.report()
    assert (c["pose_refused_source"], c["pose_refused_frame"], c["pose_refused_quality"],
            c["pose_refused_invalid"]) == (2, 1, 2, 2)


def test_unknown_heading_and_covariance_are_none_and_nan() -> None:
    link, transport = _link()
    transport.inbox.append(_odometry(_sender(), q=[math.nan, 0.0, 0.0, 0.0]))
    (pose,) = link.poll(0.0)
    assert pose.theta_rad is None and math.isnan(pose.var_x1_m2) and math.isnan(pose.var_theta_rad2)


def test_vision_position_estimate_is_ned_with_its_yaw_and_reset_counter() -> None:
    link, transport = _link(MavlinkConfig(pose_component_id=None))
    mav = _sender(component=191)
    transport.inbox.append(bytes(mav.vision_position_estimate_encode(
        2_000_000, 3.0, -1.0, 0.0, 0.0, 0.0, 1.2, [0.01] + [0.0] * 20, 5).pack(mav)))
    (pose,) = link.poll(1.0)
    assert (pose.x1_m, pose.x2_m, pose.reset_counter) == (3.0, -1.0, 5)
    assert pose.theta_rad == pytest.approx(1.2) and pose.var_x1_m2 == pytest.approx(0.01)


def test_with_signing_on_an_unsigned_pose_is_dropped_and_a_signed_one_taken(tmp_path: Any) -> None:
    key_path = tmp_path / "key"
    key_path.write_bytes(KEY)
    link, transport = _link(MavlinkConfig(signing_key_path=str(key_path)))
    transport.inbox.extend([_odometry(_sender()), _odometry(_sender(key=KEY))])
    (pose,) = link.poll(0.0)
    assert pose.x1_m == 1.0 and link.report()["signing_rejected"] == 1


def test_the_companion_link_announces_the_vehicle_once_a_second() -> None:
    link, transport = _link()
    for k in range(25):
        link.poll(k * 0.1)
    parser = M.MAVLink(None)
    beats = [m for buf in transport.outbox for m in parser.parse_buffer(buf) or [] if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 3 and all(b.type == M.MAV_TYPE_GROUND_ROVER for b in beats)   # at 0, 1 and 2 s


def test_the_ground_station_link_keeps_poses_only_for_a_pose_source() -> None:
    def endpoint(poses: bool) -> tuple[MavlinkEndpoint, MemoryTransport]:
        transport = MemoryTransport()
        return MavlinkEndpoint(MavlinkConfig(), ParameterTable.from_sections(SECTIONS), transport=transport,
                               poses=poses, wall_clock=lambda: WALL0), transport
    kept, t_kept = endpoint(True)
    unused, t_unused = endpoint(False)
    for e, t in ((kept, t_kept), (unused, t_unused)):
        t.inbox.append(_odometry(_sender()))
        e.service(0.0, VehicleStatus())
    assert len(EndpointFeed(kept).poll(0.0)) == 1 and unused.take_poses() == []
    assert unused.counters["pose_unused"] == 1


def test_the_pose_source_puts_stamps_on_the_robots_clock_and_numbers_the_frames_after_a_reset() -> None:
    link, transport = _link(MavlinkConfig(pose_delay_s=0.01))
    source = MavlinkPoseSource(MavlinkConfig(pose_delay_s=0.01), [("companion", link)])
    mav = _sender()
    got: list[SourcePose] = []
    # The source's clock is 100 s behind the robot's; each pose takes 20..50 ms to arrive.
    for k, (lag, reset) in enumerate([(0.05, 0), (0.02, 0), (0.03, 1), (0.04, 1)]):
        t_src = 10.0 + 0.1 * k
        transport.inbox.append(_odometry(mav, t_us=round(t_src * 1e6), reset=reset))
        got += [m for m in source.drain(110.0 + 0.1 * k + lag) if isinstance(m, SourcePose)]
    # Estimated offset: the smallest arrival lag seen so far (100.05, then 100.02), less the 10 ms delay.
    assert [m.t_s for m in got] == pytest.approx([110.04, 110.11, 110.21, 110.31])
    assert [m.frame for m in got] == [None, None, 1, 1]   # the world, then the first new frame
    report = source.report()
    assert report["received"] == 4 and report["senders"]["1/197"]["resets"] == 1  # type: ignore[index]
