"""Run one wall-time process case, whichever module it lives in, into its directory: its table row.

The cases: :mod:`hil_sim.campaign.restart` (processes killed and
restarted), :mod:`hil_sim.campaign.gcs_cases` (the deployed controller with
the campaign as its ground station), :mod:`hil_sim.campaign.run_cases`
(``difftrack run`` killed or signalled).
"""

from __future__ import annotations

import json
import shutil
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil_sim.campaign.cases import Case
from hil_sim.campaign.controller_restart import run_controller_restart
from hil_sim.campaign.emulator_restart import run_emulator_restart
from hil_sim.campaign.gcs_cases import run_fragment_flood, run_mission_auto, run_param_flood, run_survey_auto
from hil_sim.campaign.mavproxy_cases import run_param_file
from hil_sim.campaign.process_rows import base_row, finish_row
from hil_sim.campaign.procs import free_udp_ports
from hil_sim.campaign.run_cases import run_killed, run_two_sigterms

CaseRunner = Callable[..., dict[str, Any]]
"""``runner(case, out_dir, *, quick, port) -> row``."""

#: The runner of each process case, by name (``cases.process_cases``).
RUNNERS: dict[str, CaseRunner] = {
    "controller_restart": run_controller_restart, "emulator_restart": run_emulator_restart,
    "mission_auto": run_mission_auto, "fragment_flood": run_fragment_flood, "param_flood": run_param_flood,
    "survey_auto": run_survey_auto, "param_file_mavproxy": run_param_file,
    "run_killed": run_killed, "run_two_sigterms": run_two_sigterms,
}


def run_process_case(case: Case, out_dir: Path, *, quick: bool, port: int | None = None) -> dict[str, Any]:
    """Run one process case into ``out_dir`` on ``udp:port``; its table row.

    Cases run side by side must be given distinct ports
    (:func:`~hil_sim.campaign.procs.free_udp_ports`); ``None`` picks one.
    """
    out_dir = Path(out_dir)
    if out_dir.exists():
        shutil.rmtree(out_dir)  # a trace left by an earlier run would be read as this run's progress
    out_dir.mkdir(parents=True)
    runner = RUNNERS[case.name]
    try:
        row = runner(case, out_dir, quick=quick, port=port if port is not None else free_udp_ports(1)[0])
    except Exception as exc:  # noqa: BLE001 - the orchestration itself failed: a failed row, not a crash of the bench
        row = base_row(case, [])
        row.update(crashed=True, error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        row = finish_row(row, {"case ran": False})
    (out_dir / "row.json").write_text(json.dumps(row, indent=1, default=str) + "\n", encoding="utf-8")
    return row
