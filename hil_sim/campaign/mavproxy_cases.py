"""The fault campaign's MAVProxy row: a whole parameter file written from a real ground station in AUTO.

``param_file_mavproxy``
    ``difftrack emulator`` and ``difftrack controller --mavlink`` run at
    T = 10 ms; the ground station is MAVProxy (``mavproxy.py``, driven on
    its console as a person would: :class:`~hil_sim.campaign.mavproxy_station.MavproxyProcess`).
    It fetches the parameters, arms, selects AUTO, then ``param load``-s a
    file of the controller's gains (every ``CTL_POLE_*``) once a second,
    :data:`PARAM_FILE_LOADS` times, alternating the gains 1 % off
    (:data:`PARAM_FILE_FACTOR`) and back, as MAVProxy's ``param load`` or
    QGC's "load from file" writes a tuned set: each load one PARAM_SET per
    changed parameter, back to back. The same timing bounds and checks as
    the other ground-station rows (:func:`~hil_sim.campaign.gcs_cases.judge_row`),
    and: every load's parameters changed (MAVProxy's ``Loaded N parameters
    ... (changed N)``), every set accepted by the vehicle (``param_sets_accepted``)
    and switched in (``param_changes``), the path's end reached.

Without MAVProxy installed (it comes with ``pip install 'difftrack[test]'``)
the row fails on its first check, saying so.
"""

from __future__ import annotations

import re
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil_sim.campaign.cases import Case
from hil_sim.campaign.gcs_cases import GCS_CASE_SETUP, PROCESS_NICE, controller_argv, emulator_config, judge_row
from hil_sim.campaign.mavproxy_station import MavproxyProcess, mavproxy_script
from hil_sim.campaign.process_rows import base_row, finish_row
from hil_sim.campaign.procs import Children, emulator_argv, free_udp_ports, wait_until
from hil_sim.run_config import RunConfig
from link.mavlink.param_table import DEFAULT_SPECS, read_key

#: Loads of the file, one a second once the robot is in AUTO.
PARAM_FILE_LOADS = 8
#: The gains of every other load: the robot's, times this.
PARAM_FILE_FACTOR = 1.01
#: T = 10 ms, on a path that outlasts the loads (they start 1 s into AUTO and take 8 s).
PARAM_FILE_SETUP = ("controller.period_s=0.01", "scenario.duration_s=14.0")
#: The gains written: the controller's poles, as a tuned set would change them.
GAIN_PREFIX = "CTL_POLE_"
_LOADED = re.compile(r"Loaded (\d+) parameters from .+? \(changed (\d+)\)")


@dataclass
class ParamFileStation:
    """What MAVProxy was asked and what it printed (``loaded``: ``(parameters, changed)`` per load)."""

    gains: dict[str, float]
    connected: bool = False
    fetched: bool = False
    in_auto: bool = False
    loads_sent: int = 0
    loaded: list[tuple[int, int]] = field(default_factory=list)
    t_done: float | None = None


def gain_files(config: RunConfig, home: Path) -> tuple[dict[str, float], tuple[Path, Path]]:
    """The robot's gains by parameter name, and the two files ``param load`` alternates (off, back)."""
    sections = {"controller": config.controller, "robot": config.robot, "failsafe": config.failsafe}
    gains = {s.name: float(read_key(sections, s.key)) for s in DEFAULT_SPECS if s.name.startswith(GAIN_PREFIX)}
    off, back = home / "gains-off.parm", home / "gains.parm"
    off.write_text("".join(f"{n} {v * PARAM_FILE_FACTOR:.6f}\n" for n, v in gains.items()), encoding="utf-8")
    back.write_text("".join(f"{n} {v:.6f}\n" for n, v in gains.items()), encoding="utf-8")
    return gains, (off, back)


