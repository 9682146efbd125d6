"""Where pymavlink enters: only through stealth_onboard.link.dialect. The message types, the codec,
both ends of the mission protocol and the project's mission items import without it, so the
daemon's logic and the file formats can be used (and tested) without loading pymavlink.

Read from the source (every import statement, lazy ones included; importing ``a.b.c`` runs
``a/__init__`` and ``a/b/__init__`` first), so nothing is imported here."""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "stealth_onboard"

PURE = (
    "stealth_onboard.link.messages",
    "stealth_onboard.link.codec",
    "stealth_onboard.link.errors",
    "stealth_onboard.link.signing",
    "stealth_onboard.link.lockstep",
    "stealth_onboard.link.mission_common",
    "stealth_onboard.link.mission_client",
    "stealth_onboard.link.mission_server",
    "stealth_onboard.mission.items",
)


def _name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


MODULES = {_name(p): p for p in PKG.rglob("*.py")}


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts) + 1)}


@cache
def _direct(module: str) -> frozenset[str]:
    """Every module ``module``'s source imports, parents included."""
    path = MODULES[module]
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = (package[: len(package) - node.level + 1] if node.level else [])
            mod = ".".join(base + ([node.module] if node.module else []))
            names = [mod] + [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES]
        else:
            continue
        for n in names:
            out |= _with_parents(n)
    return frozenset(out)


def _reaches_pymavlink(module: str) -> list[str]:
    """The chain of imports from ``module`` to pymavlink, or [] if there is none."""
    seen: set[str] = set()
    stack = [(m, [module, m]) for m in sorted(_with_parents(module) - {module})]
    stack.append((module, [module]))
    while stack:
        m, chain = stack.pop()
        if m == "pymavlink":
            return chain
        if m in seen or (m not in MODULES and m != "pymavlink"):
            continue
        seen.add(m)
        stack.extend((n, [*chain, n]) for n in sorted(_direct(m)))
    return []


def test_the_pure_modules_do_not_import_pymavlink():
    bad = {m: " -> ".join(chain) for m in PURE if (chain := _reaches_pymavlink(m))}
    assert not bad, bad


def test_opening_a_link_does_import_it():
    """Not vacuous: the scan follows imports to pymavlink where they are."""
    for m in ("stealth_onboard.link.connection", "stealth_onboard.link.tlog",
              "stealth_onboard.link.dialect.cache"):
        assert _reaches_pymavlink(m), m
    assert all(m in MODULES for m in PURE)
