"""``difftrack bench speed``: controller compute time, what a HIL run costs per cycle, peak memory.

Measured, on one core (one process, no workers), on the default scenario
(figure-eight at 0.3 m/s from the default 0.1 m offset):

- **controller compute**: each controller's ``step`` + ``applied`` per
  period (``time.perf_counter_ns``), in closed loop with the wheel limiter
  and the exact plant (6) at T = 0.05 s; median and p99 in microseconds,
  and the lockstep throughput of that loop (cycles/s);
- **estimator compute**: the estimate phase per cycle with ``[localisation]``
  on and an external pose at 10 Hz, beside the controller's in the same
  rounds, and their ratio (target 1.0: :mod:`hil_sim.bench.speed_estimator`);
- **full stack**, at T = 0.01 and 0.05 s, per cycle, four loops run
  interleaved in this process (best of 3 each): the controller alone with
  the exact plant (the target's denominator), the firmware loop
  (:class:`firmware_model.loop.FirmwareLoop`: odometry, supervisor,
  controller, limits) with the exact plant, the full stack (that loop
  against the emulated drives over the CAN codec on the in-process bus:
  :class:`hil_sim.plants.EmulatedPlant`, lockstep, its ``can.log``
  written), and the whole harness (:func:`hil_sim.harness.run`: plus the
  trace, the truth, the metrics); their ratios;
- **bus per frame**: python-can's ``virtual`` (with and without
  ``preserve_timestamps``) against the bench's lockstep bus;
- **the floor**: the least a frame costs through python-can's ``Message``
  and the lockstep bus, times the frames a cycle carries, and the emulated
  physics' least per cycle, against what the full stack's ratio target
  allows beyond the firmware loop (:mod:`hil_sim.bench.speed_floor`);
- **emulator integration**: the closed-form integration and 1 ms sub-steps
  against a 0.1 ms sub-step reference (position difference over a run), and
  the emulator's time per cycle with each; the physics alone per interval
  between two events of 10, 50 and 200 ms;
- **drive families**: the full stack per cycle on each drive family
  (ODrive CANSimple, CiA 402 over CANopen) side by side
  (:mod:`hil_sim.bench.speed_families`);
- **peak memory**: ``tracemalloc`` peak of a full-stack run, and the
  process's peak RSS (``resource.getrusage``);
- **profile**: ``cProfile`` of the full stack at both periods, own time by
  component and the functions with the most of it.

Results: ``speed.json`` and ``speed.md`` (in ``--out``). Timings vary with the
machine and its load; the ratios, measured side by side in one run, carry
over. The test suite runs ``--quick`` and checks what is measured, not how
fast.

Rooms: the timed loops in :mod:`hil_sim.bench.speed_loops`, the bus and the
emulator in :mod:`hil_sim.bench.speed_plant`, memory and the profile in
:mod:`hil_sim.bench.speed_profile`, the tables in
:mod:`hil_sim.bench.speed_report`; this module runs them and writes the results.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

from hil_sim.bench.speed_estimator import TARGET_ESTIMATOR_OVER_CONTROLLER, estimator_compute
from hil_sim.bench.speed_families import family_costs
from hil_sim.bench.speed_floor import measure_floor
from hil_sim.bench.speed_loops import CONTROLLERS, controller_compute, full_stack
from hil_sim.bench.speed_plant import bus_costs, integration_accuracy, physics_per_interval
from hil_sim.bench.speed_profile import peak_memory, profile_full_stack
from hil_sim.bench.speed_recording import recording_cost, recording_markdown
from hil_sim.bench.speed_report import markdown

FULL_STACK_PERIODS = (0.01, 0.05)
#: Repetitions of the recording rows (best of): two runs of one way differ here by more than the 3 % target.
RECORDING_REPEATS = 21
TARGET_FULL_STACK_CPS = 5000.0
TARGET_COMPUTE_MEDIAN_US = 50.0
#: The full stack's time per cycle over the firmware loop's alone with the exact plant, at most (issue 31).
TARGET_FULL_OVER_LOOP = 2.0
#: The firmware loop's time per cycle over the controller's alone with the exact plant, at most (issue 31).
TARGET_LOOP_OVER_CONTROLLER = 2.0


def run_bench(out_dir: Path, *, quick: bool, progress: bool) -> dict[str, Any]:
    """Every measurement; writes ``speed.json`` and ``speed.md`` to ``out_dir``."""
    steps, repeats = (60, 1) if quick else (400, 5)
    duration = 1.0 if quick else 20.0
    t0 = time.monotonic()

    def say(msg: str) -> None:
        if progress:
            sys.stderr.write(f"\rbench speed: {msg:<60}")
            sys.stderr.flush()

    compute = []
    for name in CONTROLLERS:
        say(f"controller compute: {name}")
        compute.append(controller_compute(name, steps=steps, repeats=repeats))
    say("estimator compute")
    estimator = estimator_compute(steps=steps, repeats=repeats)
    stack = []
    for T in FULL_STACK_PERIODS:
        say(f"full stack, T = {T} s")
        stack.append(full_stack(T, duration, repeats=1 if quick else 3))
    families = []
    for T in FULL_STACK_PERIODS:
        say(f"drive families, T = {T} s")
        families.append(family_costs(T, duration, repeats=1 if quick else 3))
    say("bus per frame")
    buses = bus_costs(2_000 if quick else 20_000, 1 if quick else 3)
    integration = []
    for T in FULL_STACK_PERIODS:
        say(f"emulator integration, T = {T} s")
        integration.append(integration_accuracy(T, duration))
    say("emulator physics per interval")
    physics = physics_per_interval(50 if quick else 500)
    say("the floor: a frame, a cycle's physics")
    floor = measure_floor(stack, FULL_STACK_PERIODS, duration, quick=quick, target=TARGET_FULL_OVER_LOOP)
    say("peak memory")
    memory = peak_memory(duration)
    say("profile")
    profiles = [profile_full_stack(T, duration, 25) for T in FULL_STACK_PERIODS]
    say("recording (run.mcap, live view)")
    recording = [recording_cost(T, duration, 1 if quick else RECORDING_REPEATS) for T in FULL_STACK_PERIODS]
    if progress:
        sys.stderr.write("\n")
    doc = {
        "meta": {"command": "difftrack bench speed" + (" --quick" if quick else ""), "quick": quick,
                 "wall_time_s": time.monotonic() - t0, "python": sys.version.split()[0],
                 "machine": platform.machine(), "processor": platform.processor() or None,
                 "steps_per_run": steps, "repeats": repeats, "full_stack_duration_s": duration,
                 "targets": {"full_stack_cycles_per_s": TARGET_FULL_STACK_CPS,
                             "controller_compute_median_us": TARGET_COMPUTE_MEDIAN_US,
                             "full_stack_over_firmware_loop": TARGET_FULL_OVER_LOOP,
                             "firmware_loop_over_controller": TARGET_LOOP_OVER_CONTROLLER,
                             "estimator_over_controller": TARGET_ESTIMATOR_OVER_CONTROLLER}},
        "controller_compute": compute,
        "estimator_compute": estimator,
        "full_stack": stack,
        "drive_families": families,
        "bus_per_frame": buses,
        **floor,
        "emulator_integration": integration,
        "physics_per_interval": physics,
        "memory": memory,
        "profile_full_stack_T0.01": profiles[0]["top"],
        "profiles": profiles,
        "recording": recording,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "speed.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out_dir / "speed.md").write_text(markdown(doc) + "\n".join(recording_markdown(recording)) + "\n",
                                      encoding="utf-8")
    return doc


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options beyond ``--out``, ``--quick``, ``--no-progress``."""


