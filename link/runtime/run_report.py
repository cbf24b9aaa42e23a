"""``report.json`` built from a finished run's parts (its shape: :class:`~link.runtime.report.RunReport`).

:func:`build_report` gathers, in the order the report is written, what the
run was (scenario, controller, plant, clock), how it ended
(:func:`~link.runtime.outcome.run_status`), what it tracked (the figures of
:class:`~link.runtime.figures.RunFigures`, and the sections the run's
observers give: the bench's true ``tracking``), the controller's counters,
the limits, the drives' and the ground station's sections, the timing and
the configuration as it ended.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, cast

from firmware_model.loop import FirmwareLoop
from link.busload import bus_load_section
from link.runtime.figures import RunFigures
from link.runtime.gcs import GcsBridge
from link.runtime.localisation_report import localisation_section
from link.runtime.outcome import run_status
from link.runtime.ports import DriveIO, Source
from link.runtime.report import RunReport
from link.runtime.runtime_config import RuntimeConfig
from link.runtime.scheduler import Scheduler
from link.runtime.timing import TimingLog, measured_delay, timing_section

#: The paper controller's improvements, in the order the report lists them.
IMPROVEMENTS = ("local_origin", "rejoin", "time_scaling")

#: Above this share of AUTO steps clipped by the wheel limits, the run says its gains are too fast.
SATURATION_WARN_FRACTION = 0.5


def reference_label(loop: FirmwareLoop, scenario_kind: str) -> str:
    """What the loop followed: the scenario, or an uploaded mission."""
    if loop.mission is not None:
        n = len(loop.mission.waypoints)
        return f"mission ({n} waypoint{'s' if n != 1 else ''})"
    return scenario_kind


def saturation_warning(saturated_steps: int, auto_steps: int, period_s: float) -> str | None:
    """A warning when the wheel limits clipped most steps in AUTO (``None`` otherwise).

    The poles of (12) and (16) are per step: a pole p is a time constant of
    -T / ln p, so the defaults (0.5-0.7), fit for T = 0.05 s (0.07-0.14 s),
    ask for 1.4-2.8 ms at T = 1 ms. On the emulated drives at T = 1 ms the
    limits clip 99.9 % of the steps with the defaults, and still 98 % with
    poles of 0.97-0.98 (the acceleration limit: the drives' 10 ms lag and
    their encoder noise seen every millisecond), while the exact plant
    clips 54 of 2,000 (measured with ``difftrack run --clock sim``).
    """
    if auto_steps <= 0 or saturated_steps <= SATURATION_WARN_FRACTION * auto_steps:
        return None
    return (f"the wheel limits (speed or acceleration) clipped {100.0 * saturated_steps / auto_steps:.1f} % of "
            f"the steps in AUTO: the robot went as the limiter let it, not as the law asked. At T = {period_s:g} s "
            f"the poles may be too fast (a pole p is a time constant of -T/ln p: move them towards 1) or the "
            f"feedback too slow or noisy for the period")


def build_report(config: RuntimeConfig, loop: FirmwareLoop, figures: RunFigures, *, plant: str, bus: str | None,
                 seed: int | None, max_duration_s: float | None, scheduler: Scheduler, port: DriveIO,
                 gcs: GcsBridge | None, timing_log: TimingLog, wall_s: float | None, trace_rows: int,
                 observed: Mapping[str, object], observer_outputs: tuple[str, ...] = (),
                 own_outputs: tuple[str, ...] = (), pose_sources: Sequence[Source] = ()) -> RunReport:
    """The run's report (see the module docstring).

    ``wall_s`` is the run's wall time (``None`` in simulated time: not
    reported); ``observed`` the sections the run's observers gave (one named
    as the report's own replaces it in place); ``observer_outputs`` the files
    they wrote, ``own_outputs`` the files the runner wrote beside the trace
    (``calibration.toml``).
    """
    cfg, fig = config, figures
    period = cfg.controller.period_s
    counters = loop.controller.counters()
    status = run_status(loop, fig.events, stopped_by=fig.stopped_by, max_duration_s=max_duration_s,
                        best_step=fig.best_step, tracked_steps=fig.estimated.steps)
    wall = wall_s is not None
    doc: dict[str, Any] = {
        "scenario": cfg.scenario.kind,
        "controller": cfg.controller.law,
        "controller_improvements": [name for name in IMPROVEMENTS
                                    if cfg.controller.law == "paper" and getattr(cfg.controller, name)],
        "period_s": period,
        "steps": fig.estimated.steps,
        "plant": plant,
        "clock": scheduler.clock_name,
        "bus": bus,
        "seed": seed,
        "completed": status["outcome"] == "completed",
        "status": status,
        "reference": {"label": reference_label(loop, cfg.scenario.kind),
                      "steps": loop.reference.n_steps, "mission": loop.mission is not None},
        "tracking": None,  # the truth's, where an observer knows it (the bench)
        "estimated_tracking": fig.estimated.section(period),
        "commutation": {"switches": counters.switches, "steps_full": counters.steps_full,
                        "steps_complementary": counters.steps_complementary,
                        "fallbacks": counters.fallbacks},
        "limits": {"saturated_steps": loop.saturated_steps, "peak_wheel_speed_radps": fig.peak_cmd,
                   "peak_demanded_wheel_speed_radps": fig.peak_demand,
                   "max_wheel_speed_radps": cfg.robot.max_wheel_speed_radps,
                   "warning": saturation_warning(loop.saturated_steps, loop.auto_steps, period)},
        "auto_start_s": (fig.t_auto - fig.t_first if fig.t_auto is not None and fig.t_first is not None
                         else None),
        "events": fig.events,
        "trace_rows": trace_rows,
        "trace_write_errors": fig.trace_write_errors,
        **port.report(),
    }
    timing = timing_section(timing_log, command_intervals_s=port.command_intervals_s(),
                            watchdog_trips=port.watchdog_trips(), sample_to_actuation=measured_delay(port),
                            bus_load=bus_load_section(doc.get("can"), cfg.drives))
    timing["options"] = scheduler.options_report
    doc["timing"] = timing
    if wall:
        doc["wall_time_s"] = wall_s
    if gcs is not None:
        doc["mavlink"] = gcs.report()
    localisation = localisation_section(loop.estimate, cfg.robot)
    if localisation is not None:
        localisation["sources"] = {source.name: source.report() for source in pose_sources}
        doc["localisation"] = localisation
    # The configuration as it ended: a ground station may have changed sections during the
    # run (its changes are listed under mavlink.parameter_log); the start is in run-config.toml.
    doc["config"] = (replace(cfg, **gcs.store.sections) if gcs is not None else cfg).as_dict()
    doc["outputs"] = ["report.json", "run-config.toml", "trace.csv", *(["timing.csv"] if wall else []),
                      *own_outputs, *port.outputs, *(gcs.outputs if gcs is not None else ()), *observer_outputs]
    doc.update(observed)
    return cast(RunReport, doc)
