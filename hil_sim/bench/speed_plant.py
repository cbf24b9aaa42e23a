"""What the bench's plant side costs in ``difftrack bench speed``: the bus per frame, the emulator's integration.

- :func:`bus_costs`: python-can's ``virtual`` (with and without
  ``preserve_timestamps``) against the bench's lockstep bus, per frame;
- :func:`frame_floor`: the least a frame of a cycle costs through
  python-can's ``Message`` and the lockstep bus (encode, send, receive,
  decode; and its ``can.log`` line);
- :func:`physics_per_cycle`: the least emulated physics a full-stack cycle
  needs (a setpoint pair, the wheels to each encoder event, the robot once);
- :func:`integration_accuracy`: the closed-form integration and 1 ms
  sub-steps against a 0.1 ms sub-step reference, and the emulator's time per
  cycle with each;
- :func:`physics_per_interval`: the physics alone per interval between two
  events.
"""

from __future__ import annotations

import dataclasses
import math
import random
import shutil
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import can

from firmware_model.robot_config import RobotConfig
from hil_sim.bench.speed_loops import StackTimers, full_stack_config, full_stack_loop
from hil_sim.emulator import DriveAxis
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.lockstep_bus import LockstepBus
from hil_sim.emulator.odrive.codes import AXIS_STATE_CLOSED_LOOP_CONTROL
from hil_sim.emulator.robot import RobotBody
from hil_sim.harness import RunOptions
from hil_sim.harness import run as harness_run
from link.candump import CandumpLines
from link.runtime.trace import read_trace


def bus_costs(frames: int, repeats: int) -> list[dict[str, Any]]:
    """Per frame: ``send`` on one handle and ``recv(timeout=0)`` on another, and an empty ``recv``.

    python-can's ``virtual`` as the bench's wall-time runs open it, with its
    ``preserve_timestamps`` option (the only one of its options that changes
    its cost: ``receive_own_messages`` adds a receiver, ``rx_queue_size``
    bounds the queue), and the bench's lockstep bus. Best of ``repeats``.
    """
    msg = can.Message(arbitration_id=0x009, data=bytes(range(8)), is_extended_id=False)
    rows = []
    for name, make in (("python-can virtual", lambda ch: can.Bus(interface="virtual", channel=ch)),
                       ("python-can virtual, preserve_timestamps", lambda ch: can.Bus(
                           interface="virtual", channel=ch, preserve_timestamps=True)),
                       ("LockstepBus (the bench's, lockstep only)", LockstepBus)):
        channel = f"speed-{name}"
        a, b = make(channel), make(channel)
        try:
            best_pair = best_empty = math.inf
            for _ in range(repeats):
                t0 = time.perf_counter()
                for _ in range(frames):
                    a.send(msg)
                    b.recv(timeout=0.0)
                t1 = time.perf_counter()
                for _ in range(frames):
                    b.recv(timeout=0.0)
                t2 = time.perf_counter()
                best_pair = min(best_pair, (t1 - t0) / frames)
                best_empty = min(best_empty, (t2 - t1) / frames)
        finally:
            a.shutdown()
            b.shutdown()
        rows.append({"bus": name, "send_recv_us": best_pair * 1e6, "recv_empty_us": best_empty * 1e6})
    return rows


_F32X2 = struct.Struct("<ff")


