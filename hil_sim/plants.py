"""What the firmware loop drives in a run: the exact plant, or the emulator on a bus.

A plant adapter gives the harness three calls per cycle, in this order:
``sense(now_s)`` (the newest drive feedback, taken without blocking),
``act(now_s, action, wheel_cmd)`` (what the supervisor decided, sent), and
the truth for the trace (``true_pose``, ``wheel_speeds_radps``).

- :class:`IdealPlant`: the exact discrete model (6) with perfect encoders and
  drives that confirm arming at the next cycle. No bus.
- :class:`EmulatedPlant`: the firmware's CAN drive client (``link.drives``)
  on a python-can bus, and the emulated drives and robot
  (``hil_sim.emulator``) on the same bus: in lockstep (the emulator advanced
  to each cycle's time before the loop reads the bus) or in wall time (the
  emulator in a thread on the monotonic clock).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, DriveFeedback
from firmware_model.kinematics import wheels_to_body
from firmware_model.params import RobotConfig
from firmware_model.plant import exact_step
from firmware_model.supervisor import DriveAction
from hil_sim.emulator.node import EmulatorNode
from hil_sim.faults import FaultyBus
from link.bus import open_bus, parse_spec
from link.canlog import CanLogger
from link.drives import DrivePair

Pose = tuple[float, float, float]


class IdealPlant:
    """The exact model (6), inputs held over each period, perfect encoders.

    Wheel speeds follow the command at once; wheel angles are their exact
    integrals, so encoder odometry (the same model (6)) reproduces the true
    pose to rounding. Drives confirm arming with the next heartbeat.
    """

    kind = "ideal"

    def __init__(self, robot: RobotConfig, start_pose: Pose) -> None:
        self.robot = robot
        self.true_pose: Pose = start_pose
        self.wheel_speeds_radps = (0.0, 0.0)
        self._angles = [0.0, 0.0]
        self._t: float | None = None
        self._armed = False
        self._arm_request_s: float | None = None

    def sense(self, now_s: float) -> tuple[DriveFeedback, DriveFeedback]:
        """Integrate the held command up to ``now_s``; the feedback at ``now_s``."""
        if self._t is not None and now_s > self._t:
            dt = now_s - self._t
            wl, wr = self.wheel_speeds_radps
            u1, u2 = wheels_to_body(wl, wr, self.robot)
            self.true_pose = exact_step(*self.true_pose, u1, u2, dt)
            self._angles[0] += wl * dt
            self._angles[1] += wr * dt
        self._t = now_s
        state = AXIS_STATE_CLOSED_LOOP_CONTROL if self._armed else AXIS_STATE_IDLE
        fb = [DriveFeedback(heartbeat_time_s=now_s, axis_state=state, axis_error=0,
                            closed_loop_confirmed=self._armed, arm_request_time_s=self._arm_request_s,
                            encoder_time_s=now_s, wheel_angle_rad=self._angles[i],
                            wheel_speed_radps=self.wheel_speeds_radps[i],
                            bus_time_s=now_s, bus_voltage_v=24.0, bus_current_a=0.0)
              for i in (0, 1)]
        return fb[0], fb[1]

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Apply the drive action and hold the wheel command until the next cycle."""
        if action is DriveAction.REQUEST_ARM:
            self._armed, self._arm_request_s = True, now_s
        elif action in (DriveAction.DISARM, DriveAction.ESTOP):
            self._armed = False
        if not self._armed or wheel_cmd is None:
            self.wheel_speeds_radps = (0.0, 0.0) if not self._armed else self.wheel_speeds_radps
        else:
            self.wheel_speeds_radps = wheel_cmd

    def report(self) -> dict[str, object]:
        """Nothing bus-related to report."""
        return {}

    def close(self) -> None:
        """Nothing to release."""


