"""The recorder: a runner observer that queues each cycle; the queue is written off the cycle.

:class:`Recorder` is a :class:`~link.runtime.observer.CycleObserver` and the
tap of the run's two logs: it is ``can.log``'s (:class:`~link.canlog.CanLogger`'s
``tap``: :meth:`Recorder.can_frame` for a record written through,
:meth:`Recorder.can_line` for one kept for a batch), :meth:`Recorder.mavlink_packet`
``telemetry.tlog``'s (:class:`~link.mavlink.tlog.TlogWriter`'s ``tap``);
the bench hands :meth:`Recorder.note_truth` to its truth recorder. On the
cycle all of them only append a tuple of the cycle's own (frozen) objects to
one queue, in the order they happen (in lockstep a frame's is its ``can.log``
line, made for the file anyway: the cheapest record, and the least memory
the queue holds on to, which is what a lockstep cycle pays most for; see
docs/foxglove.md). The queue is turned, in that order,
into messages (:class:`~link.runtime.recording.cycle_messages.CycleMessages`)
handed to the sinks: ``run.mcap``
(:class:`~link.runtime.recording.mcap_sink.McapSink`) and the live view
(:class:`~link.runtime.recording.live.LiveSink`). When:

- **wall time**: by a thread of its own, woken by :meth:`Recorder.on_cycle`.
  It waits until half a period after the cycle that woke it started, when
  the cycle sleeps until its next deadline, so that it does not take the
  interpreter's lock from a running cycle (woken at once, it would take it
  at the cycle's next system call, the trace's write, and the cycle would
  wait for it); it gives the lock back after each record, and stops
  writing before the next cycle starts (:data:`WINDOW_END`), the rest left
  for the next wake.
  The thread is started with the recorder, before the loop's scheduling
  policy (``[loop] sched_fifo_priority``) is applied, so it runs at the
  ordinary policy. The queue is bounded (:data:`MAX_BACKLOG`): a writer that
  cannot keep up (a stalled disk) loses records, counted, never the
  cycle's time.
- **simulated time** (lockstep): a thread would only take turns with the
  loop. The queue is written between two cycles (:meth:`Recorder.idle`,
  the lockstep scheduler's stand-in for the sleep) once it holds
  :data:`LOCKSTEP_BATCH` records, and at the end: the cycle's compute is
  the queueing alone, the run's time grows by the writing, and the file
  depends on the queue's order only (the same bytes every run). The batch
  is small (a few dozen cycles at T = 0.05 s): a queue that holds on to
  more of the cycles' objects makes every cycle slower, since each then
  allocates in memory it has not touched lately (measured: docs/foxglove.md).
  A run whose scheduler never calls :meth:`Recorder.idle` has its queue
  written in the cycle that fills it to :data:`LOCKSTEP_MAX` records.

A sink that fails (a full disk, the live view's server) is left out from
there on, counted and logged; the other goes on. An error turning the queue
into messages is counted and logged once, and ends the recording there. The
run goes on either way.
"""

from __future__ import annotations

import collections
import io
import logging
import math
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import can
from can.io.canutils import CanutilsLogReader

from link.runtime.observer import CycleRecord
from link.runtime.recording.channels import ChannelSpec
from link.runtime.recording.cycle_messages import REFERENCE_EVERY_S, CycleItem, CycleMessages, Message
from link.runtime.trace import TruthColumns

log = logging.getLogger("difftrack.runtime")

#: Wall time: at most this many records queued (about two minutes of a 100 Hz loop with its frames).
MAX_BACKLOG = 200_000
#: Simulated time: the queue is written between cycles once it holds this many records (about 35 cycles and
#: their frames at T = 0.05 s).
LOCKSTEP_BATCH = 500
#: Simulated time without :meth:`Recorder.idle` called: the queue is written in the cycle that fills it to this.
LOCKSTEP_MAX = 20_000
#: Wall time: a wake's writing ends this many half periods after its start (0.9 T after the cycle's start).
WINDOW_END = 0.8
_NAN = math.nan
_CYCLE, _CAN, _MAV, _LINE = 0, 1, 2, 3


class Sink(Protocol):
    """Where the recording's messages go (``run.mcap``, the live view)."""

    def write(self, spec: ChannelSpec, t_ns: int, data: bytes, k: int) -> None:
        """One message; ``k`` its cycle (-1: not a per-cycle message)."""
        ...

    def close(self) -> None:
        """Finish. Idempotent."""
        ...

    def section(self) -> dict[str, object]:
        """The sink's part of the report's ``recording`` section."""
        ...


