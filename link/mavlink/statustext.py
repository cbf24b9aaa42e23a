"""STATUSTEXT with a budget: events must never flood the link.

A token bucket (``rate_hz`` sustained, ``burst`` at once) meters what goes
out; a bounded queue holds the rest. A text already waiting in the queue is
not queued again: its entry counts the repeat and goes out once, as "TEXT
(xN)", so an event is never queued behind repeats of another (a ground
station retrying a refused command ten times queues one refusal, not ten,
and the next event goes out right after it). The most severe text waiting
goes out first (oldest first among equals), so a warning never waits
behind a run of notices. When the queue is full an
info-level text is dropped first (the oldest one, or the new one if it is
info-level itself), so warnings and failsafe reasons survive a flood of
law-switch notices; every drop is counted and, once the queue has drained,
reported in one "N messages suppressed" line. Texts are cut to the 50
characters one STATUSTEXT holds (the repeat count kept).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from typing import Any

from link.mavlink.records import Severity

QUEUE_LEN = 16
COOLDOWN_S = 5.0
TEXT_LEN = 50


class StatusTexts:
    """Queue and meter STATUSTEXT messages.

    Parameters
    ----------
    rate_hz, burst
        Token bucket: sustained messages per second and the bucket size.
    """

    def __init__(self, rate_hz: float, burst: int) -> None:
        self._rate_hz = rate_hz
        self._burst = float(burst)
        self._tokens = float(burst)
        self._queue: collections.deque[list[Any]] = collections.deque()  # [text, severity, times said]
        self._unreported = 0
        self._said: dict[str, float] = {}
        self._last_s: float | None = None
        self.dropped = 0
        self.sent = 0
        self.repeats = 0

    @property
    def pending(self) -> bool:
        """Texts (or a suppression count) wait to go out."""
        return bool(self._queue) or self._unreported > 0

    def next_send_s(self, now_s: float) -> float:
        """When :meth:`drain` can send next: now with a token in the bucket, else when one has refilled."""
        if not self.pending:
            return math.inf
        if self._tokens >= 1.0 or self._last_s is None:
            return now_s
        return self._last_s + (1.0 - self._tokens) / self._rate_hz

    def say(self, text: str, severity: Severity = Severity.INFO) -> None:
        """Queue ``text``; see the module notes for repeats and for what a full queue drops."""
        sev = int(severity)
        for entry in self._queue:
            if entry[0] == text and entry[1] == sev:
                entry[2] += 1
                self.repeats += 1
                return
        if len(self._queue) >= QUEUE_LEN:
            victim = next((i for i, entry in enumerate(self._queue) if entry[1] >= Severity.NOTICE), None)
            self._unreported += 1
            self.dropped += 1
            if victim is None and severity >= Severity.NOTICE:
                return
            del self._queue[victim if victim is not None else 0]
        self._queue.append([text, sev, 1])

    def say_once(self, key: str, text: str, now_s: float, severity: Severity = Severity.WARNING) -> None:
        """:meth:`say`, at most once per :data:`COOLDOWN_S` for ``key``."""
        last = self._said.get(key)
        if last is None or now_s - last >= COOLDOWN_S:
            if len(self._said) >= 256:  # keys may come from the wire: stay bounded
                self._said.clear()
            self._said[key] = now_s
            self.say(text, severity)

    def drain(self, now_s: float, send: Callable[[int, bytes], None]) -> None:
        """Send what the budget allows: ``send(severity, text_bytes)``."""
        if self._last_s is not None:
            self._tokens = min(self._burst, self._tokens + self._rate_hz * max(now_s - self._last_s, 0.0))
        self._last_s = now_s
        while self._tokens >= 1.0 and (self._queue or self._unreported):
            if self._queue:
                queue = self._queue
                first = min(range(len(queue)), key=lambda i: queue[i][1])  # the most severe, oldest first
                text, severity, times = queue[first]
                del queue[first]
                data = text.encode("ascii", "replace")
                if times > 1:
                    suffix = f" (x{times})".encode("ascii")
                    data = data[:TEXT_LEN - len(suffix)] + suffix
            else:
                data = f"{self._unreported} messages suppressed".encode("ascii")
                severity = int(Severity.NOTICE)
                self._unreported = 0
            send(severity, data[:TEXT_LEN])
            self.sent += 1
            self._tokens -= 1.0
