"""GpsdReader against a real gpsd: fed by gpsfake (the emulator's NMEA log) and live over its UDP source.

The chain is the robot's: NMEA sentences -> gpsd (decoding, cycle
detection, JSON) -> gpsdclient -> the reader thread -> ``drain`` -> position
measurements. Expected positions are the emulated receiver's own noisy ones
(what it encoded), to the NMEA resolution: 7 decimals of a minute are
0.19 mm and gpsd prints 9 decimals of a degree (0.11 mm), so 1 mm.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path

import pytest
from gpsd_util import ORIGIN, free_port, gpsd_udp, gpsfake, reader, require, wait_for

from hil_sim.emulator.gnss import GnssEpoch, GnssReceiver, UdpNmeaSender, nmea_log
from hil_sim.emulator.gnss_live import LiveGnssFeed
from hil_sim.emulator.sensor_config import EmulatorGnssConfig
from link.gnss.gpsd_reader import GpsdReader

#: Epochs the reader may miss while it connects to the gpsd gpsfake starts (gpsfake waits 1.4 s for
#: clients, then sends an epoch every 30 ms; these 1.2 s more are for a loaded machine): not checked.
LEAD_IN = 40


def _circle(t_s: float) -> tuple[float, float, float, float]:
    """A robot on a 2 m circle at 0.4 m/s: (north, east, heading, speed)."""
    w = 0.2
    return 2.0 * math.sin(w * t_s), 2.0 * (1.0 - math.cos(w * t_s)), w * t_s, 0.4


def _epochs(receiver: GnssReceiver, n: int) -> list[GnssEpoch]:
    out = []
    for _ in range(n):
        x1, x2, th, v = _circle(receiver.next_epoch_s)
        out.append(receiver.measure(x1, x2, th, v))
    return out


def _collect(r: GpsdReader, until_utc_s: float, timeout_s: float) -> list[tuple[float, float, float]]:
    """Drain until the fix of ``until_utc_s`` was seen; (north, east, variance) of each measurement."""
    got: list[tuple[float, float, float]] = []

    def done() -> bool:
        got.extend((m.x1_m, m.x2_m, m.var_x1_m2) for m in r.drain(time.monotonic()))
        fix = r.last_fix
        return fix is not None and fix.time_utc_s is not None and fix.time_utc_s >= until_utc_s - 1e-3

    wait_for(done, timeout_s)
    return got


def _match(epochs: list[GnssEpoch], got: list[tuple[float, float, float]]) -> dict[int, float]:
    """Each measurement's epoch (the one whose noisy position it is, to 1 mm); epoch index -> variance."""
    out: dict[int, float] = {}
    for n, e, var in got:
        near = [i for i, ep in enumerate(epochs)
                if ep.measured is not None and math.hypot(ep.measured[0] - n, ep.measured[1] - e) < 1e-3]
        assert len(near) == 1, f"({n}, {e}) is not one epoch's position"
        out[near[0]] = var
    return out


def _receiver(seed: int = 0, **settings: object) -> GnssReceiver:
    """The emulated receiver with ``[emulator_gnss]`` ``settings``, about the tests' origin."""
    return GnssReceiver(EmulatorGnssConfig(**settings), ORIGIN, seed)  # type: ignore[arg-type]


def test_gpsfake_replaying_the_emulators_log_reaches_the_reader_with_quality_and_losses(tmp_path: Path) -> None:
    require("gpsd", "gpsfake")
    # 80 RTK-fixed epochs at 5 Hz with 1 s without a fix (epochs 60..64), then 15 RTK-float ones.
    fixed = _receiver(noise_sigma_m=0.02, outages=((12.0, 1.0),), seed=1)
    epochs = _epochs(fixed, 80)
    floating = _receiver(noise_sigma_m=0.02, quality="rtk_float", seed=2,
                         utc_at_zero_s=fixed.config.utc_at_zero_s + 16.0)
    epochs += _epochs(floating, 15)
    log = tmp_path / "receiver.nmea"
    log.write_text(nmea_log(epochs), encoding="ascii")
    port = free_port()
    with reader(port) as r, gpsfake(log, port):
        got = _collect(r, epochs[-1].utc_s, timeout_s=30.0)
    seen = _match(epochs, got)
    checked = range(LEAD_IN, len(epochs))
    losses = {i for i in checked if epochs[i].quality is None}
    assert losses == set(range(60, 65))
    # Every fix after the lead-in arrived; a loss never did (counted as no fix instead).
    assert {i for i in checked if i not in losses} <= set(seen)
    assert not losses & set(seen)
    # gpsd reports the outage as mode-1 TPVs (one per cycle it detects, not always one per epoch), and
    # repeats some epochs (a TPV at GGA and again at RMC): refused as not newer, each taken once.
    counts = r.counts().fixes
    assert counts.refused["no_fix"] >= 1
    assert counts.taken == len(seen) == len(got)
    # Variance: the GST's 0.020 m squared, as reported for RTK fixed, 9x for RTK float. The first fix
    # of the log and the first after the outage have no GST within gst_max_age_s before them (gpsd
    # reports the TPV at the GGA, before the epoch's GST): they carry gpsd's eph, far larger.
    after_gap = {0, 65}
    assert all(seen[i] == pytest.approx(0.02 ** 2) for i in seen if i < 80 and i not in after_gap)
    assert all(seen[i] == pytest.approx(9 * 0.02 ** 2) for i in seen if i >= 80)
    assert all(seen[i] > 1.0 for i in after_gap & set(seen))


