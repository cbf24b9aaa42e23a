"""The fault campaign's parts, handed to the robot's own runner.

The campaign runs the deployed runtime (:class:`link.runtime.runner.Runner`,
through :func:`hil_sim.harness.run` in simulated time, or directly in a
controller process of its own) and hands it these parts as keyword
arguments; nothing of the runtime is patched or stood in for:

- :class:`CampaignPlant`: the in-process emulated plant with a
  :class:`~hil_sim.campaign.witness.BusWitness` under the drive client and
  under the emulator node, an ``emulator.log`` written from the node's frame
  hook (as the ``difftrack emulator`` process writes its own), and the true
  pose and wheel speeds sampled every 10 ms or so (``truth.csv``), when the
  drive family says (:attr:`hil_sim.drive_families.DriveFamily.sample_truth`);
- :class:`CampaignBusDrives`: the robot's CAN drive port of a process case
  (the drive client on a bus shared with an emulator process), witnessed;
- :class:`SimulatedGcsTransport` and :class:`SimulatedGcs`: a ground station
  that sends heartbeats (or stops, to be lost) over an in-memory link into the
  real MAVLink endpoint behind the deployed
  :class:`~link.runtime.gcs.GcsBridge`;
- :class:`InjectedOverruns`: the stall hook of the deployed lockstep
  scheduler, with which it *injects* overruns (slots skipped on purpose in a
  window). In simulated time a cycle cannot really overrun; the scheduler
  then does what the wall-clock scheduler does after one (the next slot
  skipped, the measured time handed over, the count of consecutive
  overruns), and the case is labelled as injected in the report.

The operator is :class:`hil_sim.campaign.operator.Operator`, which speaks the
runtime's operator protocol itself.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from pathlib import Path

import can
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from firmware_model.reference import Pose
from hil_sim.campaign.witness import BusWitness, FrameKey
from hil_sim.emulator.fault_config import in_window
from hil_sim.plants import EmulatedPlant, FaultInjection
from hil_sim.run_config import RunConfig
from link.canlog import CanLogger
from link.mavlink import MODE_AUTO, MODE_GUIDED, MODE_HOLD
from link.mavlink.transport import Transport
from link.runtime.drive_port import PortHooks, open_drive_port

# ---------------------------------------------------------------------- plants


class CampaignPlant(EmulatedPlant):
    """:class:`~hil_sim.plants.EmulatedPlant`, witnessed on both sides, with an emulator log and truth.

    Attributes
    ----------
    ctl_witness, emu_witness
        What the drive client / the emulator node received and sent.
    truth
        ``(t_s, x1_m, x2_m, theta_rad, wheel_left_radps, wheel_right_radps)``
        at every encoder frame the emulator sent.
    """

    def __init__(self, config: RunConfig, bus_spec: str, start_pose: Pose, out_dir: Path, *,
                 lockstep: bool, clock: Callable[[], float]) -> None:
        self.out_dir = Path(out_dir)
        super().__init__(config, bus_spec, start_pose, out_dir, lockstep=lockstep, clock=clock,
                         wrap_ctl_bus=self._witness_ctl, wrap_emu_bus=self._witness_emu)
        self.emu_logger = CanLogger(self.out_dir / "emulator.log")
        self.truth: list[tuple[float, float, float, float, float, float]] = []
        node = self.emulator

        def log(t_s: float, msg: can.Message, sent: bool) -> None:
            self.emu_logger.write(msg, t_s, is_rx=not sent)

        def record(t_s: float) -> None:
            wl, wr = node.wheel_speeds_radps
            self.truth.append((t_s, *node.pose, wl, wr))

        node.frame_hook = log
        self.family.sample_truth(node, record)

    def _witness_ctl(self, bus: can.BusABC) -> can.BusABC:
        self.ctl_witness = BusWitness(bus)
        return self.ctl_witness

    def _witness_emu(self, bus: can.BusABC) -> can.BusABC:
        self.emu_witness = BusWitness(bus)
        return self.emu_witness

    def emulator_logs(self, key: FrameKey) -> bool:
        """Whether the emulator node reports this witnessed frame to its frame hook.

        Everything it sends; of what it receives, what its drive family
        handles (:attr:`hil_sim.drive_families.DriveFamily.reports_received`):
        the rest it counts as ignored without reporting.
        """
        is_rx, arb, ext, rtr, data = key
        if not is_rx:
            return True
        msg = can.Message(arbitration_id=arb, is_extended_id=ext, is_remote_frame=rtr, data=data,
                          dlc=len(data))
        return self.family.reports_received(self.emulator, msg)

    def close(self) -> None:
        """Close as the plant does (the witnesses with the buses), then the emulator log and ``truth.csv``."""
        try:
            super().close()
        finally:
            self.emu_logger.close()
            write_truth(self.out_dir / "truth.csv", self.truth)


def write_truth(path: Path, rows: list[tuple[float, float, float, float, float, float]]) -> None:
    """``truth.csv`` in the layout ``difftrack emulator --truth`` writes."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t_mono_s,x1_m,x2_m,theta_rad,wheel_left_radps,wheel_right_radps\n")
        for row in rows:
            fh.write(",".join(repr(v) for v in row) + "\n")


