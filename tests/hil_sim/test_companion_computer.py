"""A companion computer's own pymavlink sender feeds ODOMETRY to the deployed ``difftrack controller``.

Three processes, as on a robot: ``difftrack emulator`` (the drives, on the
interface-local udp bus), ``difftrack controller`` with ``[localisation]``
on and its companion link (``[mavlink] companion_url``), and
``companion_odometry.py`` beside this file: a sender written with pymavlink
alone, as a visual-odometry bridge would be (nothing of difftrack imported),
on a clock of its own. The robot stands still (nobody arms it over the
ground-station link), 5 cm south of where the companion says it is: the fused
pose must move there while the wheel odometry stays put.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.wall

HERE = Path(__file__).parent
# Staleness timeouts widened as in test_controller_two_process.py: about processes working together.
COMMON = ["--set", "failsafe.encoder_timeout_s=0.5", "--set", "failsafe.heartbeat_timeout_s=1.0",
          "--set", "failsafe.max_consecutive_overruns=none"]
#: The default scenario's start (the figure-eight's first pose, 0.1 m to its left): where the emulator
#: puts the robot and where its odometry starts (firmware_model.reference.initial_pose).
START = (0.0, 0.1, math.pi / 4)
NORTH_OFFSET_M = 0.05


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_a_companion_computers_pymavlink_odometry_is_fused_by_the_deployed_controller(
        tmp_path: Path, free_udp_port: int) -> None:
    bus = f"udp:{free_udp_port}"
    companion, gcs = _free_port(), _free_port()
    emu = subprocess.Popen([sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus, "--duration", "90",
                            *COMMON], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    x, y, yaw = START[0] + NORTH_OFFSET_M, START[1], START[2]
    sender = subprocess.Popen([sys.executable, str(HERE / "companion_odometry.py"), f"udpin:127.0.0.1:{companion}",
                               "--pose", repr(x), repr(y), repr(yaw), "--duration", "60", "--wait", "60"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = tmp_path / "robot"
    try:
        ctl = subprocess.run([sys.executable, "-m", "hil_sim.cli", "controller", "--bus", bus, "--no-progress",
                              "--mavlink", f"udpout:127.0.0.1:{gcs}", "--duration", "10", "--out", str(out),
                              "--set", "localisation.enabled=true",
                              "--set", f"mavlink.companion_url='udpout:127.0.0.1:{companion}'", *COMMON],
                             capture_output=True, text=True, timeout=90)
    finally:
        for proc in (sender, emu):
            proc.send_signal(signal.SIGTERM)
        sender.communicate(timeout=20)
        emu.communicate(timeout=20)
    # Exit 3: the --duration cap ended the run (link/runtime/outcome.py), as asked.
    assert ctl.returncode == 3, ctl.stdout + ctl.stderr
    loc = json.loads((out / "report.json").read_text())["localisation"]
    # 10 Hz for most of 10 s; a loaded machine may start the sender late, so at least 2 s of it.
    assert loc["received"] >= 20 and loc["fused"] == loc["received"] and loc["rejected"] == 0, loc
    sender_counts = loc["sources"]["mavlink"]["senders"]["1/197"]
    assert sender_counts["poses"] == loc["received"] and sender_counts["stamps_missing"] == 0
    # The sender's clock started near 1000 s, the robot's is the monotonic clock: an offset was estimated.
    assert sender_counts["clock_offset_s"] != 0.0
    rows = list(csv.DictReader(open(out / "trace.csv", newline="")))
    first, last = rows[0], rows[-1]
    assert (float(first["x1_est_m"]), float(first["x2_est_m"])) == pytest.approx(START[:2])
    # The wheels did not turn: odometry stays at the start. The filter takes the 2 cm poses at once (its prior
    # is 1 cm); the controller's pose follows critically damped with blend_tau_s = 3 s, at least
    # 1 - (1 + 3/3) e^-1 = 26 % of the way after 3 s of poses: more than 0.013 m north, and no east move.
    assert (float(last["x1_odom_m"]), float(last["x2_odom_m"])) == pytest.approx(START[:2])
    assert 0.013 < float(last["x1_est_m"]) - START[0] < NORTH_OFFSET_M + 0.005
    assert abs(float(last["x2_est_m"]) - START[1]) < 0.005
    assert float(last["position_sigma_m"]) < float(first["position_sigma_m"])
