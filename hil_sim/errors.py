"""Errors of the bench."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error raised by :mod:`hil_sim`."""