def run(args: argparse.Namespace) -> int:
    """``difftrack bench speed``."""
    doc = run_bench(Path(args.out), quick=args.quick, progress=not args.no_progress)
    worst = max(doc["controller_compute"], key=lambda c: c["compute_median_us"])
    ratios = "; ".join(f"T = {s['period_s']} s: full stack / firmware loop {s['full_stack_over_firmware_loop']:.2f}x "
                       f"(paired {s['paired']['full_stack_over_firmware_loop']:.2f}x), firmware loop / controller "
                       f"{s['firmware_loop_over_controller']:.2f}x (paired "
                       f"{s['paired']['firmware_loop_over_controller']:.2f}x)" for s in doc["full_stack"])
    est = doc["estimator_compute"]
    floors = "; ".join(f"T = {f['period_s']} s: floor {f['floor_us']:.1f} us a cycle ({f['frames_per_cycle']:.1f} "
                       f"frames x {f['frame_logged_floor_us']:.2f} us + {f['physics_floor_us']:.1f} us physics), "
                       f"{f['floor_over_allowed']:.2f}x the {f['allowed_us']:.1f} us the "
                       f"{TARGET_FULL_OVER_LOOP:g}x target allows" for f in doc["floor"])
    print(f"bench speed: slowest controller median {worst['compute_median_us']:.1f} us ({worst['controller']}); "
          f"estimator median {est['estimate']['median_us']:.1f} us, "
          f"{est['estimator_over_controller']:.2f}x the controller's {est['controller_compute']['median_us']:.1f} us; "
          f"{ratios}; {floors}; results in {args.out}/speed.md, speed.json")
    return 0
