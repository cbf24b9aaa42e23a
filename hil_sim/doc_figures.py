"""The figures the docs quote, regenerated from the commands that produce them.

A figure in a page (README.md, docs/*.md) sits between two markers, which
Markdown renders as nothing::

    <!-- generated: first-hour/baseline-summary -->
    ```
    ... what the command printed ...
    ```
    <!-- /generated -->

or inline: ``within <!-- generated: first-hour/spread -->0.7<!-- /generated --> %``.
:data:`PAGES` names, page by page, the producer of each: a function of a
:class:`Session`, which runs each command line once (lockstep: fast and
the same bytes every time) in a scratch directory and keeps what it
printed and wrote. :func:`check_pages` compares every marked figure with
what the commands give now; :func:`write_pages` rewrites them
(``difftrack docs --write``). A change that moves a figure therefore fails
``difftrack docs`` (and its test) until the page moves with it. A producer
whose page draws a conclusion checks the conclusion's premise too: if it
no longer holds, it raises :class:`StaleClaim`, which says what to rewrite.

The commands themselves are run through the :data:`Shell` the door hands
in (:mod:`hil_sim.commands.docs`: ``difftrack`` in this process), so this
module names no command module. The producers of each page are in their own
module (:mod:`hil_sim.doc_pages`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil_sim.errors import SimError


@dataclass(frozen=True, slots=True)
class CommandOutput:
    """What one command line printed, and its exit code."""

    code: int
    stdout: str
    stderr: str


Shell = Callable[[str], CommandOutput]
"""Runs one ``difftrack ...`` command line in the scratch directory (the door's)."""


class StaleClaim(SimError):
    """A page's conclusion no longer follows from the figures it quotes: rewrite it."""


class FigureError(SimError):
    """A marker without a producer, a producer without a marker, or a command that failed."""


@dataclass(slots=True)
class Session:
    """The commands of one check or rewrite, each command line run once, in ``scratch``."""

    shell: Shell
    scratch: Path
    #: The repository (the committed results the pages quote, ``bench/*.json``).
    root: Path = Path(".")
    _runs: dict[str, CommandOutput] = field(default_factory=dict)

    def run(self, line: str, *, expect: int | None = 0) -> CommandOutput:
        """The output of ``line`` (run the first time it is asked for); ``expect``: its exit code."""
        out = self._runs.get(line)
        if out is None:
            out = self._runs[line] = self.shell(line)
        if expect is not None and out.code != expect:
            raise FigureError(f"{line!r} exited {out.code}, not {expect}: {out.stderr.strip()[-300:]}")
        return out

    def report(self, line: str, run_dir: str, *, expect: int | None = 0) -> dict[str, Any]:
        """``report.json`` of the run ``line`` writes into ``run_dir`` (relative to the scratch directory)."""
        self.run(line, expect=expect)
        doc: dict[str, Any] = json.loads((self.scratch / run_dir / "report.json").read_text(encoding="utf-8"))
        return doc


Figure = Callable[[Session], str]
"""A figure's producer: the text between its markers."""

_MARKER = re.compile(r"<!-- generated: (?P<name>[\w./-]+) -->(?P<body>.*?)<!-- /generated -->", re.DOTALL)


@dataclass(frozen=True, slots=True)
class Difference:
    """A marked figure that differs from what its command gives now."""

    page: str
    name: str
    quoted: str
    now: str

    def describe(self) -> str:
        """Two lines: where, what the page says and what the command gives."""
        return f"{self.page}: {self.name}: the page quotes {self.quoted!r}, the command gives {self.now!r}"


def _figures(text: str) -> list[tuple[str, str]]:
    return [(m["name"], m["body"]) for m in _MARKER.finditer(text)]


def render(page: str, text: str, figures: Mapping[str, Figure], session: Session) -> tuple[str, list[Difference]]:
    """``text`` with every marked figure produced anew, and the figures that changed.

    Raises
    ------
    FigureError
        A marker names no producer of this page, or a producer has no marker.
    StaleClaim
        A producer's premise no longer holds.
    """
    named = [name for name, _ in _figures(text)]
    unknown = sorted(set(named) - set(figures))
    unmarked = sorted(set(figures) - set(named))
    if unknown or unmarked:
        raise FigureError(f"{page}: markers without a producer {unknown}, producers without a marker {unmarked}")
    differences: list[Difference] = []

    def replace(m: re.Match[str]) -> str:
        now = figures[m["name"]](session)
        if now != m["body"]:
            differences.append(Difference(page, m["name"], m["body"], now))
        return f"<!-- generated: {m['name']} -->{now}<!-- /generated -->"

    return _MARKER.sub(replace, text), differences


def check_pages(root: Path, session: Session, pages: Mapping[str, Mapping[str, Figure]],
                only: str | None = None) -> list[Difference]:
    """Every marked figure of ``pages`` (relative to ``root``) against its producer; the differences."""
    session.root = root
    out: list[Difference] = []
    for page, figures in pages.items():
        if only is None or only == page:
            out += render(page, (root / page).read_text(encoding="utf-8"), figures, session)[1]
    return out


def write_pages(root: Path, session: Session, pages: Mapping[str, Mapping[str, Figure]],
                only: str | None = None) -> list[Difference]:
    """Rewrite every marked figure of ``pages``; the figures that changed."""
    session.root = root
    out: list[Difference] = []
    for page, figures in pages.items():
        if only is not None and only != page:
            continue
        path = root / page
        text, differences = render(page, path.read_text(encoding="utf-8"), figures, session)
        if differences:
            path.write_text(text, encoding="utf-8")
        out += differences
    return out


# ------------------------------------------------------------------ helpers for the producers

def block(text: str, lang: str = "") -> str:
    """A fenced block between markers on lines of their own."""
    return f"\n```{lang}\n{text.rstrip()}\n```\n"


def summary_lines(stdout: str, *labels: str) -> str:
    """The lines of a run's summary table whose label starts with one of ``labels``, as printed, in order."""
    lines = [line for line in stdout.splitlines() if line.startswith("  ") and not line.startswith("  outputs:")]
    picked = [next((line for line in lines if line[2:].startswith(label)), None) for label in labels]
    missing = [label for label, line in zip(labels, picked, strict=True) if line is None]
    if missing:
        raise FigureError(f"the summary has no line {missing}")
    return "\n".join(line for line in picked if line is not None)


def table_rows(markdown: str, *names: str) -> str:
    """A Markdown table's header, its rule and the rows named ``names`` (by their first cell), in order."""
    rows = [line for line in markdown.splitlines() if line.startswith("|")]
    head = rows[:2]
    picked = [next((r for r in rows[2:] if r.split("|")[1].strip() == name), None) for name in names]
    missing = [n for n, r in zip(names, picked, strict=True) if r is None]
    if missing:
        raise FigureError(f"the table has no row {missing}")
    return "\n".join(head + [r for r in picked if r is not None])


def claim(holds: bool, what: str) -> None:
    """A page's conclusion needs ``holds``; when it does not, :class:`StaleClaim` says ``what`` to rewrite."""
    if not holds:
        raise StaleClaim(what)
