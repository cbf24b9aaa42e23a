"""The live one-line progress display of a run, on stderr."""

from __future__ import annotations

import sys
import time


class Progress:
    """A live one-line progress display on stderr, at most four updates a second.

    Parameters
    ----------
    enabled
        Off: every call does nothing.
    total_cycles
        Steps of the reference (100 %).
    label
        What runs, at the start of the line.
    """

    def __init__(self, enabled: bool, total_cycles: int, label: str) -> None:
        self.enabled = enabled and total_cycles > 0
        self.total = total_cycles
        self.label = label
        self._next = 0.0

    def update(self, k: int, t_s: float, state: str, law: str, pos_err: float, xte: float) -> None:
        """Show step ``k`` of the reference at run time ``t_s`` (rate-limited)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + 0.25
        pct = min(100.0, 100.0 * k / self.total)
        sys.stderr.write(f"\r{self.label} [{pct:5.1f}%] t={t_s:7.2f}s {state:<8} {law:<13} "
                         f"pos_err={pos_err:8.4f} m  xte={xte:8.4f} m ")
        sys.stderr.flush()

    def done(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
