"""Errors of the firmware model.

One base error for the package; leaves also subclass the stdlib error that
fits, so callers may catch either.
"""

from __future__ import annotations

from collections.abc import Iterable


class FirmwareModelError(Exception):
    """Base of every error raised by :mod:`firmware_model`."""


class ParameterError(FirmwareModelError, ValueError):
    """One or more parameters are invalid.

    Parameters
    ----------
    violations
        ``(key, message)`` pairs, one per bad parameter; ``key`` is the full
        dotted configuration key (``controller.poles_full_1``).
    """

    def __init__(self, violations: Iterable[tuple[str, str]]) -> None:
        self.violations: tuple[tuple[str, str], ...] = tuple(violations)
        text = "; ".join(f"{key}: {msg}" for key, msg in self.violations)
        super().__init__(text or "invalid parameters")
