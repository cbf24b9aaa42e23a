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
        Steps of the reference (100 %) at the start.
    label
        What runs, at the start of the line.
    estimated
        The errors shown are the firmware's own estimate (no truth): labelled so.
    """

    def __init__(self, enabled: bool, total_cycles: int, label: str, *, estimated: bool = False) -> None:
        self.enabled = enabled and total_cycles > 0
        self.label = label
        self.tag = "(est) " if estimated else ""
        self._next = 0.0

    def update(self, step: int, total: int, t_s: float, state: str, law: str, pos_err: float, xte: float) -> None:
        """Show the furthest reference ``step`` of ``total`` at run time ``t_s`` (rate-limited).

        ``pos_err`` and ``xte`` are this cycle's errors (NaN when not tracking: shown as ``-``).
        """
        if not self.enabled:
            return
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + 0.25
        pct = min(100.0, 100.0 * max(step, 0) / total) if total > 0 else 0.0
        pe = f"{pos_err:8.4f}" if pos_err == pos_err else f"{'-':>8}"
        ct = f"{xte:8.4f}" if xte == xte else f"{'-':>8}"
        sys.stderr.write(f"\r{self.label} [{pct:5.1f}%] t={t_s:7.2f}s {state:<8} {law:<13} "
                         f"pos_err{self.tag}={pe} m  xte{self.tag}={ct} m ")
        sys.stderr.flush()

    def done(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
