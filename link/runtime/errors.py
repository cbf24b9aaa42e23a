"""Errors of the onboard runtime."""

from __future__ import annotations

from link.errors import LinkError


class RunError(LinkError, RuntimeError):
    """A run cannot start or go on: no drives on the bus, a bad combination of parts."""


class RunInterrupted(RunError):
    """SIGINT or SIGTERM arrived before the loop started (while waiting for the drives)."""
