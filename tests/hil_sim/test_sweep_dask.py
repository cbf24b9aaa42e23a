"""``difftrack sweep`` on real Dask clusters: a scheduler and workers of its own, and the embedded one.

A cluster as a user starts one (``dask scheduler``, two ``dask worker``
processes, on 127.0.0.1 and ports of this test's own) runs a small sweep
through ``--scheduler``; one worker is killed mid-sweep and every run is
still recorded once. The same sweep on one and on two embedded workers (and
in-process) gives the same rows. The sweeps run as the command a user types,
in their own processes.
"""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest

BIN = Path(sys.executable).parent

SPEC = """
seed = 21
samples = {samples}
plant = "realistic"
timeout_s = 120
fields = ["tracking.rms_cross_track_error_m", "estimated_tracking.rms_cross_track_error_m", "status.outcome"]
pass = ["status.outcome == 'completed'"]
[base.scenario]
duration_s = {duration}
[[axes]]
key = "controller.period_s"
grid = [0.05, 0.1]
[[axes]]
key = "emulator.wheel_radius_scale[0]"
normal = {{ mean = 1.0, std = 0.02 }}
[[axes]]
key = "emulator.encoder_pos_noise_counts"
uniform = {{ low = 0.0, high = 2.0 }}
"""


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def without_wall_time(path: Path) -> list[dict[str, str]]:
    """The rows sorted by id, less ``wall_s`` (the one column that is not a function of the run)."""
    return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in rows(path)), key=lambda r: r["id"])


def sweep_cmd(spec: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hil_sim.cli", "sweep", str(spec), "--out", str(out), "--no-plots", *extra]


def wait_for(path: Path, text: str, proc: subprocess.Popen[bytes], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise AssertionError(f"{proc.args} exited {proc.returncode}:\n{path.read_text(errors='replace')}")
        time.sleep(0.1)
    raise AssertionError(f"no {text!r} in {path} after {timeout_s} s:\n{path.read_text(errors='replace')}")


def listening(pid: int) -> list[str]:
    return [f"{c.laddr.ip}:{c.laddr.port}" for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """``dask scheduler`` and two ``dask worker --no-nanny`` on 127.0.0.1, ports of this test's own."""
    port = free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen[bytes]] = []
    logs: list[Path] = []
    try:
        log = tmp_path / "scheduler.log"
        logs.append(log)
        procs.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                                      stdout=subprocess.DEVNULL, stderr=open(log, "wb")))  # noqa: SIM115
        wait_for(log, "Scheduler at", procs[0])
        for i in range(2):
            log = tmp_path / f"worker{i}.log"
            logs.append(log)
            # --no-nanny: the worker is this process, so killing it kills the worker for good.
            procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--host", "127.0.0.1",
                                           "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                           "--dashboard-address", "127.0.0.1:0", "--name", f"w{i}"],
                                          stdout=subprocess.DEVNULL, stderr=open(log, "wb")))  # noqa: SIM115
        for p, log in zip(procs[1:], logs[1:], strict=True):
            wait_for(log, "Registered to", p)
        yield address, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            if p.stderr is not None:
                p.stderr.close()


def test_sweep_on_a_scheduler_survives_a_killed_worker_with_every_run_once(
        cluster: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path) -> None:
    address, procs = cluster
    # Everything the cluster listens on is loopback.
    for p in procs:
        for where in listening(p.pid):
            assert where.startswith("127.0.0.1:"), (p.args, where)
    spec = tmp_path / "spec.toml"
    samples, total = 30, 60  # 2 periods x 30 samples of 2 s each
    spec.write_text(SPEC.format(samples=samples, duration=2.0))
    out = tmp_path / "out"
    err = open(tmp_path / "sweep.err", "wb")  # noqa: SIM115
    sweep = subprocess.Popen(sweep_cmd(spec, out, "--scheduler", address), stdout=subprocess.PIPE, stderr=err)
    try:
        deadline = time.monotonic() + 120
        done_at_kill = 0
        while time.monotonic() < deadline and sweep.poll() is None:
            if (out / "results.csv").exists():
                done_at_kill = len(rows(out / "results.csv"))
                if done_at_kill >= 4:
                    break
            time.sleep(0.05)
        victim = procs[2]
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        stdout, _ = sweep.communicate(timeout=300)
    finally:
        if sweep.poll() is None:
            sweep.kill()
            sweep.wait()
        err.close()
    log = (tmp_path / "sweep.err").read_text(errors="replace")
    assert sweep.returncode == 0, (stdout, log)
    assert 4 <= done_at_kill < total, "the worker must die while the sweep is running"
    got = rows(out / "results.csv")
    ids = [r["id"] for r in got]
    assert len(ids) == total and len(set(ids)) == total  # every run recorded, and once
    assert all(r["error"] == "" and r["status.outcome"] == "completed" for r in got)
    assert f"Dask scheduler {address}, 2 workers at start" in log


def test_sweep_rows_are_the_same_on_one_and_two_workers_and_in_process(tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(samples=4, duration=1.0))
    env = {**os.environ}
    env.pop("DIFFTRACK_SCHEDULER", None)  # the embedded cluster, whatever the caller's environment
    outs = {}
    for workers in ("1", "2", "0"):
        outs[workers] = tmp_path / f"w{workers}"
        done = subprocess.run(sweep_cmd(spec, outs[workers], "--workers", workers, "--no-progress"),
                              capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stderr
    one, two, here = (without_wall_time(outs[w] / "results.csv") for w in ("1", "2", "0"))
    assert len(one) == 8 and all(r["error"] == "" for r in one)
    assert one == two == here
