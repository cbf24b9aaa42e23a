"""The recording's command-line options, and the recorder a run's options ask for.

``run.mcap`` is written by default (``--no-mcap``: not): the recorder
costs the cycle a few appends to a queue, the writing is done in the
slack between cycles (``difftrack bench speed`` and ``bench timing`` measure
it: docs/foxglove.md). ``--live [HOST:]PORT`` serves the same channels to
Foxglove while the run goes on (127.0.0.1:8765 unless an address is given;
the Foxglove SDK, ``pip install 'difftrack[live]'``).
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from link.runtime.recording.errors import RecordingError
from link.runtime.recording.live import DEFAULT_HOST, DEFAULT_PORT, parse_address, require_sdk

if TYPE_CHECKING:
    from link.runtime.recording.recorder import Recorder
    from link.runtime.runtime_config import RuntimeConfig

log = logging.getLogger("difftrack.runtime")

MCAP_NAME = "run.mcap"
DEFAULT_LIVE = f"{DEFAULT_HOST}:{DEFAULT_PORT}"


@dataclass(frozen=True, slots=True)
class RecordingOptions:
    """What to record: ``run.mcap`` or not, the live view's address or none (``None``: no live view)."""

    mcap: bool = True
    live: str | None = None

    @property
    def any(self) -> bool:
        """Anything to record at all."""
        return self.mcap or self.live is not None


#: Nothing recorded (the library's default: sweeps, campaigns, benches, a robot's own tests).
NO_RECORDING = RecordingOptions(mcap=False, live=None)


def add_recording_args(p: argparse.ArgumentParser, *, live: bool = True) -> None:
    """``--no-mcap`` and (``live``) ``--live [HOST:]PORT``."""
    p.add_argument("--no-mcap", action="store_true",
                   help=f"do not write {MCAP_NAME} (the run's channels for Foxglove and PlotJuggler: "
                        "docs/foxglove.md)")
    if live:
        p.add_argument("--live", nargs="?", const=DEFAULT_LIVE, default=None, metavar="[HOST:]PORT",
                       help=f"serve the run's channels live to Foxglove on a WebSocket (default {DEFAULT_LIVE}; "
                            "another address only when given); needs pip install 'difftrack[live]'")


def recording_options(args: argparse.Namespace) -> RecordingOptions:
    """The options of parsed ``args``.

    Raises
    ------
    RecordingError
        ``--live`` without the Foxglove SDK, or with a malformed address:
        said before anything of the run opens.
    """
    live = getattr(args, "live", None)
    if live is not None:
        parse_address(live)
        require_sdk()
    return RecordingOptions(mcap=not args.no_mcap, live=live)


def open_recorder(config: RuntimeConfig, out_dir: Path, options: RecordingOptions, *, wall: bool,
                  context: dict[str, str]) -> Recorder | None:
    """The recorder ``options`` ask for (``None``: nothing to record), its sinks open, its thread started.

    ``context`` is what ran (command, plant, clock, bus ...), the file's
    ``difftrack.run`` metadata with the period.

    Raises
    ------
    RecordingError
        The live view cannot start (the SDK missing, the address in use);
        nothing is left open then.
    OSError
        ``run.mcap`` cannot be created.
    """
    if not options.any:
        return None
    from link.runtime.recording.live import LiveSink
    from link.runtime.recording.mcap_sink import McapSink, config_metadata
    from link.runtime.recording.recorder import Recorder, Sink
    from link.runtime.runtime_config import dump_toml

    period = config.controller.period_s
    sinks: dict[str, Sink] = {}
    if options.live is not None:
        host, port = parse_address(options.live)
        live = LiveSink(host, port, period_s=period, name=f"difftrack {context.get('command', '')}".strip())
        sinks["live"] = live
        log.info("live view on %s (Foxglove: Open connection, Foxglove WebSocket), %g Hz", live.url, live.rate_hz)
    try:
        if options.mcap:
            sinks["mcap"] = McapSink(out_dir / MCAP_NAME, period_s=period,
                                     metadata={"difftrack.run": {**context, "period_s": repr(period)},
                                               "difftrack.config": config_metadata(config.as_dict())},
                                     attachments={"run-config.toml": dump_toml(config)})
    except BaseException:
        for sink in sinks.values():
            sink.close()
        raise
    return Recorder(sinks, wall=wall, period_s=period, own_system_id=config.mavlink.system_id,
                    outputs=(MCAP_NAME,) if options.mcap else ())


__all__ = ["DEFAULT_LIVE", "MCAP_NAME", "NO_RECORDING", "RecordingError", "RecordingOptions", "add_recording_args",
           "open_recorder", "recording_options"]
