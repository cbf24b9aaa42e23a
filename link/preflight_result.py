"""What a pre-flight found, for any drive family: each check of each drive, and the refusal.

A family's pre-flight (:mod:`link.odrive.preflight`, :mod:`link.cia402.preflight`)
runs its own table of ``(name, check)`` pairs and returns a
:class:`PreflightResult`; the drive port prints each :class:`Check`'s line,
puts :meth:`PreflightResult.as_dict` into the run report and raises
:class:`PreflightError` when a check failed.
"""

from __future__ import annotations

from dataclasses import dataclass

from link.errors import LinkError

__all__ = ["Check", "PreflightError", "PreflightResult"]


class PreflightError(LinkError):
    """The pre-flight refused arming; ``result`` holds every check."""

    def __init__(self, result: PreflightResult) -> None:
        super().__init__(result.refusal())
        self.result = result


@dataclass(frozen=True, slots=True)
class Check:
    """One check of one drive: passed, passed with a warning, or failed."""

    name: str
    side: str
    node_id: int
    ok: bool
    detail: str
    warning: bool = False

    def line(self) -> str:
        """``"ok   watchdog     left (node 0): enabled, 0.25 s"``."""
        verdict = "FAIL" if not self.ok else ("warn" if self.warning else "ok")
        return f"{verdict:<4} {self.name:<14} {self.side} (node {self.node_id}): {self.detail}"

    def as_dict(self) -> dict[str, object]:
        """The record in the run report's ``preflight`` section."""
        return {"check": self.name, "side": self.side, "node_id": self.node_id, "ok": self.ok,
                "warning": self.warning, "detail": self.detail}


@dataclass(frozen=True, slots=True)
class PreflightResult:
    """Every check of both drives."""

    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        """No check failed (warnings pass)."""
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.ok)

    def refusal(self) -> str:
        """One sentence naming every failed check (or that none failed)."""
        if self.ok:
            return "pre-flight passed"
        return "pre-flight refused arming: " + "; ".join(
            f"{c.name} ({c.side}, node {c.node_id}): {c.detail}" for c in self.failed)

    def as_dict(self) -> dict[str, object]:
        """The run report's ``preflight`` section."""
        return {"ok": self.ok, "checks": [c.as_dict() for c in self.checks]}
