"""The external pose over MAVLink as a pose source: the links' poses on the robot's clock, each in its frame.

:class:`MavlinkPoseSource` is the runner's :class:`~link.runtime.ports.PoseSource`
for ODOMETRY and VISION_POSITION_ESTIMATE. Its feeds are the links that
take them (:func:`open_pose_sources`): the ground-station endpoint
(:class:`EndpointFeed`: a companion behind the ground station's router, or a
ground station relaying motion capture) and the companion computer's own
link, ``[mavlink] companion_url`` (:class:`~link.mavlink.companion.CompanionLink`).
The links decode the messages, convert their frames and refuse what is not
from the configured sender (:mod:`link.mavlink.pose_handlers`); this door
does the rest, once a cycle:

- **time**: each sender's stamps go onto the robot's clock through a
  :class:`~firmware_model.fusion.source_clock.SourceClock` of its own: the
  configured offset (``pose_clock_offset_s``), or the offset estimated from
  the arrival times less the source's known delay (``pose_delay_s``;
  ArduPilot's jitter correction); a pose without a stamp is taken as true
  ``pose_delay_s`` before it was received;
- **frame**: each change of a sender's ``reset_counter`` starts a new frame,
  numbered, which the estimate re-aligns on its first poses instead of
  fusing them (:mod:`firmware_model.fusion.frames`); with
  ``pose_frame = "own"`` the first frame is numbered too (aligned onto the
  start pose); with ``"world"`` (default) it is the robot's.

What comes out is one :class:`~firmware_model.fusion.frames.SourcePose` per
pose received, oldest first per link.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from firmware_model.fusion.filter import PoseMeasurement
from firmware_model.fusion.frames import SourcePose
from firmware_model.fusion.source_clock import SourceClock
from link.mavlink import MavlinkConfig, MavlinkEndpoint
from link.mavlink.companion import CompanionLink
from link.mavlink.records import ExternalPose
from link.mavlink.transport import Transport
from link.runtime.gcs import GcsBridge
from link.runtime.ports import PoseSource
from link.runtime.runtime_config import RuntimeConfig

_US = 1e-6


class PoseFeed(Protocol):
    """A link's external poses, taken once a cycle."""

    def poll(self, now_s: float) -> list[ExternalPose]:
        """The poses received since the last call, oldest first (the link serviced, when it needs it)."""
        ...

    def report(self) -> dict[str, int]:
        """The link's pose counters."""
        ...

    def close(self) -> None:
        """Release the link (or nothing, when someone else owns it)."""
        ...


class EndpointFeed:
    """The ground-station endpoint's poses (serviced by the ground-station bridge, which owns and closes it)."""

    def __init__(self, endpoint: MavlinkEndpoint) -> None:
        self.endpoint = endpoint

    def poll(self, now_s: float) -> list[ExternalPose]:
        """What the endpoint's last round took in (the bridge serviced it before the poses are drained)."""
        return self.endpoint.take_poses()

    def report(self) -> dict[str, int]:
        """The endpoint's ``pose_*`` counters."""
        return {k: v for k, v in self.endpoint.counters.items() if k.startswith("pose_")}

    def close(self) -> None:
        """The bridge closes the endpoint."""


@dataclass(slots=True)
class _Sender:
    """One sender's clock and frame: its ``reset_counter`` as last seen and the frames since."""

    clock: SourceClock
    reset_counter: int | None = None
    frames: int = 0
    poses: int = 0
    stamps_missing: int = 0


@dataclass(slots=True)
class _Counts:
    received: int = 0
    senders: dict[tuple[int, int], _Sender] = field(default_factory=dict)


class MavlinkPoseSource:
    """ODOMETRY / VISION_POSITION_ESTIMATE from the links, on the robot's clock (see the module docstring).

    Parameters
    ----------
    cfg
        The ``[mavlink]`` section (clock offset, delay, first frame).
    feeds
        ``(name, feed)`` of each link (``"gcs"``, ``"companion"``); owned
        here (closed with the source; the endpoint's feed closes nothing).
    name
        The source's name in the report and in each pose's ``source``.
    """

    outputs: tuple[str, ...] = ()

    def __init__(self, cfg: MavlinkConfig, feeds: Sequence[tuple[str, PoseFeed]], *, name: str = "mavlink") -> None:
        self.name = name
        self.cfg = cfg
        self.feeds = tuple(feeds)
        self._counts = _Counts()
        self._closed = False

    def drain(self, now_s: float) -> list[PoseMeasurement]:
        """Every link's poses since the last call, each on the robot's clock and in its frame."""
        out: list[PoseMeasurement] = []
        for _, feed in self.feeds:
            for pose in feed.poll(now_s):
                out.append(self._measurement(pose))
        return out

    def _sender(self, src: tuple[int, int]) -> _Sender:
        sender = self._counts.senders.get(src)
        if sender is None:
            clock = SourceClock(offset_s=self.cfg.pose_clock_offset_s, delay_s=self.cfg.pose_delay_s)
            sender = self._counts.senders[src] = _Sender(clock)
        return sender

    def _measurement(self, p: ExternalPose) -> SourcePose:
        self._counts.received += 1
        s = self._sender(p.source)
        s.poses += 1
        if p.time_usec > 0:
            t = s.clock.to_robot(p.time_usec * _US, p.received_s)
        else:
            s.stamps_missing += 1
            t = p.received_s - self.cfg.pose_delay_s
        if s.reset_counter is not None and p.reset_counter != s.reset_counter:
            s.frames += 1
        s.reset_counter = p.reset_counter
        own = self.cfg.pose_frame == "own"
        frame = s.frames if own or s.frames > 0 else None
        return SourcePose(t, p.x1_m, p.x2_m, p.theta_rad, p.var_x1_m2, p.cov_x1x2_m2, p.var_x2_m2,
                          p.var_theta_rad2, f"{self.name}:{p.source[0]}/{p.source[1]}", frame)

    def report(self) -> dict[str, object]:
        """Poses received, each sender's clock offset and resets, each link's counters."""
        senders = {f"{src[0]}/{src[1]}": {"poses": s.poses, "resets": s.frames,
                                          "clock_offset_s": s.clock.estimate_s, "clock_restarts": s.clock.restarts,
                                          "stamps_missing": s.stamps_missing}
                   for src, s in self._counts.senders.items()}
        return {"received": self._counts.received, "senders": senders,
                "links": {name: feed.report() for name, feed in self.feeds}}

    def close(self) -> None:
        """Close the links this source owns; idempotent."""
        if self._closed:
            return
        self._closed = True
        for _, feed in self.feeds:
            feed.close()


def open_pose_sources(config: RuntimeConfig, gcs: GcsBridge | None, *,
                      companion_transport: Transport | None = None) -> tuple[PoseSource, ...]:
    """The MAVLink pose source of ``config``: none unless ``[localisation]`` is on and a link takes poses.

    The links: the ground station's (when there is one) and the companion's
    (``[mavlink] companion_url``, or ``companion_transport``: the bench's).

    Raises
    ------
    link.errors.LinkError, OSError
        The companion's url or the signing key cannot be used.
    """
    if not config.localisation.enabled:
        return ()
    feeds: list[tuple[str, PoseFeed]] = []
    if gcs is not None:
        feeds.append(("gcs", EndpointFeed(gcs.endpoint)))
    if companion_transport is not None or config.mavlink.companion_url is not None:
        feeds.append(("companion", CompanionLink(config.mavlink, transport=companion_transport)))
    return (MavlinkPoseSource(config.mavlink, feeds),) if feeds else ()
