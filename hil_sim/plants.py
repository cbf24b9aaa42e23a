"""The bench's drive ports: what the robot's runner drives when there is no robot.

Each is a :class:`~link.runtime.ports.DriveIO` (the runner's door to the
drives), handed to the same :class:`~link.runtime.runner.Runner` that
``difftrack controller`` runs on a robot, and a
:class:`~hil_sim.truth.TruthSource` (where the robot really is, as of each
``sense``), which the harness records through the runner's observer hook
(:class:`~hil_sim.truth.TruthRecorder`):

- :class:`IdealPlant`: the exact discrete model (6) with perfect encoders and
  drives that confirm arming at the next cycle. No bus.
- :class:`EmulatedPlant`: the robot's own CAN drive port (the one
  ``[drives] protocol`` picks, :func:`link.runtime.drive_port.open_drive_port`)
  on a python-can bus, and the emulated drives of that family and the robot
  (:mod:`hil_sim.drive_families`, :mod:`hil_sim.emulator`) on the same bus: in
  lockstep (the emulator advanced to each cycle's time before the loop reads
  the bus; the in-process bus is then the bench's
  :class:`~hil_sim.emulator.lockstep_bus.LockstepBus`, python-can's
  ``virtual`` without its per-frame deep copy, queue locks and wall-clock
  stamps) or in wall time (the emulator in a thread on the monotonic clock,
  on python-can's ``virtual``).
- :class:`ProcessEmulatedPlant`: the same drive port here, the emulator in
  another process (``difftrack emulator``) on a bus that crosses processes;
  the truth it records is read after the run.

Fault injection (``[faults]``, :class:`~hil_sim.faults.FaultyBus`) wraps the
drive port's bus here, and only here: the robot's runtime never sees it.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can

from firmware_model.feedback import AXIS_STATE_CLOSED_LOOP_CONTROL, AXIS_STATE_IDLE, DriveFeedback
from firmware_model.kinematics import wheels_to_body
from firmware_model.plant import exact_step
from firmware_model.reference import Pose
from firmware_model.robot_config import RobotConfig
from firmware_model.supervisor_io import DriveAction
from hil_sim.drive_families import family
from hil_sim.emulator.lockstep_bus import LockstepBus
from hil_sim.errors import SimError
from hil_sim.faults import FaultyBus
from hil_sim.latency_probe import measure_delay
from hil_sim.run_config import RunConfig, dump_toml
from hil_sim.truth import NO_TRUTH_SAMPLE, TruthSample
from hil_sim.truth_file import TruthFile
from link.bus import open_bus, parse_spec
from link.canlog import FrameTap
from link.runtime.drive_port import BusWrapper, PortHooks, open_drive_port
from link.runtime.ports import DriveIO, Feedback
from link.runtime.report import DelaySection
from link.runtime.timing import is_arrival_source

#: What a drive port writes into the run directory.
_PORT_OUTPUTS = ("can.log",)


def _arrivals(port: DriveIO) -> list[tuple[int, float]]:
    """The port's encoder frames since the last call (its own list), for the loop's phase lock."""
    return port.encoder_arrivals() if is_arrival_source(port) else []


class IdealPlant:
    """The exact model (6), inputs held over each period, perfect encoders.

    Wheel speeds follow the command at once; wheel angles are their exact
    integrals, so encoder odometry (the same model (6)) reproduces the true
    pose to rounding. Drives confirm arming with the next heartbeat.
    """

    outputs: tuple[str, ...] = ()
    deferred = False

    def __init__(self, robot: RobotConfig, start_pose: Pose) -> None:
        self.robot = robot
        self.true_pose: Pose = start_pose
        self.wheel_speeds_radps = (0.0, 0.0)
        self._angles = [0.0, 0.0]
        self._t: float | None = None
        self._armed = False
        self._arm_request_s: float | None = None
        self._truth = NO_TRUTH_SAMPLE

    def start(self, t0_s: float) -> None:
        """Nothing runs beside the loop."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Always ready."""
        return True

    def sense(self, now_s: float) -> Feedback:
        """Integrate the held command up to ``now_s``; the feedback at ``now_s``."""
        if self._t is not None and now_s > self._t:
            dt = now_s - self._t
            wl, wr = self.wheel_speeds_radps
            u1, u2 = wheels_to_body(wl, wr, self.robot)
            self.true_pose = exact_step(*self.true_pose, u1, u2, dt)
            self._angles[0] += wl * dt
            self._angles[1] += wr * dt
        self._t = now_s
        self._truth = TruthSample(*self.true_pose, *self.wheel_speeds_radps)
        state = AXIS_STATE_CLOSED_LOOP_CONTROL if self._armed else AXIS_STATE_IDLE
        armed, arm_s, angles, speeds = self._armed, self._arm_request_s, self._angles, self.wheel_speeds_radps
        return (DriveFeedback(heartbeat_time_s=now_s, axis_state=state, axis_error=0, closed_loop_confirmed=armed,
                              arm_request_time_s=arm_s, encoder_time_s=now_s, wheel_angle_rad=angles[0],
                              wheel_speed_radps=speeds[0], bus_time_s=now_s, bus_voltage_v=24.0, bus_current_a=0.0),
                DriveFeedback(heartbeat_time_s=now_s, axis_state=state, axis_error=0, closed_loop_confirmed=armed,
                              arm_request_time_s=arm_s, encoder_time_s=now_s, wheel_angle_rad=angles[1],
                              wheel_speed_radps=speeds[1], bus_time_s=now_s, bus_voltage_v=24.0, bus_current_a=0.0))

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

    def truth_now(self) -> TruthSample:
        """The exact pose and wheel speeds at the newest :meth:`sense` (before the command it led to)."""
        return self._truth

    def truth_at(self, t_s: float) -> TruthSample:
        """Live truth only: the truth now."""
        return self.truth_now()

    def report(self) -> dict[str, object]:
        """Nothing bus-related to report."""
        return {}

    def command_intervals_s(self) -> list[float] | None:
        """No bus: not measured."""
        return None

    def watchdog_trips(self) -> int | None:
        """No drives: none."""
        return None

    def close(self) -> None:
        """Nothing to release."""


