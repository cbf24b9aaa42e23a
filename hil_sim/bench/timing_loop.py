"""One wall-clock loop run of ``difftrack bench timing``: its configuration, its policy, its figures.

The loop as ``difftrack run --clock wall --bus udp:PORT`` runs it (the
harness, the firmware loop, the drive client), the emulator in its own
process on the udp bus, optionally at SCHED_FIFO (inherited from the bench,
:func:`inherited_fifo`). Its figures come from the run's report: wake-up
lateness, overruns, late cycles, compute time, the sensor age at compute,
the sample-to-actuation delay and the bus load.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from firmware_model.loop import FirmwareLoop, LoopInputs
from firmware_model.supervisor_io import NO_REQUESTS, OperatorRequests, State
from link.runtime.operator import START_REQUEST

PERIOD_OVERRIDES: dict[float, tuple[str, ...]] = {
    0.001: ("emulator.encoder_period_s=0.001", "loop.sample_stream_period_s=0.001"),
}
"""Per period: at 1 ms the drives stream their encoders every 1 ms (an ODrive can)."""

LOOP_KEYS = ("cycles", "overruns", "skipped_slots", "lateness_p50_s", "lateness_p99_s",
             "lateness_p999_s", "lateness_max_s", "compute_p50_s", "compute_p99_s",
             "sensor_age_p50_s", "sensor_age_p99_s", "sensor_age_max_s", "late_cycles", "late_worst_s",
             "command_interval_p50_s", "command_interval_p99_abs_error_s", "watchdog_trips")
"""The figures of a run's ``timing`` report a loop run keeps."""


class ArmWhenReady:
    """The loop run's operator: "arm, AUTO" at the first cycle, and again while the first ones are refused.

    A run starts once both drives' heartbeats are heard. On a loaded machine
    one drive's first encoder estimate can come a few cycles later, and the
    arming at the first cycle is refused (``right encoder estimates never
    received``); with nothing more to ask, the run then ended after that one
    cycle. Here the request is repeated every ``retry_s`` while the
    supervisor is still DISARMED, for ``patience_s`` at most; once it left
    DISARMED (arming), nothing more is asked, so an arming that fails later
    ends the run as before.
    """

    def __init__(self, *, patience_s: float = 1.0, retry_s: float = 0.02) -> None:
        self.patience_s = patience_s
        self.retry_s = retry_s
        self._left_disarmed = False
        self._t_run_s = 0.0
        self._next_s = 0.0

    @property
    def pending(self) -> bool:
        """Another request may still come (the run does not stop on DISARMED meanwhile)."""
        return not self._left_disarmed and self._t_run_s <= self.patience_s

    def requests(self, t_run_s: float, loop: FirmwareLoop, inputs: LoopInputs) -> OperatorRequests:
        """"Arm, AUTO" at the first cycle and every ``retry_s`` after while still DISARMED, else none."""
        self._t_run_s = t_run_s
        if loop.supervisor.state is not State.DISARMED:
            self._left_disarmed = True
        if self._left_disarmed or t_run_s > self.patience_s or t_run_s < self._next_s - 1e-9:
            return NO_REQUESTS
        self._next_s = t_run_s + self.retry_s
        return START_REQUEST


def loop_config(overrides: list[str], period_s: float, cycles: int) -> Any:
    """The run configuration of one loop run: the period, a reference outlasting the run."""
    from hil_sim.run_config import load_config

    return load_config(None, [*PERIOD_OVERRIDES.get(period_s, ()), *overrides,
                              f"controller.period_s={period_s!r}",
                              f"scenario.duration_s={cycles * period_s + 5.0!r}"])


@contextmanager
def inherited_fifo(priority: int | None) -> Iterator[str]:
    """Run the block at SCHED_FIFO ``priority`` so that processes started in it inherit it; what happened.

    The policy of the calling thread is restored after. Fails soft (no
    privilege, no SCHED_FIFO on this platform): the block runs as it was.
    """
    if priority is None:
        yield "off"
        return
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        yield f"not applied: {type(exc).__name__}: {exc}"
        return
    try:
        yield f"SCHED_FIFO {priority}"
    finally:
        os.sched_setscheduler(0, policy, param)


def run_loop(config: Any, cycles: int, port: int, run_dir: Path, *, emulator_fifo: int | None = None) -> dict[str, Any]:
    """One wall-clock loop run against the emulator in its own process; its figures."""
    from hil_sim.errors import SimError
    from hil_sim.harness import RunOptions, run

    period = config.controller.period_s
    options = RunOptions(plant="realistic", clock="wall", bus=f"udp:{port}", out_dir=run_dir,
                         progress=False, plot=False, max_duration_s=(cycles - 0.5) * period)
    with inherited_fifo(emulator_fifo) as emulator_policy:
        try:
            result = run(config, options, operator=ArmWhenReady())
        except SimError as exc:
            return {"error": str(exc), "emulator_policy": emulator_policy}
    t = result.report["timing"]
    out: dict[str, Any] = {k: t.get(k) for k in LOOP_KEYS}
    out["overrun_pct"] = 100.0 * t["overruns"] / t["cycles"] if t["cycles"] else None
    out["options"] = t.get("options", {})
    out["sample_sync"] = t.get("sample_sync")
    out["delay"] = t.get("sample_to_actuation") or {}
    load = t.get("bus_load")
    out["bus_load_total"] = load["total_fraction"] if load else None
    out["emulator_policy"] = emulator_policy
    out["emulator_exit_code"] = result.report.get("emulator_exit_code")
    # Why a run ended before its cycles (a disarm, an estop): the supervisor's transitions.
    out["events"] = [f"{e['time_s']:.3f} s {e['from']} -> {e['to']}: {e['reason']}"
                     for e in result.report.get("events", [])[:20]]
    return out
