"""The package's arrows point down (docs/architecture.md): physics imports nothing of ours
above it, planning only physics and the clock, the on-board packages nothing of the offline
tools, the CLI or the sim, only stealth_onboard/link imports pymavlink, only the CLI package
imports argparse, and no two modules import each other in a cycle. Read from the source
(every import statement, lazy and TYPE_CHECKING ones included: an arrow is an arrow), so it
needs nothing installed."""

from __future__ import annotations

import ast
from pathlib import Path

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

#: Leaf modules every layer may import: they import nothing of ours (checked below). The clock
#: is one: every timed decision reads the injected clock (tests/test_clock_scan.py), the
#: planners' deadlines included.
LEAVES = ("stealth_onboard.clock",)


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _breaches(layers: dict[str, tuple[str, ...]]) -> list[str]:
    """``path imports name`` for each import of ours in a layer's folder outside its
    allowed prefixes."""
    bad = []
    for layer, ok in layers.items():
        for path in _sources(PKG / layer):
            for name in _ours(_imports(path), set(MODULES)):
                if not _within(name, ok):
                    bad.append(f"{path.relative_to(ROOT)} imports {name}")
    return bad


def test_physics_and_planning_import_nothing_above_them():
    bad = _breaches({"physics": ("stealth_onboard.physics", *LEAVES),
                     "planning": ("stealth_onboard.physics", "stealth_onboard.planning",
                                  *LEAVES)})
    assert not bad, "\n".join(bad)


def test_the_leaves_import_nothing_of_ours():
    bad = {m: sorted(_ours(_imports(MODULES[m]), set(MODULES))) for m in LEAVES}
    assert not any(bad.values()), bad


def test_the_onboard_packages_import_no_tool_cli_or_sim():
    """What flies (physics, planning, mission, link, daemon) never imports the offline tools
    (analysis, campaign), the command line or the simulator."""
    above = ("stealth_onboard.analysis", "stealth_onboard.campaign", "stealth_onboard.cli",
             "sim")
    bad = [f"{p.relative_to(ROOT)} imports {n}"
           for pkg in ("physics", "planning", "mission", "link", "daemon")
           for p in _sources(PKG / pkg)
           for n in _ours(_imports(p), set(MODULES)) if _within(n, above)]
    assert not bad, "\n".join(bad)


def test_only_the_link_package_imports_pymavlink():
    bad = [f"{p.relative_to(ROOT)}" for p in _sources(PKG, ROOT / "sim")
           if any(n == "pymavlink" or n.startswith("pymavlink.") for n in _imports(p))
           and PKG / "link" not in p.parents]
    assert not bad, bad


def test_argument_parsing_only_in_the_cli_package():
    """All of the package's argument parsing is in stealth_onboard/cli (sim/__main__.py parses
    the sim processes' own options)."""
    bad = [f"{p.relative_to(ROOT)}" for p in _sources(PKG)
           if "argparse" in _imports(p) and PKG / "cli" not in p.parents]
    assert not bad, bad


def test_no_import_cycles():
    graph = {m: _ours(_imports(p), set(MODULES)) - {m} for m, p in MODULES.items()}
    # a module's own packages are imported before it anyway (``from . import sibling`` names
    # the package): not an arrow of its own; a package's __init__ importing its modules is one
    for m in graph:
        graph[m] = {n for n in graph[m] if not m.startswith(n + ".")}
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
    assert "stealth_onboard.clock" in _imports(PKG / "planning" / "termination.py")
    assert "stealth_onboard.analysis.evaluate" in _imports(ROOT / "sim" / "replay.py")
    assert len(MODULES) > 50
