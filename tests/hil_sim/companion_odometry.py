"""A companion computer's pose sender, written as one would write it with pymavlink alone.

Nothing of difftrack is imported: this is what a visual-odometry or
motion-capture bridge on a companion computer does (compare ArduPilot's
"non-GPS navigation" examples). It listens where the vehicle's companion
link sends (``udpin:HOST:PORT``), waits for the vehicle's HEARTBEAT, then
sends its own heartbeat once a second and ``ODOMETRY`` at ``--rate-hz``:
position in MAV_FRAME_LOCAL_NED (x north, y east), yaw as a quaternion,
``time_usec`` on this computer's own clock (time since its boot, 1000 s
before this script started: nothing like the vehicle's clock), a 2 cm pose covariance, system 1 / component 197
(MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY). The pose is fixed (``--pose X Y
YAW``): the vehicle stands still in the test that runs this.

    python companion_odometry.py udpin:127.0.0.1:14600 --pose 0.0 0.1 0.0 --duration 6
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from pymavlink import mavutil  # type: ignore[import-untyped]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("--pose", nargs=3, type=float, required=True, metavar=("X_N", "Y_E", "YAW"))
    ap.add_argument("--rate-hz", type=float, default=10.0)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--wait", type=float, default=30.0, help="how long to wait for the vehicle's heartbeat")
    args = ap.parse_args(argv)

    conn = mavutil.mavlink_connection(args.url, source_system=1, source_component=197, dialect="ardupilotmega")
    if conn.wait_heartbeat(timeout=args.wait) is None:
        sys.stderr.write("no vehicle heartbeat\n")
        return 1
    boot = time.monotonic() - 1000.0            # this computer booted 1000 s before
    x, y, yaw = args.pose
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    pose_cov = [math.nan] * 21
    pose_cov[0] = pose_cov[6] = 0.02 ** 2       # upper triangle, row-major: x, y variances
    pose_cov[15] = pose_cov[18] = 1e-4          # roll, pitch
    pose_cov[20] = 0.02 ** 2                    # yaw variance
    vel_cov = [math.nan] * 21
    sent = 0
    end = time.monotonic() + args.duration
    next_hb = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = now + 1.0
        conn.mav.odometry_send(int((now - boot) * 1e6), mavutil.mavlink.MAV_FRAME_LOCAL_NED,
                               mavutil.mavlink.MAV_FRAME_BODY_FRD, x, y, 0.0, q,
                               0.0, 0.0, 0.0, 0.0, 0.0, 0.0, pose_cov, vel_cov, 0,
                               mavutil.mavlink.MAV_ESTIMATOR_TYPE_VIO, 100)
        sent += 1
        while conn.recv_match(blocking=False) is not None:   # keep the socket drained
            pass
        time.sleep(1.0 / args.rate_hz)
    sys.stdout.write(f"sent {sent} ODOMETRY\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
