"""Progress of a fan-out on the terminal: done/total, failures, rate, ETA (stderr, rate-limited).

On a terminal one line is rewritten at most every :data:`TTY_INTERVAL_S`;
into a file or a pipe (CI logs) a new line is written at most every
:data:`LOG_INTERVAL_S`. The last state is always written by :meth:`Progress.close`.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "format_duration"]

TTY_INTERVAL_S = 0.5
LOG_INTERVAL_S = 10.0


def format_duration(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


class Progress:
    """A progress line for ``total`` tasks.

    Parameters
    ----------
    label
        What runs (``sweep robustness``, ``bench tracking``).
    total
        Tasks to run in this invocation.
    enabled
        ``False``: nothing is written.
    stream
        Where (default ``sys.stderr``).
    skipped
        Tasks already done before (a resumed sweep), shown once at the start.
    """

    def __init__(self, label: str, total: int, *, enabled: bool = True, stream: TextIO | None = None,
                 skipped: int = 0) -> None:
        self.label = label
        self.total = total
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.failed = 0
        self._t0 = time.monotonic()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next = 0.0
        self._open = False
        if enabled and skipped:
            self.stream.write(f"{label}: {skipped} runs already recorded, {total} to go\n")
            self.stream.flush()

    def line(self) -> str:
        """The progress text now."""
        elapsed = time.monotonic() - self._t0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        text = f"{self.label}: {self.done}/{self.total} done ({pct:.1f} %), {self.failed} failed"
        if self.done:
            left = (self.total - self.done) / rate if rate > 0 else 0.0
            text += f", {rate:.2f}/s, elapsed {format_duration(elapsed)}, ETA {format_duration(left)}"
        return text

    def update(self, *, failed: bool = False) -> None:
        """One more task finished (``failed``: with an error)."""
        self.done += 1
        self.failed += int(failed)
        now = time.monotonic()
        if not self.enabled or (now < self._next and self.done < self.total):
            return
        self._next = now + (TTY_INTERVAL_S if self._tty else LOG_INTERVAL_S)
        self._write()

    def _write(self) -> None:
        if self._tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
            self._open = True
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Write the final state (and end the terminal line)."""
        if not self.enabled:
            return
        if self._tty:
            self._write()
            self.stream.write("\n")
        elif self._next == 0.0 or self.done < self.total:
            self._write()
        self.stream.flush()
