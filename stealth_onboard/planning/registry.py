"""Algorithm names -> planners. The same names everywhere: CLI options, compare's rows, docs."""

from __future__ import annotations

from collections.abc import Callable

from .base import Planner

ALGORITHMS = ("improved-astar", "improved-astar-paper", "sas", "dstar")
REFERENCE = "reference"
"""The slow reference search (planning/reference.py): made by :func:`make_planner` for
benchmarks, but not one of ALGORITHMS (the onboard planners the CLI, compare and the daemon
offer): it takes seconds to minutes per plan."""
DEFAULT_ALGORITHM = "improved-astar"


def _improved(**kw) -> Planner:
    from .improved_astar import ImprovedAStar

    return ImprovedAStar(variant="improved", **kw)


def _paper(**kw) -> Planner:
    from .improved_astar import ImprovedAStar

    return ImprovedAStar(variant="paper", **kw)


def _sas(**kw) -> Planner:
    from .sas import SparseAStar

    return SparseAStar(**kw)


def _dstar(**kw) -> Planner:
    from .dstar import DStar

    return DStar(**kw)


def _reference(**kw) -> Planner:
    from .reference import ReferencePlanner

    return ReferencePlanner(**kw)


_FACTORIES: dict[str, Callable[..., Planner]] = {
    "improved-astar": _improved, "improved-astar-paper": _paper, "sas": _sas, "dstar": _dstar,
    REFERENCE: _reference}


def make_planner(name: str, **options) -> Planner:
    """A new planner by its name (one of :data:`ALGORITHMS`, or :data:`REFERENCE`); unknown names
    raise ValueError."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}: expected one of "
                         f"{', '.join((*ALGORITHMS, REFERENCE))}") from None
    return factory(**options)
