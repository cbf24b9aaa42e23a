"""The recording's error."""

from __future__ import annotations

from link.runtime.errors import RunError


class RecordingError(RunError):
    """A recording or live view cannot start: the SDK missing, an address in use or malformed."""
