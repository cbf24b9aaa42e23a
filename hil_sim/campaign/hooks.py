"""What the harness runs with during a campaign.

The harness (:func:`hil_sim.harness.run`) builds its plant, loop and
scheduler itself and offers no injection point for them yet, so
:func:`campaign_harness` swaps the names it builds them from
(``EmulatedPlant``, ``BusPlant``, ``FirmwareLoop``, ``LockstepScheduler``
in :mod:`hil_sim.harness`) for the campaign's versions for the duration of
one run, and puts them back afterwards. Everything else, the cycle, the
trace, the report, is the harness's own code, unchanged:

- :class:`CampaignPlant`: the in-process emulated plant with a
  :class:`~hil_sim.campaign.witness.BusWitness` under the drive client and
  under the emulator node, an ``emulator.log`` written from the node's frame
  hook (as the ``difftrack emulator`` process writes its own), and the true
  wheel speeds sampled at every encoder frame (``truth.csv``, 10 ms);
- :class:`CampaignBusPlant`: the controller-side plant of a process case
  (the drive client on a bus shared with an emulator process), witnessed;
- :class:`CampaignLoop`: the firmware loop with the campaign's
  :class:`~hil_sim.campaign.operator.Operator` and, when the case needs a
  ground station, the real MAVLink endpoint fed by :class:`SimulatedGcs`
  over an in-memory transport (the harness does not wire MAVLink into the
  loop yet), its ``gcs_last_seen_s`` handed to the supervisor;
- :class:`OverrunScheduler`: the lockstep scheduler with *injected* overruns
  (slots skipped on purpose in a window). In simulated time a cycle cannot
  really overrun; this reproduces what the wall-clock scheduler does after
  one (the next slot skipped, the measured time handed over, the count of
  consecutive overruns), and is labelled as injected in the report.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from firmware_model.loop import FirmwareLoop, LoopInputs, LoopOutputs
from firmware_model.params import ControllerConfig, RobotConfig
from firmware_model.reference import Reference
from firmware_model.supervisor import (
    ARMED_STATES,
    NO_REQUESTS,
    State,
    SupervisorInput,
    failsafe_triggers,
)
from firmware_model.supervisor_params import FailsafeConfig
from hil_sim.campaign.operator import Operator
from hil_sim.campaign.witness import BusWitness, FrameKey
from hil_sim.emulator.params import in_window
from hil_sim.plants import BusPlant, EmulatedPlant, Pose
from hil_sim.scheduler import Cycle, LockstepScheduler
from hil_sim.timing import TimingLog
from link.canlog import CanLogger
from link.errors import DecodeError
from link.mavlink import MODE_AUTO, MODE_HOLD, MavlinkConfig, MavlinkEndpoint, ParameterTable, VehicleStatus
from link.mavlink.transport import Transport

_ENCODER_CMD = 0x09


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

    def __init__(self, config: object, bus_spec: str, start_pose: Pose, out_dir: Path, *,
                 lockstep: bool, clock: Callable[[], float]) -> None:
        super().__init__(config, bus_spec, start_pose, out_dir, lockstep=lockstep, clock=clock)
        self.out_dir = Path(out_dir)
        self.ctl_witness = BusWitness(self.drives.bus)
        self.drives.bus = self.ctl_witness
        self.emu_witness = BusWitness(self.emulator.bus)
        self.emulator.bus = self.emu_witness
        self.emu_logger = CanLogger(self.out_dir / "emulator.log")
        self.truth: list[tuple[float, float, float, float, float, float]] = []
        node = self.emulator

        def hook(t_s: float, msg: can.Message, sent: bool) -> None:
            self.emu_logger.write(msg, t_s, is_rx=not sent)
            if sent and (msg.arbitration_id & 0x1F) == _ENCODER_CMD:
                wl, wr = node.wheel_speeds_radps
                self.truth.append((t_s, *node.pose, wl, wr))

        node.frame_hook = hook

    def emulator_logs(self, key: FrameKey) -> bool:
        """Whether the emulator node reports this witnessed frame to its frame hook.

        Everything it sends; of what it receives, frames for its node ids
        except drive->host frames (its own kind, an echo or a node with a
        clashing id), which it counts as ignored without reporting.
        """
        is_rx, arb, ext, rtr, data = key
        if not is_rx:
            return True
        if ext or (arb >> 5) not in self.emulator.node_ids:
            return False
        msg = can.Message(arbitration_id=arb, is_extended_id=ext, is_remote_frame=rtr, data=data,
                          dlc=len(data))
        try:
            dec = self.emulator.codec.decode(msg)
        except DecodeError:
            return True
        if dec is None:
            return True
        return dec.is_request or self.emulator.codec.is_host_to_drive(dec.cmd)

    def close(self) -> None:
        """Close as the plant does, then the witnesses, the emulator log and ``truth.csv``."""
        try:
            super().close()
        finally:
            self.ctl_witness.shutdown()
            self.emu_witness.shutdown()
            self.emu_logger.close()
            write_truth(self.out_dir / "truth.csv", self.truth)


def write_truth(path: Path, rows: list[tuple[float, float, float, float, float, float]]) -> None:
    """``truth.csv`` in the layout ``difftrack emulator --truth`` writes."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t_mono_s,x1_m,x2_m,theta_rad,wheel_left_radps,wheel_right_radps\n")
        for row in rows:
            fh.write(",".join(repr(v) for v in row) + "\n")


class CampaignBusPlant(BusPlant):
    """:class:`~hil_sim.plants.BusPlant` with a witness under the drive client.

    ``echo_free_witness()`` is what the drive client saw minus its own
    frames looped back by the bus (``udp`` loops every frame back; the
    client recognises and neither logs nor counts them as received).
    """

    _capture: Captured | None = None

    def __init__(self, config: object, bus_spec: str, out_dir: Path, *,
                 clock: Callable[[], float]) -> None:
        super().__init__(config, bus_spec, out_dir, clock=clock)
        self.witness = BusWitness(self.drives.bus)
        self.drives.bus = self.witness
        if self._capture is not None:
            self._capture.plant = self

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

    def close(self) -> None:
        """Close as the plant does, then the witness."""
        try:
            super().close()
        finally:
            self.witness.shutdown()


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
    """

    def __init__(self, *, period_s: float = 1.0, lost_start_s: float | None = None,
                 lost_duration_s: float | None = None) -> None:
        self.period_s = period_s
        self.lost_start_s = lost_start_s
        self.lost_duration_s = lost_duration_s
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._next_s: float | None = None
        self.sent = 0
        self.suppressed = 0

    def due(self, now_s: float) -> list[bytes]:
        """Heartbeat datagrams due at ``now_s``."""
        if self._next_s is None:
            self._next_s = now_s
        out: list[bytes] = []
        while self._next_s <= now_s + 1e-9:
            if in_window(self._next_s, self.lost_start_s, self.lost_duration_s):
                self.suppressed += 1
            else:
                msg = self.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                out.append(msg.pack(self.mav))
                self.mav.seq = (self.mav.seq + 1) % 256
                self.sent += 1
            self._next_s += self.period_s
        return out


def mavlink_sections(robot: RobotConfig, controller: ControllerConfig,
                     failsafe: FailsafeConfig) -> dict[str, Any]:
    """The configuration sections the endpoint's default parameter table reads."""
    return {"controller": controller, "robot": robot, "failsafe": failsafe}


# ---------------------------------------------------------------------- loop


class CampaignLoop(FirmwareLoop):
    """The firmware loop with the campaign's operator and, optionally, a ground-station link.

    Parameters
    ----------
    robot, controller_cfg, failsafe_cfg, reference, start_pose
        As :class:`~firmware_model.loop.FirmwareLoop`.
    operator
        Decides the operator's requests each cycle (the harness's own script
        must be empty).
    gcs
        A simulated ground station; with it, a MAVLink endpoint is serviced
        once per cycle before the loop steps and its ``gcs_last_seen_s`` is
        the cycle's ``gcs_heartbeat_time_s``.
    loop_options
        Keyword arguments the harness passes to ``FirmwareLoop`` (forwarded
        as they are: the loop's options are still growing, and the campaign
        must run the loop exactly as the harness configures it).
    """

    def __init__(self, robot: RobotConfig, controller_cfg: ControllerConfig, failsafe_cfg: FailsafeConfig,
                 reference: Reference, start_pose: tuple[float, float, float], *, operator: Operator,
                 gcs: SimulatedGcs | None = None, loop_options: dict[str, Any] | None = None) -> None:
        super().__init__(robot, controller_cfg, failsafe_cfg, reference, start_pose, **(loop_options or {}))
        self.operator = operator
        self.gcs = gcs
        self.transport: MemoryTransport | None = None
        self.endpoint: MavlinkEndpoint | None = None
        self._status = VehicleStatus()
        self._now_s = 0.0
        if gcs is not None:
            self.transport = MemoryTransport()
            table = ParameterTable.from_sections(mavlink_sections(robot, controller_cfg, failsafe_cfg))
            self.endpoint = MavlinkEndpoint(MavlinkConfig(), table, transport=self.transport,
                                            wall_clock=lambda: 1.7e9 + self._now_s)

    def step(self, inp: LoopInputs) -> LoopOutputs:
        """Service the ground-station link, let the operator decide, then run the cycle."""
        now = inp.now_s
        self._now_s = now
        gcs_t = inp.gcs_heartbeat_time_s
        if self.endpoint is not None and self.gcs is not None and self.transport is not None:
            for datagram in self.gcs.due(now):
                self.transport.push(datagram)
            self.endpoint.service(now, self._status)
            gcs_t = self.endpoint.gcs_last_seen_s
        probe = SupervisorInput(now, inp.drives, inp.consecutive_overruns, gcs_t,
                                inp.guided_setpoint_time_s, NO_REQUESTS)
        # The frozen-encoder history lives in the supervisor: its last cycle's view.
        triggers = tuple(name for name, _ in failsafe_triggers(
            self.supervisor.config, probe, require_closed_loop=True,
            encoder_frozen_s=self.supervisor.encoder_frozen_s))
        request = self.operator.decide(now, self.supervisor.state, triggers, inp.drives)
        out = super().step(dataclasses.replace(
            inp, gcs_heartbeat_time_s=gcs_t, requests=inp.requests if request is None else request))
        st = out.status
        self._status = VehicleStatus(armed=st.state in ARMED_STATES,
                                     mode=MODE_AUTO if st.state is State.AUTO else MODE_HOLD,
                                     failsafe=st.state is State.FAILSAFE, estop=st.state is State.ESTOP,
                                     x1_m=st.x1_est_m, x2_m=st.x2_est_m, theta_rad=st.theta_est_rad)
        return out

    def close(self) -> None:
        """Close the endpoint, if any."""
        if self.endpoint is not None:
            self.endpoint.close()


