"""The live view: the recording's channels on a Foxglove WebSocket server (the Foxglove SDK's).

``--live`` starts the SDK's server (``foxglove.start_server``, its own
threads, in Rust) on 127.0.0.1 unless another address is given, in a
context of its own that holds every channel of the table before the server
listens: a client is sent them all when it connects. (A channel added while
a client is connected races the SDK's bookkeeping of that client: with
foxglove-sdk 0.30.3 the client's subscribe to a channel just advertised was
answered "Unknown channel ID" in 2 of 5 wall-clock runs, and that client
never got the channel's messages.) A channel the run has nothing for
(``/pose/true`` on a robot) is advertised and stays empty. The recorder's thread publishes into it what it writes to
``run.mcap`` (the same JSON bytes, the same times), the per-cycle channels
thinned to at most :data:`MAX_RATE_HZ` (every ``n``-th cycle; the rate is
each channel's ``rate_hz`` metadata); the cycle itself only queues. The SDK
keeps a bounded backlog per client and drops the oldest messages of a slow
one. Foxglove: *Open connection*, *Foxglove WebSocket*,
``ws://127.0.0.1:8765`` (docs/foxglove.md).

The SDK is the ``live`` extra (``pip install 'difftrack[live]'``); without
it :func:`require_sdk` raises :class:`~link.runtime.recording.errors.RecordingError`
with that line.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from link.runtime.recording.channels import CHANNELS, ChannelSpec
from link.runtime.recording.errors import RecordingError
from link.runtime.recording.schemas import schema_bytes

#: The per-cycle channels are sent to the viewer at most this often.
MAX_RATE_HZ = 50.0
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
INSTALL_HINT = "pip install 'difftrack[live]'"


def require_sdk() -> Any:
    """The Foxglove SDK's module (imported here, never at the runtime's import).

    Raises
    ------
    RecordingError
        It is not installed: the line that says how to get it.
    """
    try:
        import foxglove
    except ImportError as exc:
        raise RecordingError(f"the live view needs the Foxglove SDK ({exc.name} is not installed): "
                             f"{INSTALL_HINT}") from exc
    return foxglove


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` (``[::1]:PORT`` for IPv6) -> (host, port); the host is 127.0.0.1 unless given.

    Raises
    ------
    RecordingError
        Not an address.
    """
    host, sep, port_text = text.strip().rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text.strip()
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise RecordingError(f"--live: expected [HOST:]PORT (port 0..65535), got {text!r}")
    return host, port


def live_every(period_s: float) -> int:
    """Every how many cycles the per-cycle channels are sent (at most :data:`MAX_RATE_HZ`)."""
    return max(1, math.ceil(1.0 / (period_s * MAX_RATE_HZ) - 1e-9))


class LiveSink:
    """The SDK's WebSocket server, fed the recording's messages (see the module docstring).

    Parameters
    ----------
    host, port
        Where it listens (port 0: one the system picks; :attr:`port` says which).
    period_s
        The controller's period.
    name
        The server's name, shown by the viewer.

    Raises
    ------
    RecordingError
        The SDK is missing, or the server cannot listen there.
    """

    def __init__(self, host: str, port: int, *, period_s: float, name: str = "difftrack") -> None:
        fox = require_sdk()
        # The SDK forwards its own lines (server started, client registered, shutting down) to Python's
        # logging at INFO: on a robot's console they would interleave with the run's; its warnings stay.
        logging.getLogger("foxglove").setLevel(logging.WARNING)
        self._fox = fox
        self._context = fox.Context()
        self.every = live_every(period_s)
        self.rate_hz = 1.0 / (period_s * self.every)
        # Every channel before the server listens (the module docstring says why).
        self._channels: dict[str, Any] = {spec.topic: self._open(spec) for spec in CHANNELS}
        self._sent: set[str] = set()
        try:
            self._server = fox.start_server(name=name, host=host, port=port, context=self._context)
        except Exception as exc:  # noqa: BLE001 - the SDK's error, in one line
            raise RecordingError(f"--live: cannot serve on {host}:{port}: {exc}") from exc
        self.host = host
        self.port: int = self._server.port
        self._closed = False

    @property
    def url(self) -> str:
        """The viewer's connection address."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def _open(self, spec: ChannelSpec) -> Any:
        meta = {"description": spec.description}
        if spec.per_cycle:
            meta["rate_hz"] = repr(self.rate_hz)
        schema = self._fox.Schema(name=spec.schema, encoding="jsonschema", data=schema_bytes(spec.schema))
        return self._fox.Channel(spec.topic, schema=schema, message_encoding="json", context=self._context,
                                 metadata=meta)

    def write(self, spec: ChannelSpec, t_ns: int, data: bytes, k: int) -> None:
        """Publish one message (a per-cycle one only every :attr:`every` cycles)."""
        if spec.per_cycle and k % self.every:
            return
        self._channels[spec.topic].log(data, log_time=t_ns)
        self._sent.add(spec.topic)

    def close(self) -> None:
        """Stop the server (its clients are disconnected). Idempotent."""
        if not self._closed:
            self._closed = True
            self._server.stop()

    def section(self) -> dict[str, object]:
        """The report's ``recording.live``."""
        return {"url": self.url, "rate_hz": self.rate_hz, "topics": sorted(self._sent)}