class FaultInjection:
    """The bench's wrapper of a drive port's bus: fault injection, then the caller's own wrapper."""

    def __init__(self, config: RunConfig, clock: Callable[[], float], extra: BusWrapper | None) -> None:
        self.config = config
        self.clock = clock
        self.extra = extra
        self.faulty: FaultyBus | None = None

    def __call__(self, raw: can.BusABC) -> can.BusABC:
        bus = raw
        if self.config.faults.bus_faults_on:
            self.faulty = FaultyBus(raw, self.config.faults, self.clock, self.config.seed,
                                    wire=family(self.config).wire(self.config))
            bus = self.faulty
        return self.extra(bus) if self.extra is not None else bus

    def report(self) -> dict[str, object]:
        """The ``faulty_bus`` section when faults were injected."""
        return {"faulty_bus": self.faulty.counts()} if self.faulty is not None else {}


class EmulatedPlant:
    """The robot's drive port and the emulated robot on one in-process python-can bus.

    Parameters
    ----------
    config
        The run configuration (robot, drives, emulator, faults sections).
    bus_spec
        A :func:`link.bus.open_bus` spec; two handles are opened on it, one
        for the firmware and one for the emulator (in-process buses only). In
        lockstep a ``virtual`` spec's channel is opened as a
        :class:`~hil_sim.emulator.lockstep_bus.LockstepBus` (the same
        delivery, a fraction of the cost per frame: ``difftrack bench
        speed`` measures both).
    start_pose
        The robot's true start pose.
    out_dir
        Where ``can.log`` (the firmware's view of the bus) is written.
    lockstep
        True: the emulator is advanced to each cycle's time by :meth:`sense`;
        False: it runs in a thread on the monotonic clock.
    clock
        The loop's time base (the scheduler's ``now_s``), for fault timing.
    wrap_ctl_bus, wrap_emu_bus
        More wrappers of the firmware's bus (outside the fault injection)
        and of the emulator's (the campaign's witnesses).
    frame_tap
        Sees every frame of the firmware's ``can.log`` (the run's recording).
    """

    outputs: tuple[str, ...] = _PORT_OUTPUTS
    deferred = False

    def __init__(self, config: RunConfig, bus_spec: str, start_pose: Pose, out_dir: Path, *,
                 lockstep: bool, clock: Callable[[], float], wrap_ctl_bus: BusWrapper | None = None,
                 wrap_emu_bus: BusWrapper | None = None, frame_tap: FrameTap | None = None) -> None:
        self.lockstep = lockstep
        self.family = family(config)
        self._faults = FaultInjection(config, clock, wrap_ctl_bus)
        interface, channel, _ = parse_spec(bus_spec)
        in_process = lockstep and interface == "virtual" and channel is not None

        def open_own() -> can.BusABC:
            return LockstepBus(channel) if in_process and channel is not None else open_bus(bus_spec)

        # A family whose drives answer the port's requests (CiA 402's SYNC) has them answer in the same cycle.
        settle = self._settle if lockstep and self.family.settles else None
        self.port = open_drive_port(config, bus_spec, Path(out_dir) / "can.log", lockstep=lockstep,
                                    hooks=PortHooks(wrap_bus=self._faults, sim_clock=clock if lockstep else None,
                                                    bus=open_own() if in_process else None, settle=settle,
                                                    frame_tap=frame_tap))
        try:
            emu_bus: can.BusABC | None = None
            emu_bus = open_own()  # in lockstep a LockstepBus: frames keep the emulator's simulated stamps
            self._emu_bus = wrap_emu_bus(emu_bus) if wrap_emu_bus is not None else emu_bus
            self.emulator = self.family.make(self._emu_bus, config, start_pose, None)
        except BaseException:
            self.port.close()
            if emu_bus is not None:
                emu_bus.shutdown()  # and any wrapper with it: nothing of a failed start stays open
            raise
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        self._truth = NO_TRUTH_SAMPLE
        if not lockstep:
            self._thread = threading.Thread(target=self._run_emulator, name="emulator", daemon=True)

    def _settle(self, now_s: float) -> None:
        """Lockstep: the emulated drives answer what the port just sent (the port's ``settle`` hook)."""
        self.emulator.advance(now_s)

    def start(self, t0_s: float) -> None:
        """Wall time: start the emulator thread, its time 0 at the loop's ``t0_s``."""
        self._t0 = t0_s
        if self._thread is not None and not self._thread.is_alive():
            self._thread.start()

    def wait_ready(self, timeout_s: float) -> bool:
        """Wall time: poll the bus until both drives have sent a heartbeat."""
        return self.port.wait_ready(timeout_s)

    def _run_emulator(self) -> None:
        self.emulator.run_realtime(self._stop, clock=lambda: time.monotonic() - self._t0)

    def truth_now(self) -> TruthSample:
        """The emulated robot's true pose and wheel speeds at the newest :meth:`sense`."""
        return self._truth

    def truth_at(self, t_s: float) -> TruthSample:
        """Live truth only: the truth now."""
        return self.truth_now()

    def sense(self, now_s: float) -> Feedback:
        """Lockstep: advance the emulator to ``now_s``; then drain the bus (and note the truth)."""
        if self.lockstep:
            self.emulator.advance(now_s)
        feedback = self.port.sense(now_s)
        self._truth = TruthSample(*self.emulator.pose, *self.emulator.wheel_speeds_radps)
        return feedback

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided (the port's ``act``)."""
        self.port.act(now_s, action, wheel_cmd)

    def encoder_arrivals(self) -> list[tuple[int, float]]:
        """Every encoder frame's receive time since the last call (the port's own list)."""
        return _arrivals(self.port)

    def report(self) -> dict[str, object]:
        """The ``can`` counters, the emulator's figures and the injected faults."""
        return {**self.port.report(), "emulator": self.emulator.summary(), **self._faults.report()}

    def command_intervals_s(self) -> list[float] | None:
        """Intervals between setpoints as the emulated drives received them (where the family measures them)."""
        series = self.family.command_intervals(self.emulator)
        return None if series is None else [x for s in series for x in s]

    def watchdog_trips(self) -> int | None:
        """Comms watchdog expiries of both emulated drives."""
        return self.family.watchdog_trips(self.emulator)

    def close(self) -> None:
        """Stop the emulator thread, flush the log, shut both bus handles down."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.port.close()
        try:
            self._emu_bus.shutdown()
        except Exception:  # noqa: BLE001 - shutting down, nothing to do about it
            pass


def _pose_args(config: RunConfig) -> list[str]:
    """``--pose-url udpin:HOST:PORT`` of the companion link, when the emulated pose is on (else none).

    Raises
    ------
    SimError
        The emulated pose is on with no ``[mavlink] companion_url`` (where would it go?).
    """
    if not (config.emulated_pose.enabled and config.localisation.enabled):
        return []
    url = config.mavlink.companion_url
    if url is None or not url.startswith("udpout:"):
        raise SimError("[emulated_pose] with the emulator in another process needs [mavlink] companion_url = "
                       f"'udpout:127.0.0.1:PORT' (where its process sends the poses), got {url!r}")
    return ["--pose-url", "udpin:" + url.removeprefix("udpout:")]


class ProcessEmulatedPlant:
    """The robot's drive port here, the emulator (of the same family) in another process (``difftrack emulator``).

    For buses that cross processes (``udp``, ``socketcan:...``). The true pose
    is not visible during the run: the emulator process records it on the
    monotonic clock (``truth.csv``) and :meth:`truth_at` interpolates it at the
    loop's cycle times afterwards. ``frame_tap`` sees every frame of the
    firmware's ``can.log`` (the run's recording).
    """

    outputs: tuple[str, ...] = (*_PORT_OUTPUTS, "emulator.log", "truth.csv", "emulator.json")
    deferred = True

    def __init__(self, config: RunConfig, bus_spec: str, out_dir: Path, *, clock: Callable[[], float],
                 wrap_bus: BusWrapper | None = None, frame_tap: FrameTap | None = None) -> None:
        out_dir = Path(out_dir)
        pose_args = _pose_args(config)   # refused before anything starts
        cfg_path = out_dir / "run-config.toml"
        cfg_path.write_text(dump_toml(config), encoding="utf-8")
        self._ready = out_dir / "emulator.ready"
        self._ready.unlink(missing_ok=True)
        self._summary_path = out_dir / "emulator.json"
        self._truth_path = out_dir / "truth.csv"
        self._stderr = open(out_dir / "emulator.stderr", "w", encoding="utf-8")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hil_sim.cli", "emulator", "--bus", bus_spec, "--config", str(cfg_path),
             "--log", str(out_dir / "emulator.log"), "--truth", str(self._truth_path),
             "--summary", str(self._summary_path), "--ready", str(self._ready), "--exit-with-parent",
             *pose_args],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr)
        self._faults = FaultInjection(config, clock, wrap_bus)
        self._measures_delay = family(config).measures_delay
        try:
            self.port = open_drive_port(config, bus_spec, out_dir / "can.log",
                                        hooks=PortHooks(wrap_bus=self._faults, frame_tap=frame_tap))
        except BaseException:
            self.proc.kill()
            self.proc.wait()
            self._stderr.close()
            raise
        self.summary: dict[str, object] = {}
        self._truth = TruthFile(self._truth_path)
        self._out_dir = out_dir
        self._node_ids = config.drives.node_ids
        self._substep_s = config.emulator.substep_s

    def start(self, t0_s: float) -> None:
        """The emulator process is already starting."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait for the process to be on the bus, then for the port to be ready (both drives heard, brought up)."""
        deadline = time.monotonic() + timeout_s
        while not self._ready.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return self.port.wait_ready(max(0.1, deadline - time.monotonic()))

    def sense(self, now_s: float) -> Feedback:
        """Drain the bus; the newest feedback."""
        return self.port.sense(now_s)

    def act(self, now_s: float, action: DriveAction, wheel_cmd: tuple[float, float] | None) -> None:
        """Send what the supervisor decided."""
        self.port.act(now_s, action, wheel_cmd)

    def encoder_arrivals(self) -> list[tuple[int, float]]:
        """Every encoder frame's receive time since the last call (the port's)."""
        return _arrivals(self.port)

    def truth_now(self) -> TruthSample:
        """Not known during the run (see :meth:`truth_at`)."""
        return NO_TRUTH_SAMPLE

    def close(self) -> None:
        """Stop the emulator process (SIGTERM, then kill), read its summary, release the bus."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        if not self._stderr.closed:
            self._stderr.close()
        self._ready.unlink(missing_ok=True)
        self.port.close()
        if self._summary_path.exists() and not self.summary:
            self.summary = json.loads(self._summary_path.read_text(encoding="utf-8"))

    def truth_at(self, t_s: float) -> TruthSample:
        """True pose and wheel speeds at monotonic time ``t_s``, interpolated (after :meth:`close`)."""
        return self._truth.at(t_s)

    def report(self) -> dict[str, object]:
        """``can`` counters, the emulator process's summary and its exit code."""
        out = {**self.port.report(), **self._faults.report()}
        out["emulator"] = {k: v for k, v in self.summary.items() if k != "command_intervals_s"}
        out["emulator_exit_code"] = self.proc.returncode
        return out

    def command_intervals_s(self) -> list[float] | None:
        """Setpoint intervals as the emulator process saw them (where its family measures them)."""
        series = self.summary.get("command_intervals_s")
        if not isinstance(series, list):
            return None
        return [float(x) for s in series for x in s]

    def sample_to_actuation(self) -> DelaySection | None:
        """The run's sample-to-actuation delay from ``can.log`` and ``emulator.log`` (after :meth:`close`);
        ``None`` where the family's frames are not matched (CiA 402)."""
        if not self._measures_delay:
            return None
        return measure_delay(self._out_dir, self._node_ids, self._substep_s)

    def watchdog_trips(self) -> int | None:
        """Watchdog expiries reported by the emulator process."""
        trips = self.summary.get("watchdog_trips", [])
        return int(sum(trips)) if isinstance(trips, list) else 0

