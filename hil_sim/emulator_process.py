"""``difftrack emulator``: the emulated drives and robot alone on a bus, in wall time.

For a controller in another process (``difftrack run --bus udp`` starts one
of these), on another machine, or any third-party host: a CANSimple one for
ODrive drives, a CANopen master for CiA 402 drives (``[drives] protocol``,
:mod:`hil_sim.drive_families`). It runs until SIGINT/SIGTERM or
``--duration`` and then writes, when asked:

- ``--log FILE``: every frame it sent or handled (python-can writer by
  suffix, candump ``.log`` by default), stamped on the monotonic clock;
- ``--truth FILE``: the true pose and wheel speeds, a CSV row each time an
  encoder frame is sent (ODrive: Get_Encoder_Estimates; CiA 402: every 10 ms)
  (``t_mono_s,x1_m,x2_m,theta_rad,wheel_left_radps,wheel_right_radps``),
  stamped on the monotonic clock (system-wide, so the controller's process
  can align its cycles to it);
- ``--summary FILE``: a JSON of its counters, command intervals and watchdog
  trips.

``--ready FILE`` is created once the node is on the bus (a start-up
handshake for harnesses).
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import can

from firmware_model.reference import initial_pose
from hil_sim.drive_families import DriveFamily, EmulatedDrives, family
from hil_sim.faults import FaultyBus
from link.bus import log_channel, open_bus
from link.canlog import CanLogger

if TYPE_CHECKING:
    from hil_sim.run_config import RunConfig


def run_emulator(config: object, bus_spec: str, *, duration_s: float | None = None,
                 log_path: Path | None = None, truth_path: Path | None = None,
                 summary_path: Path | None = None, ready_path: Path | None = None,
                 on_ready: Callable[[str], None] | None = None,
                 stop_event: threading.Event | None = None,
                 exit_with_parent: bool = False) -> dict[str, object]:
    """Run the emulator on ``bus_spec`` in wall time; see the module docstring.

    The robot starts at the scenario's start pose (the reference's first pose
    plus the configured offsets), as the in-process runs do. With
    ``exit_with_parent`` it stops (writing its outputs) when the process that
    started it is gone, so a killed ``difftrack run --bus udp`` leaves no
    emulator on the bus.
    """
    from hil_sim.run_config import RunConfig
    from link.runtime.parts import load_reference

    assert isinstance(config, RunConfig)
    start = initial_pose(config.scenario, load_reference(config))
    stop = stop_event if stop_event is not None else threading.Event()
    if exit_with_parent:
        _stop_when_orphaned(stop)
    drives = family(config)
    with _stop_on_signals(stop):
        bus: can.BusABC = open_bus(bus_spec)
        recorder = _Recorder(log_path, bus_spec)
        faulty: FaultyBus | None = None
        if config.faults.bus_faults_on:
            faulty = FaultyBus(bus, config.faults, recorder.node_time_s, config.seed, wire=drives.wire(config))
            bus = faulty
        try:
            node = drives.make(bus, config, start, recorder.hook)
            recorder.node = node
            drives.sample_truth(node, recorder.record_truth)
            if ready_path is not None:
                Path(ready_path).write_text("ready\n", encoding="utf-8")
            if on_ready is not None:
                on_ready(_serving(config, bus_spec, duration_s))
            recorder.start()
            node.run_realtime(stop, clock=time.monotonic, duration_s=duration_s)
            summary = _summary(drives, node, recorder, faulty)
        finally:
            recorder.close()
            bus.shutdown()
    if truth_path is not None:
        recorder.write_truth(Path(truth_path))
    if summary_path is not None:
        Path(summary_path).write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    return summary


class _Recorder:
    """The node's frame hook, every frame to the log (``--log``); and the truth, when the drive family samples it.

    Times: the node's time 0 is :attr:`t_start_s` on the monotonic clock (the truth's) and
    :attr:`t_epoch_s` on the epoch (the log's, as ``candump -L`` and the controller's ``can.log``).
    """

    def __init__(self, log_path: Path | None, bus_spec: str) -> None:
        self.logger = (CanLogger(log_path, channel=log_channel(bus_spec) if Path(log_path).suffix == ".log" else None)
                       if log_path is not None else None)
        self.node: EmulatedDrives | None = None
        self.truth: list[tuple[float, ...]] = []
        self.t_start_s = 0.0
        self.t_epoch_s = 0.0

    def node_time_s(self) -> float:
        """The node's time (0 before it exists): the fault injection's clock."""
        return self.node.time_s if self.node is not None else 0.0

    def start(self) -> None:
        """The node's time 0 is now."""
        self.t_start_s = time.monotonic()
        self.t_epoch_s = time.time()

    def hook(self, t_s: float, msg: can.Message, sent: bool) -> None:
        """Log ``msg``."""
        if self.logger is not None:
            self.logger.write(msg, self.t_epoch_s + t_s, is_rx=not sent)

    def record_truth(self, t_s: float) -> None:
        """One truth row at the node's time ``t_s`` (the family says when: :attr:`DriveFamily.sample_truth`)."""
        if self.node is not None:
            wl, wr = self.node.wheel_speeds_radps
            self.truth.append((self.t_start_s + t_s, *self.node.pose, wl, wr))

    def write_truth(self, path: Path) -> None:
        """``--truth``: the CSV of the module docstring."""
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("t_mono_s,x1_m,x2_m,theta_rad,wheel_left_radps,wheel_right_radps\n")
            for row in self.truth:
                fh.write(",".join(repr(v) for v in row) + "\n")

    def close(self) -> None:
        """Close the log."""
        if self.logger is not None:
            self.logger.close()


def _serving(config: RunConfig, bus_spec: str, duration_s: float | None) -> str:
    """The line said once the node is on the bus."""
    return (f"serving {family(config).describe(config)}, on {bus_spec}"
            + (f" for {duration_s:g} s" if duration_s is not None else " until Ctrl-C / SIGTERM"))


def _summary(drives: DriveFamily, node: EmulatedDrives, recorder: _Recorder,
             faulty: FaultyBus | None) -> dict[str, object]:
    """``--summary``: the node's counters, its command intervals (where measured), the final pose, the clocks'
    origin."""
    summary = node.summary()
    intervals = drives.command_intervals(node)
    if intervals is not None:
        summary["command_intervals_s"] = intervals
    summary["pose"] = list(node.pose)
    summary["t_start_mono_s"] = recorder.t_start_s
    if faulty is not None:
        summary["faulty_bus"] = faulty.counts()
    if recorder.logger is not None:
        summary["log_records"] = recorder.logger.records_written
    return summary


@contextmanager
def _stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """On the main thread, SIGINT and SIGTERM set ``stop`` meanwhile (the previous handlers come back)."""
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]


def _stop_when_orphaned(stop: threading.Event, poll_s: float = 0.2) -> threading.Thread:
    """Set ``stop`` once this process's parent has gone (it is re-parented: the parent pid changes)."""
    parent = os.getppid()

    def watch() -> None:
        while not stop.wait(poll_s):
            if os.getppid() != parent:
                stop.set()

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread
