"""Test helper: the robot's CiA 402 port and the emulated drives in lockstep on one in-process bus.

Not a test module. :class:`Rig` steps one control cycle at a time the way the
bench's plant does (the emulator advanced to the cycle's time, then the
port's ``sense``, then its ``act``), with no supervisor: the test chooses
each cycle's action.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import can

from firmware_model.robot_config import RobotConfig
from firmware_model.supervisor import DriveAction
from hil_sim.emulator.cia402.emulator import Cia402Emulator
from hil_sim.emulator.emulator_config import EmulatorConfig
from hil_sim.emulator.fault_config import FaultConfig
from hil_sim.emulator.lockstep_bus import LockstepBus
from link.cia402.config import Cia402Setup
from link.runtime.cia402_drives import Cia402Drives
from link.runtime.drive_port import PortHooks
from link.runtime.ports import Feedback

T = 0.05
_channels = itertools.count()


class Rig:
    """Port + emulator in lockstep (see the module docstring)."""

    def __init__(self, out_dir: Path, *, cfg: Cia402Setup | None = None, faults: FaultConfig | None = None,
                 channel: str | None = None, wrap_bus: Callable[[can.BusABC], can.BusABC] | None = None) -> None:
        self.cfg = cfg or Cia402Setup()
        self.channel = channel or f"cia402-rig-{next(_channels)}"
        self.t = 0.0
        self.emu_bus = LockstepBus(self.channel)
        self.peer = LockstepBus(self.channel)  # a third node on the bus: the test's own frames
        self.emu = Cia402Emulator(self.emu_bus, EmulatorConfig(), self.cfg, RobotConfig(), 1, fault_cfg=faults)
        self.port = Cia402Drives(f"virtual:{self.channel}", self.cfg, Path(out_dir) / "can.log", lockstep=True,
                                 hooks=PortHooks(bus=LockstepBus(self.channel), sim_clock=lambda: self.t,
                                                 settle=self.emu.advance, wrap_bus=wrap_bus))

    def sense(self) -> Feedback:
        """The emulator to now, then the port's sense."""
        self.emu.advance(self.t)
        return self.port.sense(self.t)

    def cycle(self, action: DriveAction = DriveAction.NONE, cmd: tuple[float, float] | None = None) -> Feedback:
        """One cycle at the current time; then the time moves on by T."""
        fb = self.sense()
        self.port.act(self.t, action, cmd)
        self.t = round(self.t + T, 9)
        return fb

    def run(self, n: int, action: DriveAction = DriveAction.NONE,
            cmd: tuple[float, float] | None = None) -> Feedback:
        """``n`` cycles of the same action; the last feedback."""
        fb = self.cycle(action, cmd)
        for _ in range(n - 1):
            fb = self.cycle(action if action is not DriveAction.REQUEST_ARM else DriveAction.NONE, cmd)
        return fb

    def armed(self, speed_radps: float = 0.0) -> Feedback:
        """Brought up, armed and confirmed, the wheels commanded at ``speed_radps``."""
        self.cycle()
        self.cycle(DriveAction.REQUEST_ARM, (0.0, 0.0))
        fb = self.run(4, DriveAction.STREAM, (speed_radps, speed_radps))
        assert all(f.closed_loop_confirmed for f in fb)
        return fb

    def send(self, cob_id: int, data: bytes, *, remote: bool = False, error: bool = False) -> None:
        """A frame from the test's own node."""
        self.peer.send(can.Message(timestamp=self.t, arbitration_id=cob_id, data=None if remote else data,
                                   is_remote_frame=remote,
                                   is_error_frame=error, is_extended_id=False, dlc=0 if remote else len(data)))

    def close(self) -> None:
        """Release both bus handles."""
        self.port.close()
        self.emu_bus.shutdown()
        self.peer.shutdown()
