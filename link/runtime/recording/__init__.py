"""A run's recording for the viewers robotics teams use: ``run.mcap`` and a live Foxglove view.

- :mod:`~link.runtime.recording.channels`: the channels (topics, schemas,
  frames), one table;
- :mod:`~link.runtime.recording.schemas`: their JSON schemas (Foxglove's
  well-known ones, difftrack's own);
- :mod:`~link.runtime.recording.encode`: the messages' JSON, built by hand;
- :mod:`~link.runtime.recording.cycle_messages`: a cycle, a frame, a packet
  as messages;
- :mod:`~link.runtime.recording.recorder`: the runner observer and the logs'
  tap that queue, and the thread that writes, off the cycle;
- :mod:`~link.runtime.recording.mcap_sink`: ``run.mcap``;
- :mod:`~link.runtime.recording.live`: the live view (the Foxglove SDK's
  WebSocket server; the ``live`` extra);
- :mod:`~link.runtime.recording.options`: the command-line options and the
  recorder they ask for.

How to open a run in Foxglove and PlotJuggler: docs/foxglove.md. This
package module imports nothing, so that a run without a recording loads
none of it.
"""
