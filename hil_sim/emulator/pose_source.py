"""The emulator as an external pose source: the true pose as a companion computer publishes it over MAVLink.

:class:`PosePublisher` takes the true pose when a pose is due
(:meth:`PosePublisher.due`, :meth:`PosePublisher.sample`), makes of it what
a real source would send (``[emulated_pose]``,
:class:`~hil_sim.emulator.pose_config.EmulatedPoseConfig`: noise, the
source's own clock and frame, a reset, dropouts, outliers, the campaign's
faults) and hands the packet, encoded by pymavlink exactly as a companion
computer's pymavlink would encode it, to its sink with the time it arrives
(the latency and its jitter). The sink is the bench's: in-process runs
deliver the packets to the robot's own companion link at those simulated
times (:mod:`hil_sim.pose_link`), ``difftrack emulator`` sends them over UDP
(:class:`~hil_sim.pose_link.UdpPoseSender`). The robot decodes them with its
deployed handlers: nothing here stands in for the decode path.

Deterministic: time is an argument, the random draws come from a generator
of its own seeded with the run's seed, drawn in a fixed order per pose.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from hil_sim.emulator.pose_config import EmulatedPoseConfig

M = mavlink2
Pose = tuple[float, float, float]
#: Where a packet goes: ``(arrival time_s, packet bytes)``.
Sink = Callable[[float, bytes], None]
#: Mixed into the run's seed: the pose source's draws are its own stream.
_SEED_SALT = 0x9051_E5ED
_NAN21 = [math.nan] * 21


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _compose(a: Pose, b: Pose) -> Pose:
    """Frame ``b`` given in frame ``a``, in the world: ``a`` after ``b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(a[2] + b[2])


def _in_frame(frame: Pose, p: Pose) -> Pose:
    """World pose ``p`` in ``frame`` (the frame's pose in the world)."""
    dx, dy = p[0] - frame[0], p[1] - frame[1]
    c, s = math.cos(frame[2]), math.sin(frame[2])
    return c * dx + s * dy, -s * dx + c * dy, _wrap(p[2] - frame[2])


def _in_window(t: float, start: float | None, duration: float) -> bool:
    return start is not None and start <= t < start + duration


