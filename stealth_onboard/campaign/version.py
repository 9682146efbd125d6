"""The code version stored in every campaign row: what resume compares before reusing a row.

``PACKAGE+HASH``: the package's version and the first 12 hex digits of a SHA-256 over the
source files that decide a row's figures (their paths relative to the project and their
bytes, in sorted order). A compare flight depends on the planners, the physics, the flight
harness and the scenario loader (:data:`COMPARE_SOURCES`); a lock-step replay also on the
simulator, the daemon and the link it runs as processes (:data:`REPLAY_SOURCES`). Editing the
summary, the report, the runner, the CLI or the docs changes neither. A git commit is not
used: it changes with every commit to anything, misses uncommitted edits, and a cluster's
nodes need not have the repository.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from .. import __version__

PROJECT = Path(__file__).resolve().parents[2]
"""The folder holding the ``stealth_onboard`` and ``sim`` packages."""

COMPARE_SOURCES = (
    "stealth_onboard/planning", "stealth_onboard/physics", "stealth_onboard/analysis/compare.py",
    "stealth_onboard/analysis/flights.py", "stealth_onboard/analysis/evaluate.py",
    "stealth_onboard/scenario.py", "stealth_onboard/validation.py", "stealth_onboard/clock.py",
    "stealth_onboard/campaign/tasks.py",
)
REPLAY_SOURCES = COMPARE_SOURCES + (
    "sim", "stealth_onboard/daemon", "stealth_onboard/link", "stealth_onboard/mission",
    "stealth_onboard/geo.py",
)


def source_files(sources, root: Path = PROJECT) -> list[Path]:
    """The ``*.py`` files of ``sources`` (files, or folders searched recursively), sorted;
    a listed path that is missing is skipped (a module moved away is no longer a source)."""
    out: set[Path] = set()
    for s in sources:
        p = root / s
        if p.is_dir():
            out.update(q for q in p.rglob("*.py") if "__pycache__" not in q.parts)
        elif p.is_file():
            out.add(p)
    return sorted(out)


def source_hash(sources, root: Path = PROJECT) -> str:
    h = hashlib.sha256()
    for f in source_files(sources, root):
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()


@functools.cache
def code_version(replay: bool = False) -> str:
    """This process's code version for compare rows (``replay``: for replay rows). Cached:
    a worker computes it once."""
    return f"{__version__}+{source_hash(REPLAY_SOURCES if replay else COMPARE_SOURCES)[:12]}"