def _drive(mp: MavproxyProcess, station: ParamFileStation, files: tuple[Path, Path], cap_s: float) -> None:
    """Connect, fetch, arm, AUTO, the loads once a second, then wait for the path's end (or the cap)."""
    idle = lambda: None  # noqa: E731 - the vehicle is another process: nothing to pump
    station.connected = mp.wait_for(["online system 1"], 30.0, idle)
    station.fetched = station.connected and mp.wait_for(["Received", "parameters"], 30.0, idle)
    if not station.fetched:
        return
    mark = mp.mark()
    mp.send("arm throttle")
    if not mp.wait_for(["COMPONENT_ARM_DISARM: ACCEPTED"], 15.0, idle, since=mark):
        return
    mark = mp.mark()
    mp.send("mode AUTO")
    station.in_auto = mp.wait_for(["Mode AUTO"], 10.0, idle, since=mark)
    if not station.in_auto:
        return
    mp.pump_for(1.0, idle)
    for i in range(PARAM_FILE_LOADS):
        mp.send(f"param load {files[i % 2].resolve()}")  # (MAVProxy runs in its home directory)
        station.loads_sent += 1
        mp.pump_for(1.0, idle)
    if mp.wait_for(["path complete"], cap_s, idle):
        station.t_done = time.monotonic()


def _findings(station: ParamFileStation, report: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, bool]]:
    """Every load changed every gain; every set accepted and switched in; the path's end reached."""
    mav = (report or {}).get("mavlink") or {}
    progress = float(((report or {}).get("status") or {}).get("progress") or 0.0)
    n = len(station.gains)
    written = sum(changed for _, changed in station.loaded)
    figures = {"param_file": {"gains": n, "loads_sent": station.loads_sent, "loads_printed": station.loaded,
                              "sets_written": written, "param_sets_accepted": mav.get("param_sets_accepted"),
                              "param_changes": mav.get("param_changes"), "param_builds": mav.get("param_builds"),
                              "progress": progress},
               "fault_count": written}
    checks = {"MAVProxy connected, fetched the parameters, armed, AUTO": station.in_auto,
              f"{PARAM_FILE_LOADS} loads, each changing all {n} gains": station.loads_sent == PARAM_FILE_LOADS
              and station.loaded == [(n, n)] * PARAM_FILE_LOADS,
              "every set accepted (param_sets_accepted)": int(mav.get("param_sets_accepted") or 0) >= written > 0,
              "the path's end reached": progress >= 1.0}
    return figures, checks


def run_param_file(case: Case, out_dir: Path, *, quick: bool, port: int) -> dict[str, Any]:
    """The row (see the module docstring): emulator and controller on ``udp:port``, MAVProxy the station."""
    overrides = (*GCS_CASE_SETUP, *PARAM_FILE_SETUP)
    if mavproxy_script() is None:
        row = base_row(case, list(overrides))
        row.update(error="MAVProxy (mavproxy.py) is not installed: pip install 'difftrack[test]'")
        return finish_row(row, {"MAVProxy installed": False})
    cfg_path, config = emulator_config(out_dir, overrides)
    home = out_dir / "mavproxy"
    home.mkdir()
    gains, files = gain_files(config, home)
    station = ParamFileStation(gains)
    [gcs_port] = free_udp_ports(1)
    bus, cap_s = f"udp:{port}", 30.0
    with Children(out_dir) as kids:
        emu = kids.start("emulator", emulator_argv(bus, cfg_path, out_dir, "emulator"), nice=PROCESS_NICE)
        if not wait_until(lambda: (out_dir / "emulator.ready").exists(), 30.0, alive=(emu,)):
            row = base_row(case, list(overrides))
            row.update(crashed=True, error="emulator did not start: " + emu.stderr()[-2000:])
            return finish_row(row, {"no crash": False})
        ctl = kids.start("controller", controller_argv(bus, f"udpout:127.0.0.1:{gcs_port}", out_dir / "controller",
                                                       cap_s, overrides), nice=PROCESS_NICE)
        mp = MavproxyProcess(f"udpin:127.0.0.1:{gcs_port}", home)
        try:
            _drive(mp, station, files, cap_s)
            station.loaded = [(int(a), int(b)) for a, b in _LOADED.findall(mp.output)]
            if station.t_done is not None:
                time.sleep(0.5)
                ctl.popen.send_signal(signal.SIGINT)  # a --mavlink run holds at the path's end until Ctrl-C
            rc_ctl = kids.wait(ctl, cap_s + 30.0)
        finally:
            mp.close()
        (out_dir / "mavproxy.out").write_text(mp.output, encoding="utf-8")
        rc_emu = kids.stop(emu)
        stderr = tuple(c.stderr() for c in kids.children)
    return judge_row(case, config, list(overrides), out_dir, lambda report: _findings(station, report),
                     (rc_ctl, rc_emu), stderr, station.t_done)
