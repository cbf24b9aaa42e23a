"""The companion computer's own MAVLink link: its external poses in, the vehicle's heartbeat out.

ArduPilot takes ODOMETRY and VISION_POSITION_ESTIMATE on any of its links;
so does the ground-station endpoint here (:mod:`link.mavlink.dispatch`).
A companion computer that is not behind the ground station's router has a
link of its own, ``[mavlink] companion_url``: :class:`CompanionLink`, which
does only what that needs, inside the control cycle, never blocking:

- a HEARTBEAT once a second (the vehicle's identity: a ground rover,
  system ``system_id``, component 1), so that a companion waiting for the
  vehicle (pymavlink's ``wait_heartbeat``, MAVROS) finds it, and learns the
  port to answer to on ``udpout``. Its ``base_mode`` and ``custom_mode`` are
  0 and its state ACTIVE: this link does not see the loop's mode (the
  ground-station link says it);
- input read within the same budget as the endpoint's
  (:class:`~link.mavlink.inbox.Inbox`: ``max_rx_messages``,
  ``max_rx_bytes``; bad packets and messages for another system dropped and
  counted), signing checked as on the endpoint when a key is configured;
- ODOMETRY and VISION_POSITION_ESTIMATE decoded by the same handlers as on
  the ground-station link (:data:`~link.mavlink.pose_handlers.POSE_HANDLERS`),
  into a :class:`~link.mavlink.pose_handlers.PoseInbox`; anything else is
  counted (``rx_ignored``) and dropped.

The bench hands it a transport of its own (``transport=``): the emulated
source's encoded packets at their simulated arrival times.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.mavlink.inbox import COMPONENT_ID, Inbox
from link.mavlink.mavlink_config import MavlinkConfig
from link.mavlink.outbox import Outbox
from link.mavlink.pose_handlers import POSE_HANDLERS, PoseInbox
from link.mavlink.records import ExternalPose
from link.mavlink.signing import install_signing, load_signing_key, signing_timestamp
from link.mavlink.transport import Transport, open_transport

M = mavlink2
HEARTBEAT_PERIOD_S = 1.0


class CompanionLink:
    """A link that takes a companion computer's poses (see the module docstring).

    Parameters
    ----------
    cfg
        The ``[mavlink]`` section (``companion_url``, ids, budgets, signing key).
    transport
        An already open transport (the bench's); by default ``cfg.companion_url`` is opened.
    wall_clock
        Unix time for the signing timestamps.

    Raises
    ------
    link.errors.BusSpecError
        When the url cannot be opened.
    link.mavlink.signing.SigningKeyError
        When signing is configured and the key file is unusable.
    """

    def __init__(self, cfg: MavlinkConfig, *, transport: Transport | None = None,
                 wall_clock: Callable[[], float] = time.time) -> None:
        if transport is None and cfg.companion_url is None:
            raise ValueError("a companion link needs [mavlink] companion_url or a transport")
        key = load_signing_key(cfg.signing_key_path) if cfg.signing_key_path is not None else None
        self._transport = transport if transport is not None else open_transport(str(cfg.companion_url))
        self.mav = mavlink2.MAVLink(None, srcSystem=cfg.system_id, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if key is not None:
            install_signing(self.mav, key, initial_timestamp=signing_timestamp(wall_clock()))
        self.counters: dict[str, int] = collections.defaultdict(int)
        self.pose_inbox: PoseInbox | None = PoseInbox(cfg, self.counters)
        self._out = Outbox(self.mav, self._transport, counters=self.counters, tlog=None, wall_clock=wall_clock)
        self._inbox = Inbox(cfg, self.mav, self._transport, self._deliver, counters=self.counters, tlog=None,
                            wall_clock=wall_clock)
        self._next_heartbeat_s = -math.inf

    @property
    def transport(self) -> Transport:
        """The byte transport."""
        return self._transport

    def poll(self, now_s: float) -> list[ExternalPose]:
        """One bounded round: the heartbeat when due, the input, one flush; the poses received."""
        try:
            if now_s >= self._next_heartbeat_s:
                self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
                self._out.send(self.mav.heartbeat_encode(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                         0, 0, M.MAV_STATE_ACTIVE))
            self._inbox.receive(now_s)
            self._out.flush(now_s)
        except Exception:  # never let the link break the loop: count and carry on
            self.counters["internal_errors"] += 1
        assert self.pose_inbox is not None
        return self.pose_inbox.take()

    def _deliver(self, kind: str, msg: Any, now_s: float) -> None:
        handler = POSE_HANDLERS.get(kind)
        if handler is None:
            self.counters["rx_ignored"] += 1
            return
        try:
            handler(self, msg, now_s)
        except Exception:
            self.counters["handler_errors"] += 1

    def report(self) -> dict[str, int]:
        """The link's counters (traffic, refusals, signing)."""
        out = dict(self.counters)
        sig = self.mav.signing
        out.update(tx_dropped=self._transport.dropped, signed_good=sig.goodsig_count, signed_bad=sig.badsig_count,
                   signing_rejected=sig.reject_count)
        return out

    def close(self) -> None:
        """Close the transport."""
        self._out.close()
