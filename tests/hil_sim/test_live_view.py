"""``difftrack run --live``: a Foxglove WebSocket client receives the pose channel while the run goes on.

The client is the ``websockets`` package speaking the Foxglove WebSocket
protocol (subprotocol ``foxglove.sdk.v1``, formerly ``foxglove.websocket.v1``): it reads the server's ``advertise``,
subscribes to ``/pose/estimate`` and takes the binary message-data frames
(opcode 1: subscription id, log time in ns, the JSON). The run is the real
command line in its own process, on the exact plant at the wall clock, its
server on 127.0.0.1 at a port of the test's own. What is checked does not
depend on how loaded the machine is: the advertised rate, the messages'
spacing in the run's time (the log times they carry), that they arrive while
the run is still going, and that each is a pose.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import socket
import statistics
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import websockets

TOPIC = "/pose/estimate"
#: The protocol's name since the SDK (``foxglove.sdk.v1``, what it asks for) and before (what Foxglove offers too).
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
PERIOD_S = 0.05  # the default period: 20 Hz, under the live view's 50 Hz, so every cycle is sent


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _connect(url: str, proc: subprocess.Popen[bytes]) -> websockets.ClientConnection:
    """Connect once the run's server listens (the process imports and builds its parts first)."""
    for _ in range(600):
        try:
            return await websockets.connect(url, subprotocols=[websockets.Subprotocol(p) for p in SUBPROTOCOLS])
        except OSError:
            if proc.poll() is not None:
                break
            await asyncio.sleep(0.05)
    raise AssertionError(f"no live view on {url} (run exit code {proc.poll()})")


async def _watch(url: str, proc: subprocess.Popen[bytes]
                 ) -> tuple[dict[str, object], list[tuple[int, bool, bytes]], list[dict[str, object]]]:
    """TOPIC's advertised channel, each message of it (log time ns, run still going, JSON), the statuses."""
    received: list[tuple[int, bool, bytes]] = []
    statuses: list[dict[str, object]] = []
    channel: dict[str, object] = {}
    async with await _connect(url, proc) as ws:
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "status":
                        statuses.append(op)
                    for ch in op.get("channels", []) if op["op"] == "advertise" else []:
                        if ch["topic"] == TOPIC:
                            channel = ch
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
                elif frame[0] == 1:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    assert sub == 7
                    received.append((log_time, proc.poll() is None, bytes(frame[13:])))
        except websockets.ConnectionClosed:
            pass  # the run ended and stopped its server
    return channel, received, statuses


@pytest.mark.wall
def test_a_client_of_the_live_view_receives_the_pose_channel_at_the_advertised_rate(tmp_path: Path) -> None:
    port = _free_tcp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil_sim.cli", "run", "--plant", "ideal", "--clock", "wall", "--no-progress",
         "--no-plot", "--out", str(tmp_path / "run"), "--live", f"127.0.0.1:{port}",
         "--set", "scenario.duration_s=3.0", "--set", f"controller.period_s={PERIOD_S}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        channel, received, statuses = asyncio.run(_watch(f"ws://127.0.0.1:{port}", proc))
    finally:
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()
    assert f"live view on ws://127.0.0.1:{port}" in err.decode()
    # The subscription was taken: no "Unknown channel ID" (every channel exists before the server listens).
    assert statuses == []
    assert channel["schemaName"] == "foxglove.PoseInFrame" and channel["encoding"] == "json"
    rate_hz = float(channel["metadata"]["rate_hz"])  # type: ignore[index]
    assert rate_hz == 1.0 / PERIOD_S
    # The run lasts about 3 s of reference plus its arming: tens of cycles. A client that connected
    # late still sees most of them, and most arrive while the run is going (none are held to its end).
    live = [r for r in received if r[1]]
    assert len(received) >= 20 and len(live) >= 0.8 * len(received)
    # At the advertised rate in the run's own time: consecutive poses one period apart (a median, so a
    # cycle skipped by a stall of the machine does not count).
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(received)]
    assert abs(statistics.median(gaps) / 1e9 - 1.0 / rate_hz) < 1e-3
    for _, _, data in received:
        assert json.loads(data)["frame_id"] == "local_ned"
    # The same run also wrote its run.mcap.
    assert (tmp_path / "run" / "run.mcap").is_file()