class CampaignBusDrives:
    """The robot's drive port (:func:`~link.runtime.drive_port.open_drive_port`) with the bench's faults and a
    witness.

    :attr:`port` is the deployed port itself, given the faults as its
    ``wrap_bus`` and their counters as its ``extra_report`` hooks.
    ``echo_free_witness()`` is what the drive client saw minus its own
    frames looped back by the bus (``udp`` loops every frame back; the
    client recognises and neither logs nor counts them as received).
    """

    def __init__(self, config: RunConfig, bus_spec: str, out_dir: Path, *, clock: Callable[[], float]) -> None:
        self._faults = FaultInjection(config, clock, self._witness)
        self.port = open_drive_port(config, bus_spec, Path(out_dir) / "can.log",
                                    hooks=PortHooks(wrap_bus=self._faults, extra_report=self._faults.report))

    def _witness(self, bus: can.BusABC) -> can.BusABC:
        self.witness = BusWitness(bus)
        return self.witness

    def echo_free_witness(self) -> tuple[list[FrameKey], int]:
        """Witnessed frames without the echoes of our own, and the number of echoes removed."""
        pending: collections.Counter[tuple[int, bool, bool, bytes]] = collections.Counter()
        out: list[FrameKey] = []
        echoes = 0
        for key in self.witness.frames:
            body = key[1:]
            if not key[0]:
                pending[body] += 1
                out.append(key)
            elif pending[body] > 0:
                pending[body] -= 1
                echoes += 1
            else:
                out.append(key)
        return out, echoes


# ---------------------------------------------------------------------- ground station


class MemoryTransport(Transport):
    """An in-memory datagram transport for the endpoint: :meth:`push` what the GCS sends."""

    datagrams = True

    def __init__(self) -> None:
        self.inbox: collections.deque[bytes] = collections.deque()
        self.sent_packets = 0
        self.dropped = 0

    def push(self, datagram: bytes) -> None:
        """A datagram arrives from the ground station."""
        self.inbox.append(datagram)

    def receive(self, max_chunks: int) -> list[bytes]:
        out: list[bytes] = []
        while self.inbox and len(out) < max_chunks:
            out.append(self.inbox.popleft())
        return out

    def write(self, buf: bytes) -> bool:
        self.sent_packets += 1
        return True

    def close(self) -> None:
        self.inbox.clear()


class SimulatedGcs:
    """A ground station that sends HEARTBEAT (MAV_TYPE_GCS) every ``period_s``, except while lost.

    Parameters
    ----------
    period_s
        Heartbeat period (1 Hz, as every ground station).
    lost_start_s, lost_duration_s
        The link is lost over this window (``None`` start: never).
    arm_at_s
        Loop time (from its first cycle) at which the station arms the
        robot and selects AUTO, in one datagram (``None``: it never commands).
    system_id
        Its MAVLink system id (component 190, as MAVProxy).
    """

    def __init__(self, *, period_s: float = 1.0, lost_start_s: float | None = None,
                 lost_duration_s: float | None = None, arm_at_s: float | None = None,
                 system_id: int = 255) -> None:
        self.period_s = period_s
        self.lost_start_s = lost_start_s
        self.lost_duration_s = lost_duration_s
        self.arm_at_s = arm_at_s
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self._next_s: float | None = None
        self._t0_s: float | None = None
        self.sent = 0
        self.suppressed = 0
        self.commands_sent = 0

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        """One message as the station sends it (its sequence number advanced)."""
        buf: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def command(self, command: int, *params: float) -> bytes:
        """A COMMAND_LONG to the vehicle (system 1, component 1), counted in :attr:`commands_sent`."""
        p = [*params, *[0.0] * (7 - len(params))]
        self.commands_sent += 1
        return self.pack(mavlink2.MAVLink_command_long_message(1, 1, command, 0, *p))

    def set_mode(self, custom_mode: int) -> bytes:
        """MAV_CMD_DO_SET_MODE with ``custom_mode`` (``link.mavlink.MODE_*``)."""
        return self.command(mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            float(custom_mode))

    def due(self, now_s: float) -> list[bytes]:
        """Datagrams due at ``now_s``: heartbeats, and the arming at ``arm_at_s``."""
        if self._next_s is None:
            self._next_s = self._t0_s = now_s
        out: list[bytes] = []
        while self._next_s <= now_s + 1e-9:
            if in_window(self._next_s, self.lost_start_s, self.lost_duration_s):
                self.suppressed += 1
            else:
                msg = self.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                out.append(self.pack(msg))
                self.sent += 1
            self._next_s += self.period_s
        assert self._t0_s is not None
        if self.arm_at_s is not None and now_s - self._t0_s >= self.arm_at_s - 1e-9:
            self.arm_at_s = None
            out.append(self.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                       + self.set_mode(MODE_AUTO))
        return out


