"""Errors of the link layer."""

from __future__ import annotations


class LinkError(Exception):
    """Base of every error raised by :mod:`link`."""


class DecodeError(LinkError, ValueError):
    """A frame or packet could not be decoded (wrong length, NaN, out of range)."""


class BusSpecError(LinkError, ValueError):
    """A bus specification string could not be understood or opened."""
