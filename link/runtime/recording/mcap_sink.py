"""``run.mcap``: the recording's messages in an MCAP file (the ``mcap`` package's writer).

Channels and their schemas are registered when their first message comes
(a robot's file has no ``/pose/true``), in that order, so a lockstep run's
file is the same bytes every time: its times are simulated, its messages
come in the cycle's order, the writer's header names the library and its
version only, and the chunks are zstd-compressed at the library's fixed
level. The run's configuration is the file's metadata (``difftrack.config``:
every ``section.key``, its value as JSON) and an attachment
(``run-config.toml``); ``difftrack.run`` says what ran (command, plant,
clock, bus, period, version).

Chunks of :data:`CHUNK_BYTES` (a few seconds of a run at 100 Hz): a process
killed mid-run leaves the chunks written so far, readable by ``mcap
recover`` (the file has no summary then); ``trace.csv`` is the record a kill
never loses.
"""

from __future__ import annotations

import collections
import json
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, Writer

from link.runtime.recording.channels import ChannelSpec
from link.runtime.recording.schemas import schema_bytes

#: Bytes of a chunk before it is compressed and written.
CHUNK_BYTES = 256 * 1024


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "unknown"


def config_metadata(config: Mapping[str, Any]) -> dict[str, str]:
    """``section.key`` (a top-level key alone) -> the value as JSON, for the file's ``difftrack.config``."""
    out: dict[str, str] = {}
    for name, value in config.items():
        if isinstance(value, Mapping):
            out.update({f"{name}.{key}": json.dumps(v) for key, v in value.items()})
        else:
            out[name] = json.dumps(value)
    return out


class McapSink:
    """Write the recording's messages to ``path`` (created or truncated).

    Parameters
    ----------
    path
        ``run.mcap``.
    period_s
        The controller's period: the per-cycle channels' ``rate_hz``
        metadata.
    metadata
        Metadata records (name -> string map), written first.
    attachments
        Files attached (name -> text), stamped ``start_ns``.
    start_ns
        The recording's start on its clock.
    """

    def __init__(self, path: Path, *, period_s: float, metadata: Mapping[str, Mapping[str, str]] = {},
                 attachments: Mapping[str, str] = {}, start_ns: int = 0) -> None:
        self.path = Path(path)
        self._period_s = period_s
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        try:
            self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
            self._writer.start(profile="", library=f"difftrack {_version('difftrack')}, mcap {_version('mcap')}")
            for name, data in metadata.items():
                self._writer.add_metadata(name, dict(data))
            for name, body in attachments.items():
                self._writer.add_attachment(start_ns, start_ns, name, "application/toml", body.encode("utf-8"))
        except BaseException:
            self._file.close()
            raise
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: collections.Counter[str] = collections.Counter()
        self._closed = False

    def _register(self, spec: ChannelSpec) -> int:
        schema_id = self._schemas.get(spec.schema)
        if schema_id is None:
            schema_id = self._writer.register_schema(spec.schema, "jsonschema", schema_bytes(spec.schema))
            self._schemas[spec.schema] = schema_id
        meta = {"description": spec.description}
        if spec.per_cycle:
            meta["rate_hz"] = repr(1.0 / self._period_s)
        channel_id: int = self._writer.register_channel(spec.topic, "json", schema_id, meta)
        self._channels[spec.topic] = channel_id
        return channel_id

    def write(self, spec: ChannelSpec, t_ns: int, data: bytes, k: int) -> None:
        """One message (``k``: its cycle, unused here: the file keeps every one)."""
        channel_id = self._channels.get(spec.topic)
        if channel_id is None:
            channel_id = self._register(spec)
        seq = self._sequence[spec.topic]
        self._sequence[spec.topic] = seq + 1
        self._writer.add_message(channel_id, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._sequence)

    def close(self) -> None:
        """Finish the file (the summary, the footer); a file that got no message is removed. Idempotent.

        A run that could not start (a bad signing key, no drives on the bus
        before a cycle ran) leaves no empty ``run.mcap`` beside what it did
        write, and a run directory it created and wrote nothing else into is
        removed (:func:`link.runtime.outputs.mark_failed`).
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]
        finally:
            self._file.close()
            if not self._sequence:
                self.path.unlink(missing_ok=True)

    def section(self) -> dict[str, object]:
        """The report's ``recording.mcap``: the file, its messages per topic, its size."""
        try:
            size = self.path.stat().st_size
        except OSError:
            size = None
        return {"file": self.path.name, "messages": sum(self._sequence.values()), "bytes": size,
                "topics": dict(sorted(self._sequence.items()))}
