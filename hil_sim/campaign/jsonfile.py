"""Reading the JSON files a run leaves behind (``report.json``, ``campaign.json``, ``emulator.json``).

A process killed mid-run, or one that never started, may leave such a file
missing or half-written; the campaign reads that as "no data", not as an
error of its own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def load_json(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``.

    Parameters
    ----------
    path
        The file to read.

    Returns
    -------
    dict or None
        The decoded object; ``None`` when the file is missing or unreadable,
        or its text is not valid JSON.
    """
    try:
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data
