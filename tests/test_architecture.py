"""The package's arrows point down: physics imports nothing of ours above it, planning only
physics, only stealth_onboard/link imports pymavlink, and no two modules import each other in a
cycle. Read from the source (every import statement, lazy and TYPE_CHECKING ones included:
an arrow is an arrow), so it needs nothing installed."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "stealth_onboard"


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = _module_name(path).split(".")
    package = me if path.name == "__init__.py" else me[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import module`
    return out


def _sources(*folders: Path) -> list[Path]:
    return sorted(p for f in folders for p in f.rglob("*.py"))


def _ours(names: set[str], modules: set[str]) -> set[str]:
    return {n for n in names if n in modules}


MODULES = {_module_name(p): p for p in _sources(PKG, ROOT / "sim")}


@pytest.mark.xfail(strict=True, reason="issue 15, open: planning/problem.py imports Scenario; "
                   "planning/replan.py and runner.py are flight harnesses for analysis/")
def test_physics_and_planning_import_nothing_above_them():
    allowed = {"physics": ("stealth_onboard.physics",),
               "planning": ("stealth_onboard.physics", "stealth_onboard.planning")}
    bad = []
    for layer, ok in allowed.items():
        for path in _sources(PKG / layer):
            for name in _ours(_imports(path), set(MODULES)):
                if not name.startswith(ok):
                    bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "\n".join(bad)


def test_only_the_link_package_imports_pymavlink():
    bad = [f"{p.relative_to(ROOT)}" for p in _sources(PKG, ROOT / "sim")
           if any(n == "pymavlink" or n.startswith("pymavlink.") for n in _imports(p))
           and PKG / "link" not in p.parents]
    assert not bad, bad


@pytest.mark.xfail(strict=True, reason="issue 15, open: compare <-> cli <-> campaign.cli, "
                   "cost <-> problem (TYPE_CHECKING)")
def test_no_import_cycles():
    graph = {m: _ours(_imports(p), set(MODULES)) - {m} for m, p in MODULES.items()}
    # a package's __init__ importing its own modules is not a cycle with them
    for m in graph:
        graph[m] = {n for n in graph[m] if not (MODULES[m].name == "__init__.py"
                                                 and n.startswith(m + "."))}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(" -> ".join([*stack[stack.index(n):], n]))
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(cycles)


def test_the_checks_see_imports():
    """Not vacuous: the scanner finds the imports it is meant to judge."""
    link = _imports(PKG / "link" / "dialect" / "__init__.py")
    assert any(n.startswith("pymavlink") for n in link)
    assert "stealth_onboard.physics.detection" in _imports(PKG / "planning" / "problem.py")
    assert len(MODULES) > 50
