"""Test helpers for the MAVLink endpoint: a loopback pymavlink ground station,
a bench that steps the endpoint in simulated time, and MAVProxy as a
subprocess driven through its stdin and gated on its output.

Every socket is on 127.0.0.1 with a port the OS picks, so tests never share
a port; MAVProxy's children are killed by PID in ``close()``.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2

from hil_sim.campaign.gcs_station import receive_mavlink
from hil_sim.campaign.mavproxy_station import MAVPROXY_MODULES, MavproxyProcess, mavproxy_script  # noqa: F401 - the tests' MAVProxy
from link.mavlink import MavlinkConfig, MavlinkEndpoint, ParameterTable, SectionStore, VehicleStatus
from link.mavlink.param_table import ApplyFn

GCS_SYSID, GCS_COMPID = 255, 190


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for MAVProxy's udpin)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LoopbackGcs:
    """A minimal ground station: a bound UDP socket plus a pymavlink parser.

    The endpoint runs ``udpout`` to :attr:`port`; the GCS learns the
    endpoint's address from the first datagram, as a real GCS does.
    """

    def __init__(self, sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = int(self.sock.getsockname()[1])
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.received: list[Any] = []

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def use_key(self, key: bytes, link_id: int = 0, timestamp: int | None = None) -> None:
        """Sign outgoing packets with pymavlink's own signing (and check incoming)."""
        sig = self.mav.signing
        sig.secret_key, sig.sign_outgoing, sig.link_id = key, True, link_id
        sig.timestamp = timestamp if timestamp is not None else int((time.time() - 1420070400) * 1e5)
        sig.allow_unsigned_callback = None

    def poll(self) -> list[Any]:
        new, peer = receive_mavlink(self.sock, self.mav)
        if peer is not None:
            self.peer = peer
        self.received.extend(new)
        return new

    def pack(self, msg: Any) -> bytes:
        buf: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg: Any) -> bytes:
        """Send ``msg``; returns the exact bytes (for replay tests)."""
        buf = self.pack(msg)
        self.send_raw(buf)
        return buf

    def send_raw(self, data: bytes) -> None:
        assert self.peer is not None, "the endpoint has not spoken yet"
        self.sock.sendto(data, self.peer)

    def of_type(self, kind: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == kind]

    def close(self) -> None:
        self.sock.close()


class Bench:
    """An endpoint and a loopback GCS, stepped together in simulated time.

    Requests the endpoint returns are collected in :attr:`requests`;
    :attr:`status` is what the "loop" reports each step.
    """

    def __init__(self, table: ParameterTable, *, apply: ApplyFn | None = None,
                 cfg_changes: dict[str, Any] | None = None, tlog_path: Path | None = None,
                 period_s: float = 0.05) -> None:
        self.gcs = LoopbackGcs()
        fields = {"url": self.gcs.url}
        fields.update(cfg_changes or {})
        self.cfg = MavlinkConfig(**fields)
        self.now_s = 0.0
        self.endpoint = MavlinkEndpoint(self.cfg, table, apply_params=apply, tlog_path=tlog_path,
                                        wall_clock=lambda: 1.7e9 + self.now_s)
        self.period_s = period_s
        self.status = VehicleStatus()
        self.requests: list[Any] = []

    def step(self, n: int = 1) -> list[Any]:
        new: list[Any] = []
        for _ in range(n):
            new.extend(self.endpoint.service(self.now_s, self.status))
            self.now_s += self.period_s
            self.gcs.poll()
        self.requests.extend(new)
        return new

    def until(self, predicate: Callable[[], bool], max_steps: int = 100) -> bool:
        for _ in range(max_steps):
            if predicate():
                return True
            self.step()
        return predicate()

    def wait_for(self, kind: str, max_steps: int = 40, where: Callable[[Any], bool] = lambda m: True) -> Any:
        """Step until the GCS got a ``kind`` message (after now) matching ``where``."""
        start = len(self.gcs.received)
        for _ in range(max_steps):
            for msg in self.gcs.received[start:]:
                if msg.get_type() == kind and where(msg):
                    return msg
            self.step()
        return None

    def connect(self) -> None:
        """Step until the GCS has heard the endpoint (and knows where to reply)."""
        assert self.until(lambda: self.gcs.peer is not None, 10)

    def close(self) -> None:
        self.endpoint.close()
        self.gcs.close()


def endpoint_bench(store: SectionStore, **cfg: object) -> Bench:
    """A connected :class:`Bench` whose parameter sets change ``store`` (``cfg``: ``[mavlink]`` changes)."""
    bench = Bench(ParameterTable.from_sections(store.sections), apply=store.apply, cfg_changes=dict(cfg))
    bench.connect()
    return bench


def finish_bench(bench: Bench) -> None:
    """Close ``bench``; fail if a handler raised or the endpoint caught an internal error."""
    counters = bench.endpoint.counters
    bench.close()
    assert counters.get("handler_errors", 0) == 0, counters
    assert counters.get("internal_errors", 0) == 0, counters


def command(bench: Bench, cmd: int, *params: float, confirmation: int = 0, target: int = 1) -> None:
    """COMMAND_LONG ``cmd`` with ``params`` (the rest 0) from the bench's ground station."""
    p = list(params) + [0.0] * (7 - len(params))
    bench.gcs.send(mavlink2.MAVLink_command_long_message(target, 1, cmd, confirmation, *p))


def acks(bench: Bench, cmd: int) -> list[int]:
    """The results of the COMMAND_ACKs of ``cmd`` the ground station got, in order."""
    return [a.result for a in bench.gcs.of_type("COMMAND_ACK") if a.command == cmd]


def texts(bench: Bench) -> list[str]:
    """The STATUSTEXTs the ground station got, in order."""
    return [t.text for t in bench.gcs.of_type("STATUSTEXT")]


def default_sections() -> dict[str, Any]:
    """The configuration sections the default parameter table reads."""
    from firmware_model.controller_config import ControllerConfig
    from firmware_model.failsafe_config import FailsafeConfig
    from firmware_model.robot_config import RobotConfig

    return {"controller": ControllerConfig(), "robot": RobotConfig(), "failsafe": FailsafeConfig()}