def test_a_live_receiver_over_gpsds_udp_source_reaches_the_reader(tmp_path: Path) -> None:
    require("gpsd")
    port, udp = free_port(), free_port(socket.SOCK_DGRAM)
    rx = _receiver(rate_hz=10.0, latency_s=0.05, seed=3)
    sender = UdpNmeaSender(udp)
    feed = LiveGnssFeed(rx, sender, _circle)
    try:
        with gpsd_udp(port, udp, tmp_path), reader(port) as r:
            assert wait_for(lambda: r.counts().connected, 10.0)
            feed.start()
            got: list[float] = []

            def fifteen() -> bool:
                got.extend(m.x1_m for m in r.drain(time.monotonic()))
                return len(got) >= 15

            assert wait_for(fifteen, 20.0)
            feed.stop()
    finally:
        feed.stop()
        sender.close()
    # Each measurement is one the receiver made (the feed records every epoch it measured).
    measured = [e.measured[0] for e in feed.epochs if e.measured is not None]
    assert all(min(abs(x - m) for m in measured) < 1e-3 for x in got)


def test_gpsd_killed_and_restarted_the_reader_counts_it_and_reconnects(tmp_path: Path) -> None:
    require("gpsd")
    port, udp = free_port(), free_port(socket.SOCK_DGRAM)
    rx = _receiver(rate_hz=10.0, seed=4)
    sender = UdpNmeaSender(udp)
    with reader(port) as r:
        for run in range(2):
            with gpsd_udp(port, udp, tmp_path):
                assert wait_for(lambda n=run + 1: r.counts().connects == n, 10.0)
                taken = r.counts().fixes.taken

                def fed_and_taken(before: int = taken) -> bool:
                    x1, x2, th, v = _circle(rx.next_epoch_s)
                    sender.send(rx.measure(x1, x2, th, v))
                    r.drain(time.monotonic())
                    return r.counts().fixes.taken > before

                assert wait_for(fed_and_taken, 10.0, poll_s=0.1)
            # gpsd is gone: the connection's end is counted, drain stays quiet, reconnects are refused.
            assert wait_for(lambda n=run + 1: r.counts().events["closed"] == n, 10.0)
            r.drain(time.monotonic())   # what was queued before gpsd went
            assert r.drain(time.monotonic()) == []
            assert wait_for(lambda n=run + 1: r.counts().events["refused"] >= n, 10.0)
        assert not r.counts().connected
    sender.close()


def test_a_flood_is_bounded_by_the_queue_and_the_drops_counted(tmp_path: Path) -> None:
    require("gpsd")
    port, udp = free_port(), free_port(socket.SOCK_DGRAM)
    rx = _receiver(rate_hz=50.0, seed=5)
    sender = UdpNmeaSender(udp)
    with gpsd_udp(port, udp, tmp_path), reader(port, queue_max=8) as r:
        assert wait_for(lambda: r.counts().connected, 10.0)
        for epoch in _epochs(rx, 300):
            sender.send(epoch)
        assert wait_for(lambda: r.counts().dropped > 0, 10.0)
        assert len(r.drain(time.monotonic())) <= 8
    sender.close()


class _NotGpsd:
    """A loopback TCP peer that is not gpsd: it answers every connection with ``payload`` and closes."""

    def __init__(self, payload: bytes) -> None:
        self.payload = payload
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = int(self.server.getsockname()[1])
        self.server.settimeout(0.1)
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            with conn:
                self.accepted += 1
                conn.sendall(self.payload)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.server.close()


@pytest.mark.parametrize(("payload", "event"), [
    (b"HTTP/1.0 200 OK\r\n\r\nhello\r\n", "not_gpsd"),
    (b'{"class":"VERSION","release":"3.22"}\n\xff\xfe garbage\n', "not_text"),
])
def test_a_peer_that_is_not_gpsd_is_counted_and_retried_with_backoff(payload: bytes, event: str) -> None:
    peer = _NotGpsd(payload)
    try:
        with reader(peer.port, backoff_initial_s=0.05, backoff_max_s=0.1) as r:
            assert wait_for(lambda: r.counts().events[event] >= 3, 10.0)
            assert r.drain(time.monotonic()) == []
    finally:
        peer.close()


def test_garbage_lines_from_a_gpsd_like_peer_are_counted_and_valid_ones_taken() -> None:
    # JSON gpsd never writes (NaN, unbalanced braces, a non-object) between two good reports.
    good = ('{"class":"TPV","device":"d","status":3,"mode":3,"time":"2027-01-01T00:00:00.000Z",'
            '"lat":-35.363262,"lon":149.165237,"eph":0.05}\n')
    lines = ('{"class":"VERSION","release":"3.22"}\n{"class":"TPV",\n[1,2]\n'
             '{"class":"TPV","mode":3,"lat":NaN,"lon":1,"time":"2027-01-01T00:00:00.100Z","eph":1}\n' + good)
    peer = _NotGpsd(lines.encode())
    try:
        with reader(peer.port, clock="estimated", latency_s=0.0) as r:
            assert wait_for(lambda: r.counts().lines >= 5, 10.0)
            r.drain(time.monotonic())
            fixes = r.counts().fixes
    finally:
        peer.close()
    assert fixes.garbage >= 2 and fixes.refused["not_finite"] >= 1 and fixes.taken >= 1