class IntruderGcs(SimulatedGcs):
    """A second, unsigned ground station that tries to take the robot over in a window.

    Every ``every_s`` inside ``[start_s, start_s + duration_s)`` (loop time)
    it sends, as system ``254``: a disarm, DO_SET_MODE HOLD, DO_SET_MODE
    GUIDED, and PARAM_SET ``RBT_SPD_MAX`` = 0 (no wheel speed limit), each
    one datagram, and a heartbeat of its own every second from the start.
    """

    def __init__(self, start_s: float, duration_s: float, *, every_s: float = 0.2) -> None:
        super().__init__(system_id=254)
        self.start_s, self.duration_s, self.every_s = start_s, duration_s, every_s
        self._burst_s = start_s
        self.param_sets_sent = 0

    def due(self, now_s: float) -> list[bytes]:
        """Its heartbeats, and the burst of commands due at ``now_s``."""
        out = super().due(now_s)
        while self._burst_s <= now_s + 1e-9 and in_window(self._burst_s, self.start_s, self.duration_s):
            out += [self.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0), self.set_mode(MODE_HOLD),
                    self.set_mode(MODE_GUIDED),
                    self.pack(mavlink2.MAVLink_param_set_message(1, 1, b"RBT_SPD_MAX", 0.0,
                                                                 mavlink2.MAV_PARAM_TYPE_REAL32))]
            self.param_sets_sent += 1
            self._burst_s += self.every_s
        return out


class SimulatedGcsTransport(MemoryTransport):
    """The endpoint's link to a :class:`SimulatedGcs` (and ``others`` on the same network).

    What they send is due at the loop's time ``clock()``.
    """

    def __init__(self, gcs: SimulatedGcs, clock: Callable[[], float], *,
                 others: tuple[SimulatedGcs, ...] = ()) -> None:
        super().__init__()
        self.stations = (gcs, *others)
        self.clock = clock

    def receive(self, max_chunks: int) -> list[bytes]:
        now_s = self.clock()
        for station in self.stations:
            for datagram in station.due(now_s):
                self.push(datagram)
        return super().receive(max_chunks)


# ---------------------------------------------------------------------- scheduler


class InjectedOverruns:
    """The campaign's stall hook of the deployed lockstep scheduler: overruns injected in a window.

    Handed to :class:`~link.runtime.scheduler.LockstepScheduler` as its
    ``stall``: every cycle that starts inside the window over-runs by ``skip``
    slots, and the scheduler does what the wall-clock scheduler does after a
    real overrun (the slots already past are skipped, the next cycle gets the
    later time and counts an overrun, ``consecutive_overruns`` grows while
    every cycle overruns). :attr:`injected_overruns` counts them.
    """

    def __init__(self, *, window_start_s: float, window_duration_s: float | None, skip: int = 1) -> None:
        self.window_start_s = window_start_s
        self.window_duration_s = window_duration_s
        self.skip = skip
        self.injected_overruns = 0

    def __call__(self, now_s: float, slot: int) -> int:
        """The slots the cycle of ``slot``, run at ``now_s``, over-runs by (``skip`` in the window, else 0)."""
        if in_window(now_s, self.window_start_s, self.window_duration_s):
            self.injected_overruns += 1
            return self.skip
        return 0
