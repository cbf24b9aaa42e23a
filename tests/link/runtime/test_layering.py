"""The shape of the code says what runs where: import layering and no import circles.

- ``firmware_model`` (what would be flashed) imports no I/O, no clock and
  nothing of ``link``, ``hil_sim`` or ``difftrack``;
- ``link`` (the wires and the robot's runtime) imports nothing of ``hil_sim``
  or ``difftrack`` and no plotting library;
- ``hil_sim`` (the bench) imports nothing of ``difftrack``, the public
  library API on top of everything (``difftrack -> hil_sim -> link ->
  firmware_model``);
- no module of the three packages is part of an import circle;
- importing every module of ``link.runtime``, and ``difftrack controller
  --help``, load no bench module and no matplotlib.

The import graph is read from the source with ``ast``: every ``import`` and
``from ... import`` (at module level or inside a function: a lazy import is
still a dependency), except those under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
PACKAGES = ("firmware_model", "link", "hil_sim", "difftrack")
FIRMWARE_FORBIDDEN = ("can", "cantools", "pymavlink", "socket", "threading", "asyncio", "time",
                      "subprocess", "multiprocessing", "select", "selectors", "signal")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_package: bool) -> Iterator[str]:
    """Absolute names imported by a module (``from a.b import c`` gives ``a.b`` and ``a.b.c``)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                yield from _imports(ast.Module(body=[child], type_ignores=[]), module, is_package)
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".") if is_package else module.split(".")[:-1]
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            yield base
            for alias in node.names:
                yield f"{base}.{alias.name}"
        yield from _imports(node, module, is_package)


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        deps = set(_imports(tree, name, path.name == "__init__.py"))
        graph[name] = deps
    return graph


def _external(graph: dict[str, set[str]], module: str) -> set[str]:
    return {d.split(".")[0] for d in graph[module]}


def test_firmware_model_imports_no_io_no_clock_and_nothing_above_it() -> None:
    graph = _graph()
    bad = {m: sorted(d for d in deps if d.split(".")[0] in (*FIRMWARE_FORBIDDEN, "link", "hil_sim", "difftrack"))
           for m, deps in graph.items() if m.split(".")[0] == "firmware_model"}
    assert {m: d for m, d in bad.items() if d} == {}


def test_link_imports_nothing_of_the_bench_and_no_plotting() -> None:
    graph = _graph()
    bad = {m: sorted(d for d in deps if d.split(".")[0] in ("hil_sim", "difftrack", "matplotlib"))
           for m, deps in graph.items() if m.split(".")[0] == "link"}
    assert {m: d for m, d in bad.items() if d} == {}


def test_the_bench_imports_nothing_of_the_library_api_above_it() -> None:
    graph = _graph()
    assert any(m.startswith("difftrack") for m in graph)  # the topmost room is checked too
    bad = {m: sorted(d for d in deps if d.split(".")[0] == "difftrack")
           for m, deps in graph.items() if m.split(".")[0] == "hil_sim"}
    assert {m: d for m, d in bad.items() if d} == {}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), over the project's modules."""
    nodes = set(graph)
    edges = {m: sorted(d for d in deps if d in nodes and d != m) for m, deps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_circle_and_nothing_in_a_chain() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_module_of_the_four_packages_is_in_an_import_circle() -> None:
    graph = _graph()
    # A package's own __init__ re-exporting its submodules is not a circle with them.
    for name in list(graph):
        graph[name] = {d for d in graph[name] if not name.startswith(d + ".")}
    assert _cycles(graph) == []


def _loaded_by(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print('\\n'.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120, check=True)
    return set(out.stdout.split())


def test_importing_every_runtime_module_loads_no_bench_and_no_matplotlib() -> None:
    runtime = sorted(m for m in _modules() if m.startswith("link.runtime"))
    assert "link.runtime.runner" in runtime and "link.runtime.main" in runtime
    loaded = _loaded_by("\n".join(f"import {m}" for m in runtime))
    assert sorted(m for m in loaded if m.split(".")[0] in ("hil_sim", "matplotlib")) == []


def test_controller_help_loads_no_bench_module_and_no_matplotlib() -> None:
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "hil_sim.cli", "controller", "--help"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "--bus" in proc.stdout
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert "link.runtime.main" in imported
    # hil_sim itself is the CLI's package (hil_sim.cli runs as __main__); nothing else of the bench.
    assert sorted(m for m in imported if m.startswith("hil_sim.") or m.split(".")[0] == "matplotlib") == []


@pytest.mark.parametrize("argv", [["bench", "--help"], ["run", "--help"]])
def test_the_bench_is_still_reachable_from_the_same_command(argv: list[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "hil_sim.cli", *argv], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