def frame_floor(frames: int, repeats: int) -> dict[str, float]:
    """The least one frame of a cycle costs through python-can's ``Message`` and the lockstep bus (us, best
    of ``repeats``).

    ``frame_us``: two float32 packed into a fresh :class:`can.Message`
    (built positionally, as the codec's hot path builds it), ``send`` on one
    :class:`LockstepBus` handle, ``recv(timeout=0)`` on another, the payload
    unpacked and its values checked finite: what every encoder estimate or
    setpoint needs, and nothing else (no drive state, no counts, no
    dispatch). The frames come in pairs stamped alike, as both drives'
    encoder estimates of one tick are. ``logged_us``: the same and the frame's ``can.log`` line
    (:class:`~link.candump.CandumpLines`, kept for a batch), as the client
    logs every frame it takes or sends.
    """
    a, b = LockstepBus("speed-floor"), LockstepBus("speed-floor")
    isfinite = math.isfinite
    best = {"frame_us": math.inf, "logged_us": math.inf}
    try:
        for _ in range(repeats):
            for key in best:
                lines: list[str] = []
                candump = CandumpLines() if key == "logged_us" else None
                t0 = time.perf_counter()
                for k in range(frames):
                    data = bytearray(8)
                    _F32X2.pack_into(data, 0, 0.5 * k, 1.5)
                    a.send(can.Message(0.01 * (k // 2), 0x029, False, False, False, None, 8, data))
                    got = b.recv(timeout=0.0)
                    assert got is not None
                    pos, vel = _F32X2.unpack(got.data)
                    if not (isfinite(pos) and isfinite(vel)):
                        raise AssertionError("a finite frame came back not finite")
                    if candump is not None:
                        lines.append(candump.line(got, got.timestamp, "vcan0", True))
                best[key] = min(best[key], (time.perf_counter() - t0) / frames * 1e6)
    finally:
        a.shutdown()
        b.shutdown()
    return best


#: The integrations compared: (label, overrides). The last is the reference.
INTEGRATIONS = (
    ("exact (1 ms event grid)", ("emulator.integration=exact",)),
    ("substeps 1 ms", ("emulator.integration=substeps", "emulator.substep_s=0.001")),
    ("substeps 0.1 ms (reference)", ("emulator.integration=substeps", "emulator.substep_s=0.0001")),
)


def integration_accuracy(period_s: float, duration_s: float) -> dict[str, Any]:
    """The emulator's integrations on one lockstep run each: the true path against the reference's,
    and the emulator's time per cycle.

    Every run is the same scenario through the whole harness; the position
    differences are between the true positions of the trace rows of equal
    index (the runs have the same cycle times), over the rows both have.
    """
    tmp = Path(tempfile.mkdtemp(prefix="difftrack-speed-"))
    paths: list[list[tuple[float, float]]] = []
    rows = []
    try:
        for i, (label, overrides) in enumerate(INTEGRATIONS):
            cfg = full_stack_config(period_s, duration_s, *overrides)
            out = tmp / f"run{i}"
            harness_run(cfg, RunOptions(plant="realistic", clock="sim", out_dir=out, progress=False, plot=False))
            paths.append([(float(r["x1_m"]), float(r["x2_m"])) for r in read_trace(out / "trace.csv")])
            timers = StackTimers()
            cycles, _ = full_stack_loop(cfg, tmp / f"loop{i}", timers=timers)
            rows.append({"integration": label, "cycles": len(paths[-1]),
                         "emulator_us_per_cycle": timers.emulator_s / cycles * 1e6})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    ref = paths[-1]
    for row, p in zip(rows, paths, strict=True):
        n = min(len(p), len(ref))
        diffs = [math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(p[:n], ref[:n], strict=True)]
        row["max_position_difference_m"] = max(diffs, default=0.0)
        row["final_position_difference_m"] = diffs[-1] if diffs else 0.0
    exact, stepped = paths[0], paths[1]
    n = min(len(exact), len(stepped))
    return {"period_s": period_s, "rows": rows,
            "exact_vs_substeps_1ms_max_m": max((math.hypot(a[0] - b[0], a[1] - b[1])
                                                for a, b in zip(exact[:n], stepped[:n], strict=True)), default=0.0)}


def _closed_loop_pair(robot: RobotConfig, cfg: EmulatorConfig) -> tuple[list[DriveAxis], RobotBody]:
    """Two emulated drives in closed-loop control (fixed seeds, no watchdog) and the robot they move."""
    drives = [DriveAxis(cfg, "odrive-0.6", random.Random(i), watchdog_timeout_s=None) for i in (0, 1)]
    for d in drives:
        d.request_state(AXIS_STATE_CLOSED_LOOP_CONTROL, 0)
    return drives, RobotBody(robot, cfg, random.Random(2))


def physics_per_cycle(period_s: float, encoder_period_s: float, cycles: int) -> dict[str, Any]:
    """The emulated physics one full-stack cycle needs at the least (us per cycle, best of 3).

    What the node does per cycle without frames, events or bookkeeping, with
    the exact integration on the bench's drives and geometry: a new setpoint
    pair, both wheels moved to each of the cycle's encoder frame events (one
    every ``encoder_period_s``: ``period_s / encoder_period_s`` intervals,
    at least one) and the robot moved once along what they did (the
    lockstep run reads the robot's pose once a cycle).
    """
    robot = full_stack_config(0.01, 1.0).robot
    cfg = dataclasses.replace(EmulatorConfig(), integration="exact", closed_loop_entry_delay_s=0.0)
    n = max(1, round(encoder_period_s / cfg.substep_s))
    intervals = max(1, round(period_s / encoder_period_s))
    scale = (2 * math.pi / 10.0, 2 * math.pi / 10.0)
    best = math.inf
    for _ in range(3):
        drives, body = _closed_loop_pair(robot, cfg)
        t0 = time.perf_counter()
        for k in range(cycles):
            drives[0].set_input_vel(1.0 + 0.05 * math.sin(0.1 * k), 0.0)
            drives[1].set_input_vel(1.1 + 0.05 * math.cos(0.1 * k), 0.0)
            for _ in range(intervals):
                drives[0].advance(n)
                drives[1].advance(n)
            body.move(drives[0].take_motion(), drives[1].take_motion(), scale=scale, tau_s=cfg.vel_lag_tau_s)
        best = min(best, (time.perf_counter() - t0) / cycles)
    return {"period_s": period_s, "intervals": intervals, "us_per_cycle": best * 1e6}


#: Interval lengths between two events the physics is timed over (s).
PHYSICS_INTERVALS_S = (0.01, 0.05, 0.2)


def physics_per_interval(intervals: int) -> list[dict[str, Any]]:
    """The emulator's physics alone: a new setpoint pair, then both wheels and the robot moved to the
    next event, per interval length and integration (us per interval, best of 3).

    What the node does between two events, without frames: the wheels
    (:meth:`~hil_sim.emulator.wheel.Wheel.advance`) and the robot
    (:meth:`~hil_sim.emulator.robot.RobotBody.move`, or with ``substeps``
    ``run`` and ``RobotBody.run``), on the bench's drives and geometry.
    """
    robot = full_stack_config(0.01, 1.0).robot
    rows = []
    for integration in ("exact", "substeps"):
        cfg = dataclasses.replace(EmulatorConfig(), integration=integration, closed_loop_entry_delay_s=0.0)
        for length_s in PHYSICS_INTERVALS_S:
            n = round(length_s / cfg.substep_s)
            best = math.inf
            for _ in range(3):
                drives, body = _closed_loop_pair(robot, cfg)
                scale = (2 * math.pi / 10.0, 2 * math.pi / 10.0)
                t0 = time.perf_counter()
                for k in range(intervals):
                    drives[0].set_input_vel(1.0 + 0.05 * math.sin(0.1 * k), 0.0)
                    drives[1].set_input_vel(1.1 + 0.05 * math.cos(0.1 * k), 0.0)
                    if integration == "exact":
                        drives[0].advance(n)
                        drives[1].advance(n)
                        body.move(drives[0].take_motion(), drives[1].take_motion(), scale=scale,
                                  tau_s=cfg.vel_lag_tau_s)
                    else:
                        body.run(drives[0].run(n), drives[1].run(n), cfg.substep_s, scale=scale)
                best = min(best, (time.perf_counter() - t0) / intervals)
            rows.append({"integration": integration, "interval_s": length_s, "substeps": n,
                         "us_per_interval": best * 1e6})
    return rows