class EmulatedPlant:
    """The drive client and the emulated robot on one python-can bus.

    Parameters
    ----------
    config
        The run configuration (robot, drives, emulator, faults sections).
    bus_spec
        A :func:`link.bus.open_bus` spec; two handles are opened on it, one
        for the firmware and one for the emulator (in-process buses only).
    start_pose
        The robot's true start pose.
    out_dir
        Where ``can.log`` (the firmware's view of the bus) is written.
    lockstep
        True: the emulator is advanced to each cycle's time by :meth:`sense`;
        False: it runs in a thread on the monotonic clock.
    clock
        The loop's time base (the scheduler's ``now_s``), for fault timing.
    """

    kind = "realistic"

    def __init__(self, config: object, bus_spec: str, start_pose: Pose, out_dir: Path, *,
                 lockstep: bool, clock: Callable[[], float]) -> None:
        from hil_sim.config import RunConfig

        assert isinstance(config, RunConfig)
        self.lockstep = lockstep
        self._ctl_raw = open_bus(bus_spec)
        try:
            self._emu_bus = open_bus(bus_spec)
        except Exception:
            self._ctl_raw.shutdown()
            raise
        self.faulty: FaultyBus | None = None
        ctl_bus: can.BusABC = self._ctl_raw
        if config.faults.bus_faults_on:
            self.faulty = FaultyBus(self._ctl_raw, config.faults, clock, config.seed)
            ctl_bus = self.faulty
        self.logger = CanLogger(out_dir / "can.log")
        # Wall time: frames stamped with their honest receive time (python-can's
        # time.time() stamps); lockstep keeps the poll's time (deterministic).
        self.drives = DrivePair(ctl_bus, config.drives, config.robot, logger=self.logger,
                                rx_clock=None if lockstep else rx_clock_for(bus_spec))
        self.emulator = EmulatorNode(self._emu_bus, config.emulator, config.drives, config.robot,
                                     config.seed, fault_cfg=config.faults, initial_pose=start_pose)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        if not lockstep:
            self._thread = threading.Thread(target=self._run_emulator, name="emulator", daemon=True)

    def start(self, t0_s: float) -> None:
        """Wall time: start the emulator thread, its time 0 at the loop's ``t0_s``."""
        self._t0 = t0_s
        if self._thread is not None and not self._thread.is_alive():
            self._thread.start()

    def wait_ready(self, timeout_s: float) -> bool:
        """Wall time: poll the bus until both drives have sent a heartbeat."""
        return wait_for_heartbeats(self.drives, timeout_s)

    def _run_emulator(self) -> None:
        self.emulator.run_realtime(self._stop, clock=lambda: time.monotonic() - self._t0)

    @property
    def true_pose(self) -> Pose:
        """The emulated robot's true pose now."""
        return self.emulator.pose

    @property
    def wheel_speeds_radps(self) -> tuple[float, float]:
        """The emulated wheels' actual speeds now."""
        return self.emulator.wheel_speeds_radps

    def sense(self, now_s: float) -> tuple[DriveFeedback, DriveFeedback]:
        """Lockstep: advance the emulator to ``now_s``; then drain the bus."""
        if self.lockstep:
            self.emulator.advance(now_s)
        self.drives.poll(now_s)
        return self.drives.snapshot()

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided: arming, setpoints, disarm, estop."""
        d = self.drives
        if action is DriveAction.REQUEST_ARM:
            d.arm(now_s)
        elif action is DriveAction.DISARM:
            d.disarm(now_s)
        elif action is DriveAction.ESTOP:
            d.estop(now_s)
        elif action is DriveAction.CLEAR_ERRORS:
            d.clear_errors(now_s)
        if wheel_cmd is not None and action is not DriveAction.DISARM and action is not DriveAction.ESTOP:
            d.command(wheel_cmd, now_s)

    def report(self) -> dict[str, object]:
        """The ``can`` counters, the emulator's figures and the injected faults."""
        out: dict[str, object] = {"can": {**self.drives.counters(),
                                          "log_records": self.logger.records_written,
                                          "log_write_errors": self.logger.write_errors},
                                  "emulator": self.emulator.summary()}
        if self.faulty is not None:
            out["faulty_bus"] = self.faulty.counts()
        return out

    def command_intervals_s(self) -> list[float]:
        """Intervals between Set_Input_Vel frames as the emulated drives received them."""
        return [x for series in self.emulator.stats.command_intervals_s for x in series]

    def watchdog_trips(self) -> int:
        """Watchdog expiries of both emulated drives."""
        return sum(d.watchdog_trips for d in self.emulator.drives)

    def close(self) -> None:
        """Stop the emulator thread, flush the log, shut both bus handles down."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.logger.close()
        for bus in (self.faulty or self._ctl_raw, self._emu_bus):
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001 - shutting down, nothing to do about it
                pass


def rx_clock_for(bus_spec: str) -> Callable[[], float] | None:
    """The clock a bus stamps received frames on, for honest receive times in wall time.

    ``time.time`` for python-can's virtual, udp_multicast and socketcan
    buses; ``None`` (frames stamped with the poll's time) for other
    interfaces, whose stamps may be on another time base.
    """
    return time.time if parse_spec(bus_spec)[0] in ("virtual", "udp_multicast", "socketcan") else None


def wait_for_heartbeats(drives: DrivePair, timeout_s: float) -> bool:
    """Poll ``drives`` on the monotonic clock until both have a heartbeat or time runs out."""
    deadline = time.monotonic() + timeout_s
    while True:
        now = time.monotonic()
        drives.poll(now)
        if all(fb.heartbeat_time_s is not None for fb in drives.snapshot()):
            return True
        if now > deadline:
            return False
        time.sleep(0.005)


class BusPlant:
    """The firmware's drive client on a bus shared with drives elsewhere: a real
    robot (``difftrack controller --bus socketcan:can0``) or an emulator in
    another process. The true pose is unknown here (NaN in the trace).
    """

    kind = "robot"
    lockstep = False

    def __init__(self, config: object, bus_spec: str, out_dir: Path, *,
                 clock: Callable[[], float]) -> None:
        from hil_sim.config import RunConfig

        assert isinstance(config, RunConfig)
        self.out_dir = out_dir
        self._ctl_raw = open_bus(bus_spec)
        self.faulty: FaultyBus | None = None
        ctl_bus: can.BusABC = self._ctl_raw
        if config.faults.bus_faults_on:
            self.faulty = FaultyBus(self._ctl_raw, config.faults, clock, config.seed)
            ctl_bus = self.faulty
        self.logger = CanLogger(out_dir / "can.log")
        self.drives = DrivePair(ctl_bus, config.drives, config.robot, logger=self.logger,
                                rx_clock=rx_clock_for(bus_spec),
                                bus_echoes=parse_spec(bus_spec)[0] == "udp_multicast")
        self.true_pose: Pose = (math.nan, math.nan, math.nan)
        self.wheel_speeds_radps = (math.nan, math.nan)

    def start(self, t0_s: float) -> None:
        """Nothing to start: the drives are already on the bus."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Poll until both drives have sent a heartbeat."""
        return wait_for_heartbeats(self.drives, timeout_s)

    sense = EmulatedPlant.sense
    act = EmulatedPlant.act

    def close(self) -> None:
        """Flush the log and release the bus."""
        self.logger.close()
        try:
            (self.faulty or self._ctl_raw).shutdown()
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def report(self) -> dict[str, object]:
        """The ``can`` counters."""
        out: dict[str, object] = {"can": {**self.drives.counters(),
                                          "log_records": self.logger.records_written,
                                          "log_write_errors": self.logger.write_errors}}
        if self.faulty is not None:
            out["faulty_bus"] = self.faulty.counts()
        return out

    def command_intervals_s(self) -> list[float] | None:
        """Not measured: no emulator on this side."""
        return None

    def watchdog_trips(self) -> int | None:
        """Not measured: no emulator on this side."""
        return None


class ProcessEmulatedPlant(BusPlant):
    """The drive client here, the emulator in another process (``difftrack emulator``).

    For buses that cross processes (``udp``, ``socketcan:...``). The true pose
    is not visible during the run: the emulator process records it on the
    monotonic clock (``truth.csv``) and :meth:`truth_at` interpolates it at the
    loop's cycle times afterwards.
    """

    kind = "realistic"

    def __init__(self, config: object, bus_spec: str, out_dir: Path, *,
                 clock: Callable[[], float]) -> None:
        import subprocess
        import sys

        from hil_sim.config import dump_toml

        cfg_path = out_dir / "run-config.toml"
        cfg_path.write_text(dump_toml(config), encoding="utf-8")  # type: ignore[arg-type]
        self._ready = out_dir / "emulator.ready"
        self._ready.unlink(missing_ok=True)
        self._summary_path = out_dir / "emulator.json"
        self._truth_path = out_dir / "truth.csv"
        self._stderr = open(out_dir / "emulator.stderr", "w", encoding="utf-8")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus_spec, "--config", str(cfg_path),
             "--log", str(out_dir / "emulator.log"), "--truth", str(self._truth_path),
             "--summary", str(self._summary_path), "--ready", str(self._ready)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr)
        try:
            super().__init__(config, bus_spec, out_dir, clock=clock)
        except Exception:
            self.proc.kill()
            self.proc.wait()
            self._stderr.close()
            raise
        self.summary: dict[str, object] = {}
        self._truth: list[list[float]] | None = None

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait for the process to be on the bus and both drives' heartbeats."""
        deadline = time.monotonic() + timeout_s
        while not self._ready.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return wait_for_heartbeats(self.drives, max(0.1, deadline - time.monotonic()))

    def close(self) -> None:
        """Stop the emulator process (SIGTERM, then kill), read its summary, release the bus."""
        import json
        import signal
        import subprocess

        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        self._stderr.close()
        self._ready.unlink(missing_ok=True)
        super().close()
        if self._summary_path.exists():
            self.summary = json.loads(self._summary_path.read_text(encoding="utf-8"))

    def truth_at(self, t_s: float) -> tuple[float, float, float, float, float]:
        """True (x1, x2, theta, wheel_left, wheel_right) at monotonic time ``t_s``, interpolated."""
        import bisect

        if self._truth is None:
            cols: list[list[float]] = [[] for _ in range(6)]
            if self._truth_path.exists():
                for line in self._truth_path.read_text(encoding="utf-8").splitlines()[1:]:
                    for c, v in zip(cols, line.split(",")):
                        c.append(float(v))
            self._truth = cols
        ts = self._truth[0]
        if not ts:
            return (math.nan,) * 5  # type: ignore[return-value]
        j = min(max(bisect.bisect_right(ts, t_s), 1), len(ts) - 1)
        if len(ts) == 1:
            return tuple(c[0] for c in self._truth[1:])  # type: ignore[return-value]
        span = ts[j] - ts[j - 1]
        f = min(max((t_s - ts[j - 1]) / span, 0.0), 1.0) if span > 0.0 else 1.0
        return tuple(c[j - 1] + f * (c[j] - c[j - 1]) for c in self._truth[1:])  # type: ignore[return-value]

    def report(self) -> dict[str, object]:
        """``can`` counters and the emulator process's summary."""
        out = super().report()
        out["emulator"] = {k: v for k, v in self.summary.items() if k != "command_intervals_s"}
        out["emulator_exit_code"] = self.proc.returncode
        return out

    def command_intervals_s(self) -> list[float] | None:
        """Set_Input_Vel intervals as the emulator process saw them."""
        series = self.summary.get("command_intervals_s", [])
        return [float(x) for s in series for x in s]  # type: ignore[union-attr]

    def watchdog_trips(self) -> int | None:
        """Watchdog expiries reported by the emulator process."""
        trips = self.summary.get("watchdog_trips", [])
        return int(sum(trips)) if isinstance(trips, list) else 0


def finite_or_nan(x: float) -> float:
    """``x`` when finite, else NaN (for the trace)."""
    return x if math.isfinite(x) else math.nan
