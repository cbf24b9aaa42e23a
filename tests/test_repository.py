"""The repository stands alone: its docs link only to files inside it, and nothing names a place outside it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_every_relative_link_of_a_page_is_a_file_of_the_repository(page: Path) -> None:
    targets = [t for t in LINK.findall(page.read_text(encoding="utf-8")) if "://" not in t]
    for target in targets:
        path = (page.parent / target).resolve()
        assert path.is_relative_to(ROOT) and path.exists(), f"{page.name}: {target}"


def test_the_readme_indexes_every_doc_page() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert sorted(p.name for p in (ROOT / "docs").glob("*.md") if f"](docs/{p.name})" not in readme) == []


def test_no_tracked_file_names_the_tree_beside_the_checkout() -> None:
    # A user's clone has nothing beside it: the sibling folder of notes the project grew beside is never
    # read or linked (its name is spelt in two pieces here, so this file does not match itself).
    sibling = "/".join(("..", "sha" "red"))
    argv = ["git", "grep", "-n", "-I", "-F", "-e", sibling, "--", "."]
    tracked = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    assert tracked.returncode == 1 and tracked.stdout == ""  # git grep: 1 = nothing found


PACKAGES = ("firmware_model", "link", "hil_sim", "difftrack")
ROOM_LINES = 500  # a room a maintainer can hold: the house's cap on a module's length


def test_no_module_of_the_four_packages_is_longer_than_a_room() -> None:
    long = {p.relative_to(ROOT).as_posix(): n for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > ROOM_LINES}
    assert long == {}
