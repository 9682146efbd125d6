"""Step length, turn set and goal closure of the lattice planners, sized to the airframe and
the net (the ``"auto"`` rule of the improved A* and SAS; docs/planners.md, "Step sizing").

The paper's l_min = 3 km and its 15-30 deg turns fit its airframe (500 km/h, 45 deg bank:
r_min = 1.97 km, so a full 60 deg turn fits on a 2.3 km leg). A 700 km/h, 30 deg airframe has
r_min = 6.7 km: on 3 km steps no turn above 25 deg fits (the lead r_min tan(turn / 2) of both
turns of a step must fit in it), so the search sees 15 deg per step where it thinks in 30 deg
bins, and its lattice field h (whose moves never checked the lead) steered it at turns it
could not fly. The rule here:

- **step** = clamp(max(L_fly, L_net), ``min_km``, ``max_km``):
  L_fly = 2 r_min tan(``turn_per_step`` / 2) * (1 + 1e-6), the shortest step on which a turn
  of ``turn_per_step`` (default 30 deg, one learned-h / lattice course bin) fits at both ends,
  so the search can turn as tightly as the airframe can at every step; L_net =
  ``net_fraction`` (0.6) x the median nearest-neighbour distance of the active radars, so a
  gap between two radars is less than two steps wide and a waypoint can sit in it (no radars
  or one: the region's diagonal / 12). ``min_km`` (2.5) and ``max_km`` (the region's
  diagonal / 6, so a route has a few steps at least) bound it: on dense nets shorter steps
  flew no lower (each step adds a banked turn near the radars, and a look-ahead of N steps
  sees less far) and cost more look-aheads (docs/planners.md, "Step sizing").
- **turns**: 2 ``turn_levels`` + 1 course changes evenly over +- the largest turn that fits on
  two step-long legs (:func:`physics.turns.max_turn_rad`), within phi_max: no wasted branch on
  an unflyable turn, and the full turn per step the airframe allows.
- **goal closure**: the goal leg may be up to max(2 step, 2 r_min) long, so an airframe that
  needs room to line up with the goal can do it on one straight leg.
- **the lattice field** (initial h) gets moves of max(step, L_fly(one course bin)) with turns
  of whole bins that fit on them, so each of its moves is flyable too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.turns import max_turn_rad, shortest_leg_km
from .options import OptionError, check_fields, number, option, or_none

_FIT = 1.0 + 1e-6  # a step just long enough that the turn's leads fit, not equal to it


@dataclass(frozen=True)
class StepRule:
    """Options of the ``"auto"`` rule (see the module docstring for why each); each field is
    checked as it is set (:mod:`.options`)."""

    # the turn every step must allow (sets L_fly)
    turn_per_step_deg: float = option(30.0, number(above=0.0, below=180.0))
    # L_net = this x the median nearest-neighbour radar distance
    net_fraction: float = option(0.6, number(above=0.0))
    min_km: float = option(2.5, number(above=0.0))  # the step's floor
    # its ceiling (None: the region's diagonal / 6)
    max_km: float | None = option(None, or_none(number(above=0.0)))
    turn_levels: int = option(4, number(min=1, integer=True))  # turns per side (2 levels + 1)

    def __post_init__(self):
        check_fields(self)
        if self.max_km is not None and self.max_km < self.min_km:
            raise OptionError("max_km", f"None or a number >= min_km ({self.min_km:g})",
                              self.max_km)


@dataclass(frozen=True)
class StepSizing:
    """The step geometry of one problem."""

    step_km: float
    turns_rad: np.ndarray  # course changes per step, ascending, symmetric, 0 included
    max_turn_rad: float
    goal_leg_max_km: float
    r_min_km: float
    spacing_km: float | None  # median nearest-neighbour radar distance (None: < 2 radars)
    fly_km: float  # L_fly
    net_km: float  # L_net


def radar_spacing_km(problem) -> float | None:
    """Median horizontal nearest-neighbour distance of the problem's active radars, km
    (None for fewer than two)."""
    sites = [s for s, on in zip(problem.net.sites, problem.active, strict=True) if on]
    if len(sites) < 2:
        return None
    xy = np.array([[s.x_km, s.y_km] for s in sites], dtype=float)
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def region_diagonal_km(region) -> float:
    return float(np.hypot(*(np.asarray(region.hi[:2]) - np.asarray(region.lo[:2]))))


def auto_step(problem, rule: StepRule = StepRule()) -> StepSizing:
    """The step geometry the ``"auto"`` rule gives ``problem`` (module docstring)."""
    r_min = problem.limits.min_turn_radius_km
    phi_max = math.radians(problem.limits.max_heading_change_deg)
    diag = region_diagonal_km(problem.region)
    fly = float(shortest_leg_km(r_min, math.radians(rule.turn_per_step_deg))) * _FIT
    spacing = radar_spacing_km(problem)
    net = rule.net_fraction * spacing if spacing is not None else diag / 12.0
    hi = diag / 6.0 if rule.max_km is None else rule.max_km
    step = float(min(max(fly, net, rule.min_km), max(hi, rule.min_km)))
    turns = turn_set(r_min, phi_max, step, rule.turn_levels)
    return StepSizing(step, turns, float(turns[-1]), max(2.0 * step, 2.0 * r_min), r_min,
                      spacing, fly, net)


def turn_set(r_min_km: float, phi_max_rad: float, step_km: float, levels: int) -> np.ndarray:
    """2 ``levels`` + 1 course changes evenly over +- the largest turn whose lead fits on two
    step-long legs, within phi_max (0 exactly in the middle)."""
    top = float(min(phi_max_rad, max_turn_rad(r_min_km, step_km, step_km))) * (1.0 - 1e-9)
    turns = np.linspace(-top, top, 2 * levels + 1)
    turns[levels] = 0.0
    return turns


def lattice_moves(r_min_km: float, phi_max_rad: float, step_km: float, bin_rad: float):
    """(move length, turns) of a course-bin lattice whose moves are flyable: moves of at least
    the step and long enough for a one-bin turn to fit at both ends; turns of whole bins whose
    lead fits on such moves, within phi_max."""
    length = max(step_km, float(shortest_leg_km(r_min_km, bin_rad)) * _FIT)
    top = min(phi_max_rad, float(max_turn_rad(r_min_km, length, length)))
    k = math.floor(top / bin_rad + 1e-9)
    return length, bin_rad * np.arange(-k, k + 1, dtype=float)