class Recorder:
    """Record a run's cycles, frames and packets into ``sinks``, off the cycle (see the module docstring).

    Parameters
    ----------
    sinks
        Named sinks (``"mcap"``, ``"live"``), owned and closed by the recorder.
    wall
        Wall time (the loop's clock is the monotonic one, the logs' Unix
        time) or simulated time (one clock, from 0).
    period_s
        The controller's period.
    own_system_id
        The robot's MAVLink system id (a packet from another was received).
    outputs
        Files the sinks write into the run directory.
    max_backlog
        Wall time: at most this many records queued (the rest dropped, counted).
    """

    knows_truth = False

    def __init__(self, sinks: Mapping[str, Sink], *, wall: bool, period_s: float, own_system_id: int = 1,
                 outputs: tuple[str, ...] = (), max_backlog: int = MAX_BACKLOG) -> None:
        self.outputs = outputs
        self._sinks = dict(sinks)
        self._active = dict(sinks)  # the sinks still written to (one that failed is left out)
        #: Sinks that failed: name -> 1.
        self.sink_errors: dict[str, int] = {}
        self._half_period_s = 0.5 * period_s
        self.offset_s = time.time() - time.monotonic() if wall else 0.0
        self._encoder = CycleMessages(offset_s=self.offset_s, own_system_id=own_system_id,
                                      reference_every_s=REFERENCE_EVERY_S if "live" in self._sinks else None)
        self._items: collections.deque[tuple[Any, ...]] = collections.deque()
        self._max = max_backlog if wall else sys.maxsize
        #: Wall time: when the writer writes next (half a period after the newest cycle's start).
        self._due_s: float | None = None
        self._stop = threading.Event()
        self._truth: TruthColumns | None = None
        self._k = 0
        self.dropped = 0
        self.write_errors = 0
        self.messages = 0
        self._closed = False
        self._thread: threading.Thread | None = None
        if wall:
            self._thread = threading.Thread(target=self._run, name="difftrack-recorder", daemon=True)
            self._thread.start()

    # -- on the cycle: queue only --------------------------------------------------------------------------------

    def can_frame(self, msg: can.Message, timestamp_s: float, is_rx: bool) -> None:
        """``can.log``'s tap: one frame as logged (its bytes copied: the caller may reuse ``msg``)."""
        self._items.append((_CAN, timestamp_s, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                            msg.is_error_frame, msg.dlc, bytes(msg.data), is_rx))

    def can_line(self, line: str, dlc: int) -> None:
        """``can.log``'s tap in batches (lockstep): one record's line and its DLC, kept as they are.

        The line is made for the file anyway, so the cycle pays for one tuple; the writer reads the frame
        back from it with python-can's own reader (its time is the log's, to the microsecond the line has).
        """
        self._items.append((_LINE, line, dlc))

    def mavlink_packet(self, unix_s: float, packet: bytes) -> None:
        """``telemetry.tlog``'s tap: one packet as logged."""
        self._items.append((_MAV, unix_s, bytes(packet)))

    def note_truth(self, truth: TruthColumns) -> None:
        """The bench's truth of the cycle being recorded (called before :meth:`on_cycle`, each cycle)."""
        self._truth = truth

    def on_cycle(self, cycle: CycleRecord) -> TruthColumns | None:
        """Queue the cycle and note when the writer writes it; no truth of its own (``None``).

        The queue's bound is kept here, once a cycle (the taps only append):
        a queue the writer has let grow past it is emptied, its records
        counted as dropped, and the recording goes on from this cycle.
        """
        truth, self._truth = self._truth, None
        items = self._items
        if len(items) >= self._max:
            self.dropped += len(items)
            items.clear()
        left, right = cycle.feedback
        items.append((_CYCLE, CycleItem(
            cycle.status, cycle.outputs.events, cycle.t_run_s,
            (left.wheel_speed_radps if left.encoder_time_s is not None else _NAN,
             right.wheel_speed_radps if right.encoder_time_s is not None else _NAN),
            (cycle.position_error_est_m, cycle.cross_track_error_est_m), truth, cycle.reference)))
        if self._thread is not None:
            self._due_s = cycle.status.t_s + self._half_period_s  # (the writer's wake: no system call here)
        elif len(items) >= LOCKSTEP_MAX:
            self._drain()
        return None

    def idle(self) -> None:
        """Between two cycles (the scheduler's ``idle``): in simulated time, the queue written once it holds
        :data:`LOCKSTEP_BATCH` records; in wall time nothing (the writer thread works in the loop's sleep)."""
        if self._thread is None and len(self._items) >= LOCKSTEP_BATCH:
            self._drain()

    def on_end(self, trace_path: Path) -> Mapping[str, object]:
        """Write what is queued, finish the sinks; the report's ``recording`` section."""
        self.close()
        return {"recording": self.section()}

    # -- the writer thread -------------------------------------------------------------------------------------

    def _run(self) -> None:
        """The wall-time writer: half a period after each cycle's start, the queue written until the window's end.

        The writer keeps its own time (the cycle only notes its start, :attr:`_due_s`): a cycle that woke it
        (a queue's put) handed a loaded machine's scheduler a moment to run something else before the cycle.
        """
        stop, half = self._stop, self._half_period_s
        done_s = -math.inf  # the wake of the last window written
        while not stop.is_set():
            due = self._due_s
            if due is None or due <= done_s:  # no cycle since: until the next one's, about a period on
                stop.wait(max(done_s + 2.0 * half - time.monotonic(), 0.2 * half))
                continue
            delay = due - time.monotonic()
            if delay > 0.0 and stop.wait(delay):
                break
            done_s = due
            self._drain(until_s=due + WINDOW_END * half)
        self._drain()

    def _drain(self, *, until_s: float = math.inf) -> None:
        """Write the queue; wall time: up to ``until_s`` (monotonic), the interpreter's lock given back after each item.

        A wake's window ends before the next cycle starts: a writer still busy
        then holds the interpreter's lock for up to its switch interval (5 ms)
        each time the cycle wants it back. Under a flood of PARAM_SETs (each
        one two packets to record) the T = 10 ms loop overran 29 to 86 times in
        12 s while the writer was woken from the cycle and wrote to its queue's
        end (7 or 8 times with no recording).
        What is left waits for the next wake.
        """
        items, encoder = self._items, self._encoder
        timed = until_s < math.inf
        while True:
            if timed and time.monotonic() >= until_s:
                return
            try:
                item = items.popleft()
            except IndexError:  # empty (or emptied by a cycle that found it over its bound)
                return
            if self.write_errors:
                continue  # the recording ended at its error; the queue is still emptied
            try:
                kind = item[0]
                if kind == _CYCLE:
                    self._write(encoder.cycle(item[1]), self._k)
                    self._k += 1
                elif kind == _LINE:
                    self._write(self._lines_read(item, items), -1)
                elif kind == _CAN:
                    self._write((encoder.can_frame(*item[1:]),), -1)
                else:
                    self._write((encoder.mavlink_packet(item[1], item[2]),), -1)
            except Exception:  # noqa: BLE001 - off the cycle: counted and logged, the run goes on
                self.write_errors += 1
                log.exception("run.mcap / live view: cannot record (the recording stops here; the run goes on)")
            if timed:
                time.sleep(0)  # the interpreter's lock to a cycle that woke meanwhile

    def _lines_read(self, first: tuple[Any, ...], items: collections.deque[tuple[Any, ...]]) -> list[Message]:
        """The CAN frames of ``first`` and the line records that follow it in ``items`` (taken from it)."""
        taken = [first]
        while items and items[0][0] == _LINE:
            taken.append(items.popleft())
        frames = CanutilsLogReader(io.StringIO("".join(line for _, line, _ in taken)))
        can_frame = self._encoder.can_frame
        return [can_frame(m.timestamp, m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, dlc,
                          bytes(m.data), m.is_rx)
                for m, (_, _, dlc) in zip(frames, taken, strict=True)]

    def _write(self, messages: Sequence[Message], k: int) -> None:
        """Each message to each working sink; a sink that fails is dropped (counted, logged), the others go on."""
        for name, sink in tuple(self._active.items()):
            try:
                for spec, t_ns, data in messages:
                    sink.write(spec, t_ns, data, k if spec.per_cycle else -1)
            except Exception:  # noqa: BLE001 - off the cycle: the live view failing leaves run.mcap, and back
                del self._active[name]
                self.sink_errors[name] = self.sink_errors.get(name, 0) + 1
                log.exception("%s: cannot record (it stops here; the run and the other recording go on)",
                              "the live view" if name == "live" else "run.mcap")
        self.messages += len(messages)

    # -- the end -------------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Write what is queued, then finish and close the sinks. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        else:
            self._drain()
        try:
            if not self.write_errors:
                self._write(self._encoder.finish(), -1)
        except Exception:  # noqa: BLE001 - as in the thread
            self.write_errors += 1
            log.exception("run.mcap / live view: cannot record the run's end")
        finally:
            for sink in self._sinks.values():
                try:
                    sink.close()
                except Exception:  # noqa: BLE001 - the other sinks are still closed
                    self.write_errors += 1
                    log.exception("run.mcap / live view: cannot close")

    def section(self) -> dict[str, object]:
        """The report's ``recording`` section: each sink's, and what was lost."""
        return {**{name: sink.section() for name, sink in self._sinks.items()}, "messages": self.messages,
                "dropped": self.dropped, "write_errors": self.write_errors, "sink_errors": dict(self.sink_errors)}
