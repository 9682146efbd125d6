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


def default_options(name: str):
    """The options object ``name``'s planner starts from (its preset), for the onboard
    planners (:data:`ALGORITHMS`): configuration files are read field by field against it."""
    if name == "improved-astar":
        from .improved_astar import IMPROVED

        return IMPROVED
    if name == "improved-astar-paper":
        from .improved_astar import PAPER

        return PAPER
    if name == "sas":
        from .sas import SasOptions

        return SasOptions()
    if name == "dstar":
        from .dstar import DStarOptions

        return DStarOptions()
    raise ValueError(f"unknown algorithm {name!r}: expected one of {', '.join(ALGORITHMS)}")


def make_planner(name: str, **options) -> Planner:
    """A new planner by its name (one of :data:`ALGORITHMS`, or :data:`REFERENCE`); unknown names
    raise ValueError. ``options``: keyword overrides of single options, or ``options=`` a whole
    options object (:func:`default_options`'s type); a bad or unknown one raises
    :class:`~.options.OptionError` naming it."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}: expected one of "
                         f"{', '.join((*ALGORITHMS, REFERENCE))}") from None
    return factory(**options)
