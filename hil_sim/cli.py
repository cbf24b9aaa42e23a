"""The ``difftrack`` command line (placeholder entry until the harness lands)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``difftrack`` console script."""
    print("difftrack: the run command is being built", file=sys.stderr)
    return 2