@dataclass(slots=True)
class PoseCounts:
    """What the source did, for the report (``emulated_pose``)."""

    sampled: int = 0
    sent: int = 0
    dropped: int = 0
    lost: int = 0
    frozen: int = 0
    outliers: int = 0
    delayed: int = 0
    resets: int = 0
    jumped: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counts by name."""
        return {"sampled": self.sampled, "sent": self.sent, "dropped": self.dropped, "lost": self.lost,
                "frozen": self.frozen, "outliers": self.outliers, "delayed": self.delayed, "resets": self.resets,
                "jumped": self.jumped}


class PosePublisher:
    """The true pose, published as ``[emulated_pose]`` says (see the module docstring).

    Parameters
    ----------
    cfg
        The source's configuration.
    seed
        The run's seed.
    sink
        Where each encoded packet goes, with its arrival time.
    start_s
        The time of the first pose; ``None``: one period after the first
        :meth:`due` call (a source starts up after the robot's first look).
    signing_key, signing_timestamp
        Sign the packets with this key (the robot's, when its signing is
        on), the signing clock starting at this timestamp.
    """

    def __init__(self, cfg: EmulatedPoseConfig, seed: int, sink: Sink, *, start_s: float | None = None,
                 signing_key: bytes | None = None, signing_timestamp: int = 0) -> None:
        self.cfg = cfg
        self.sink = sink
        self.counts = PoseCounts()
        self._rng = random.Random((seed * 1_000_003) ^ _SEED_SALT)
        self.mav = M.MAVLink(None, srcSystem=cfg.system_id, srcComponent=cfg.component_id)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp
        self._period_s = 1.0 / cfg.rate_hz
        self._n = 0
        self._start_s = start_s
        self._frame: Pose = cfg.frame_offset
        self._reset_counter = 0
        self._reset_done = False
        self._frozen: Pose | None = None

    def due(self, until_s: float) -> list[float]:
        """The due times of the poses not taken yet up to ``until_s`` (on the grid of ``rate_hz``)."""
        if self._start_s is None:
            self._start_s = until_s + self._period_s
        out = []
        while (t := self._start_s + self._n * self._period_s) <= until_s + 1e-9:
            out.append(t)
            self._n += 1
        return out

    def sample(self, t_s: float, truth: Pose) -> None:
        """The pose ``truth``, true at ``t_s``, as the source publishes it (or not)."""
        cfg, rng, c = self.cfg, self._rng, self.counts
        c.sampled += 1
        # Every draw of a pose, in a fixed order, whatever becomes of it.
        drop, outlier, direction = rng.random(), rng.random(), rng.uniform(-math.pi, math.pi)
        n1, n2, nth, jitter = rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0), rng.random()
        if cfg.reset_at_s is not None and t_s >= cfg.reset_at_s and not self._reset_done:
            self._reset_done = True
            self._reset_counter = (self._reset_counter + 1) % 256
            self._frame = _compose(self._frame, cfg.reset_offset)
            c.resets += 1
        if _in_window(t_s, cfg.lost_start_s, cfg.lost_duration_s):
            c.lost += 1
            return
        if drop < cfg.dropout_rate:
            c.dropped += 1
            return
        seen = self._seen(t_s, truth)
        sigma, sigma_th = cfg.position_noise_m, cfg.heading_noise_rad
        x1, x2, th = seen[0] + sigma * n1, seen[1] + sigma * n2, seen[2] + (sigma_th or 0.0) * nth
        if outlier < cfg.outlier_rate:
            c.outliers += 1
            x1, x2 = x1 + cfg.outlier_m * math.cos(direction), x2 + cfg.outlier_m * math.sin(direction)
        latency = cfg.latency_s + cfg.latency_jitter_s * jitter
        if _in_window(t_s, cfg.delay_burst_start_s, cfg.delay_burst_duration_s):
            c.delayed += 1
            latency += cfg.delay_burst_s
        src = _in_frame(self._frame, (x1, x2, th))
        self.sink(t_s + latency, self._encode(t_s + cfg.clock_offset_s, src, sigma, sigma_th))
        c.sent += 1

    def _seen(self, t_s: float, truth: Pose) -> Pose:
        """What the source sees of ``truth``: frozen at a window's start, shifted after a jump."""
        cfg = self.cfg
        if _in_window(t_s, cfg.frozen_start_s, cfg.frozen_duration_s):
            if self._frozen is None:
                self._frozen = truth
            self.counts.frozen += 1
            truth = self._frozen
        else:
            self._frozen = None
        if cfg.jump_at_s is not None and t_s >= cfg.jump_at_s:
            self.counts.jumped += 1
            truth = (truth[0] + cfg.jump_m, truth[1], truth[2])
        return truth

    def _encode(self, stamp_s: float, pose: Pose, sigma: float, sigma_th: float | None) -> bytes:
        """The packet: ODOMETRY in MAV_FRAME_LOCAL_FRD (ArduPilot's), or VISION_POSITION_ESTIMATE."""
        x1, x2, th = pose
        cov = list(_NAN21)
        if self.cfg.send_covariance:
            cov = [0.0] * 21
            cov[0] = cov[6] = cov[11] = max(sigma, 1e-4) ** 2
            cov[15] = cov[18] = cov[20] = max(sigma_th or math.pi, 1e-4) ** 2
        usec = max(0, round(stamp_s * 1e6))
        mav = self.mav
        if self.cfg.message == "vision_position_estimate":
            yaw = th if sigma_th is not None else math.nan
            msg = mav.vision_position_estimate_encode(usec, x1, x2, 0.0, 0.0, 0.0, yaw, cov, self._reset_counter)
        else:
            q = ([math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)] if sigma_th is not None
                 else [math.nan, 0.0, 0.0, 0.0])
            msg = mav.odometry_encode(usec, M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_BODY_FRD, x1, x2, 0.0, q,
                                      math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, cov, _NAN21,
                                      self._reset_counter, M.MAV_ESTIMATOR_TYPE_VIO, 100)
        return bytes(msg.pack(mav))