# ---------------------------------------------------------------------- scheduler


class OverrunScheduler(LockstepScheduler):
    """Lockstep time with injected overruns: in the window, ``skip`` slots are skipped after each cycle.

    What the wall-clock scheduler does after a real overrun, reproduced on
    purpose: the slots already past are skipped, the next cycle gets the
    later time, counts an overrun, and ``consecutive_overruns`` grows while
    every cycle overruns.
    """

    def __init__(self, period_s: float, *, window_start_s: float, window_duration_s: float | None,
                 skip: int = 1) -> None:
        super().__init__(period_s)
        self.window_start_s = window_start_s
        self.window_duration_s = window_duration_s
        self.skip = skip
        self.injected_overruns = 0

    def run(self, cycle: Cycle, max_cycles: int | None = None) -> TimingLog:
        """Run ``cycle(now_s, slot)`` on the slot grid, skipping slots inside the window."""
        log = TimingLog(max_cycles or self._capacity, self.period_s, "sim")
        self.timing = log
        slot = done = pending = consecutive = 0
        while max_cycles is None or done < max_cycles:
            now = self.start_s + slot * self.period_s
            if pending:
                log.add_overrun(pending)
                consecutive += 1
                pending = 0
                self.injected_overruns += 1
            else:
                consecutive = 0
            self.consecutive_overruns = consecutive
            self._k = slot
            log.begin_cycle(slot, now, 0.0)
            keep = cycle(now, slot)
            log.end_cycle(math.nan)
            done += 1
            if not keep:
                break
            slot += 1
            if in_window(now, self.window_start_s, self.window_duration_s):
                slot += self.skip
                pending += self.skip
        self._k = slot
        return log


# ---------------------------------------------------------------------- the swap


@dataclass(slots=True)
class Captured:
    """The campaign objects the harness built during one run."""

    plant: Any = None
    loop: CampaignLoop | None = None
    scheduler: LockstepScheduler | None = None
    extra: dict[str, Any] = field(default_factory=dict)


#: Called with the harness's ``FirmwareLoop`` arguments: the five positional ones and its keyword options.
LoopFactory = Callable[[tuple[Any, ...], dict[str, Any]], CampaignLoop]


@contextmanager
def campaign_harness(*, emulated_plant: bool = False, bus_plant: bool = False,
                     loop_factory: LoopFactory | None = None,
                     scheduler_factory: Callable[[float], LockstepScheduler] | None = None) -> Iterator[Captured]:
    """Run :func:`hil_sim.harness.run` with the campaign's plant, loop and scheduler.

    Yields a :class:`Captured` that holds what was built once the run has
    started. The harness's names are restored on exit, whatever happened.
    """
    import hil_sim.harness as harness

    cap = Captured()
    saved: dict[str, Any] = {}

    def swap(name: str, value: Any) -> None:
        saved[name] = getattr(harness, name)
        setattr(harness, name, value)

    if emulated_plant:
        def make_plant(*args: Any, **kwargs: Any) -> CampaignPlant:
            cap.plant = CampaignPlant(*args, **kwargs)
            return cap.plant
        swap("EmulatedPlant", make_plant)
    if bus_plant:
        swap("BusPlant", type("CapturedBusPlant", (CampaignBusPlant,), {"_capture": cap}))
    if loop_factory is not None:
        def make_loop(*args: Any, **options: Any) -> CampaignLoop:
            cap.loop = loop_factory(args, options)
            return cap.loop
        swap("FirmwareLoop", make_loop)
    if scheduler_factory is not None:
        def make_scheduler(period_s: float) -> LockstepScheduler:
            cap.scheduler = scheduler_factory(period_s)
            return cap.scheduler
        swap("LockstepScheduler", make_scheduler)
    try:
        yield cap
    finally:
        for name, value in saved.items():
            setattr(harness, name, value)
        if cap.loop is not None:
            cap.loop.close()
