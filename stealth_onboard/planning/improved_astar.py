"""The paper's improved A*: LRTA* with an N-step MPC look-ahead (section IV.D, eq. 18-20, Table 3).

From the vehicle's state the planner runs *trials*: at each step it enumerates control sequences
of N steps (course change, climb) that respect eq. 3-5, prices them with J(k) of eq. 18
(:meth:`CostModel.edges`, one vectorised call per look-ahead depth), picks the sequence with the
lowest f = omega h(leaf) + (1 - omega) J (eq. 20; the improved variant adds a peak term),
applies its first control (receding horizon), and learns h(n) <- max(h(n), min(J + h(leaf)))
(Table 3, line 8). Sequences may end early with a *goal leg* straight onto ``goal_km`` when
that leg is flyable: this is the search closure, so the route always ends exactly at the goal
with a turn the vehicle can fly.

Flyability is judged as ``check_route`` judges the route and as ``sample_route`` flies it:
from the start state (a takeover after a pop-up) the vehicle turns where it is, on an arc of
radius r_min to the tangent of the first leg, so the first leg's straight part -- the room the
next turn's lead must fit in -- and the course it arrives on are those of that arc, not of the
waypoint polyline (``cost.start_arc``). Edges are priced once per picture (a cache keyed by the
edge's start, course and end): the next step's look-ahead re-walks much of this one's tree.

Completeness (the paper's "dead loops" remark): look-ahead sequences that leave the region or
break a limit are infeasible; a state with no feasible continuation gets h = inf and the trial
backs up one step; when a trial returns to a (cell, course-bin) key it already visited on its
own route, the loop is cut out of the route (the trial continues from the earlier visit, whose
h has since been raised); a trial longer than ``max_trial_steps`` restarts from the start with
the learned h (repeated trials). The learned h table persists across :meth:`replan` calls and
an APPROXIMATE (budget-limited) trial resumes where it stopped. See docs/planners.md.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from itertools import repeat
from typing import NamedTuple

import numpy as np

from ..clock import wall_s
from ..physics import work
from ..physics.limits import check_route
from ..physics.turns import start_arc
from . import _cost_kernel, _search_kernel
from ._cost_to_go import GridCostToGo, LatticeCostToGo
from ._lookahead import Lookahead as _Lookahead
from ._lookahead import turn_ok as _turn_ok
from .base import invalid_result, make_result
from .cost import CostModel, route_cost, route_peak_p_net
from .options import (
    boolean,
    check_fields,
    choice,
    nested,
    number,
    numbers_tuple,
    option,
    options_from,
    or_auto,
    or_none,
)
from .pd_cache import PdCache
from .problem import PlanningProblem
from .reference import ReferencePlanner
from .result import PlannerStatus, PlanResult
from .steps import StepRule, auto_step, lattice_moves, turn_set
from .termination import ExpansionCap, Never, Termination, left, wall_seconds_left

VARIANTS = ("improved", "paper")

_NUM = number()
_POS = number(above=0.0)
_NONNEG = number(min=0.0)


@dataclass(frozen=True, slots=True)
class ImprovedAStarOptions:
    """The improved A*'s options, typed and checked field by field (:mod:`.options`);
    :data:`PAPER` and :data:`IMPROVED` are the two variants' presets, ``dataclasses.replace``
    or ``ImprovedAStar(variant, **overrides)`` change single fields. Defaults below are
    paper / improved (docs/planners.md lists them with their reasons).

    - ``step_km`` 3 / "auto": the step length (the paper's l_min); "auto" sizes it per problem
      from r_min and the radar spacing (planning/steps.py, ``step_rule``: a ``StepRule`` or a
      mapping of its fields).
    - ``horizon`` 4 / 4: N, the look-ahead depth in steps.
    - ``omega`` 0.5 / 0.5: eq. 20's weight of h against the sequence cost.
    - ``turns_deg`` (-60, -30, 0, 30, 60) / "auto": course changes per step (|turn| <= phi_max);
      "auto": 9 evenly over +- the largest turn whose lead fits on two step-long legs.
    - ``climbs_km`` (0,) / (-0.5, 0, 0.5): altitude changes per step on top of the glide; a
      climb saturates at the region's altitude band (pitch <= beta_max is enforced). Must
      contain 0.
    - ``climb_depth`` 4 / 2: look-ahead depths whose controls include the climbs (deeper steps
      hold the altitude: the branching stays that of the turns); 2 reaches 1 km up or down,
      from the goal's usual 2 km the band's top, where the lattice field assumes the vehicle.
    - ``glide_deg`` 10 / 0: each step also moves the altitude toward the goal's at this slope
      at most (0 disables; the closure leg's pitch is checked either way).
    - ``peak_weight`` 0 / None (= the CostWeights' kappa, ``peak``) and ``peak_margin`` 0 / 0.1:
      the choice (eq. 20) and the beam see J + peak_weight max(0, P_seq - (P_c - peak_margin)),
      P_seq the sequence's largest edge p_max; learning still backs up the plain J + h.
    - ``peak_rate`` 0 / None (= the CostWeights' ``peak_rate``, the one route trade-off: 20,
      0.05 of peak per km of path): the choice and the beam also add peak_rate P_seq, so the
      peak counts below P_c - peak_margin too, where eq. 18 sees P_Net only through its mean.
    - ``beam_width`` None / 48: partial sequences kept per look-ahead depth (None: exhaustive);
      if the beam finds nothing feasible the step is redone exhaustively.
    - ``fine_step`` None / 0.5: when a look-ahead finds nothing, or its best meets
      P_c - peak_margin, it is redone with steps of this fraction of the step offered too.
    - ``start_long_steps`` None / (2, 3): when no sequence at all leaves the start state
      (after the fine steps too), it is redone with steps of these multiples of the step
      offered too: a start turn at a large r_min near the region's edge can leave no room
      for a step-long leg, whose end then lies inside the turning circle, where a longer one
      ends outside it (None: off).
    - ``popup_margin`` 0 / None (= the problem's ``CostWeights.popup_margin``): the pop-up
      margin this planner prices with (planning/weights.py); the paper's eq. 18 has none.
    - ``keep_learned`` "gained": keep the learned h while the picture only gains threats;
      "picture": only while it is the same.
    - ``initial_h`` "admissible" / "lattice": the initial h; "lattice" is the straight-line
      bound + the threat excess of :class:`LatticeCostToGo`; "grid" is
      max(admissible, h_grid_weight * grid Dijkstra cost-to-go) on a ``h_grid_km`` grid.
    - ``h_grid_km`` 1, ``h_grid_weight`` 1: the lattice/grid spacing and weight.
    - ``h_course_samples`` 1: the "lattice" field prices each course bin at the highest P_Net
      over this many courses per bin spacing across the bin (an even count: both edges too;
      1: the bin's centre alone).
    - ``retry_course_samples`` None / 4: with "poor", a best route whose edges still meet
      P_Net above P_c after the trials (and the eq. 18 trial) gets one more trial, with a
      fresh learned h, on the field priced at each bin's worst course (this many courses per
      bin spacing, as ``h_course_samples``); its route competes as the others do. None:
      off.
    - ``retry_admissible`` False / True: with "poor", a best route whose flown track still
      meets P_Net above P_c - peak_margin after the other trials gets one more trial, with a
      fresh learned h, on the admissible bound alone (no lattice field); its route competes
      as the others do. The field is not a lower bound, and LRTA* never lowers an initial h,
      so a corridor the field overprices is otherwise never tried.
    - ``rescue_above`` None / 0.5 (above 0.01): a best route still flown above this P_Net
      after every trial (through the net) gets a rescue search: the reference lattice
      search with the legs priced above it less 0.01 left out, shortest first; its route
      is taken when it is flown at or below the level or scores lower. Not started when
      the call's budget leaves too little for it (a daemon cycle). ``rescue_states``
      20000 / 20000: the most states the rescue expands (None: only the call's termination
      bounds it).
    - ``h_levels`` 0 / 2: the "lattice" field tables P_Net at the goal's altitude and at
      this many altitudes across the region's band, each node taking the lowest.
    - ``update_children`` False / True: also learn the root's children's h from the look-ahead.
    - ``short_step_km`` None: an extra, shorter step length offered within
      ``short_step_within_km`` of the goal (None: off).
    - ``trials`` 1 / 3: complete trials to run at most; the complete route with the lowest
      eq. 18 cost + peak_rate x its flown peak is returned (the paper: eq. 18 alone). Later
      trials only run while the budget lasts.
    - ``retry`` "always" / "poor": with "poor" a further trial runs only when the best route
      is longer than ``retry_length_ratio`` (1.5) x the straight distance + 2 steps or meets
      P_Net > P_c - peak_margin on an edge; ``retry_budget`` inf / 2: later trials stop once
      the call's look-aheads exceed this multiple of the first complete trial's. With "poor",
      a best route still that long after the trials gets one more trial on the field priced
      at P_c (eq. 18's soft limit), with a budget of its own of the same size.
    - ``loop_cell_km`` None: also cut a trial's loops at a coarse position cell of this size,
      on any course (at most twice per cell and trial); None: learned-h keys only.
    - ``deep_horizon`` None: redo a step whose chosen sequence meets a threat with this
      deeper look-ahead.
    - ``start_turn`` "waypoint" / "flown": price the first edges from the start state with
      the shared model's waypoint turn, or as ``sample_route`` flies them.
    - ``goal_leg_max_km`` None (= 2 step_km; with an "auto" step max(2 step_km, 2 r_min)): the
      longest closure leg onto the goal.
    - ``cell_km`` 0.5, ``cell_z_km`` 0.5, ``course_bin_deg`` 30: the discretised state that keys
      the learned h and the loop detection.
    - ``max_trial_steps`` None: a trial's step cap before it restarts (None: 4 x the region's
      diagonal in steps + 20).
    - ``max_expansions`` 200000: give up (APPROXIMATE) after so many look-aheads in one call.
    - ``pd_cache_mib`` 128: memory bound of the lattice h's per-radar P_D cache
      (planning/pd_cache.py: a pop-up prices only its new radar at the lattice's nodes); 0
      turns the cache off (every picture's tables priced whole).
    """

    step_km: float | str = option("auto", or_auto(_POS))
    horizon: int = option(4, number(min=1, integer=True))
    omega: float = option(0.5, number(min=0.0, max=1.0))
    turns_deg: tuple[float, ...] | str = option(
        "auto", or_auto(numbers_tuple(number(above=-180.0, below=180.0))))
    climbs_km: tuple[float, ...] = option((-0.5, 0.0, 0.5), numbers_tuple(_NUM, must_contain=0.0))
    climb_depth: int = option(2, number(min=0, integer=True))
    glide_deg: float = option(0.0, number(min=0.0, below=90.0))
    peak_weight: float | None = option(None, or_none(_NONNEG))
    peak_margin: float = option(0.1, number(min=0.0, max=1.0))
    peak_rate: float | None = option(None, or_none(_NONNEG))
    beam_width: int | None = option(48, or_none(number(min=1, integer=True)))
    fine_step: float | None = option(0.5, or_none(number(above=0.0, below=1.0)))
    start_long_steps: tuple[float, ...] | None = option(
        (2.0, 3.0), or_none(numbers_tuple(number(above=1.0))))
    keep_learned: str = option("gained", choice("gained", "picture"))
    initial_h: str = option("lattice", choice("admissible", "grid", "lattice"))
    h_grid_km: float = option(1.0, _POS)
    h_grid_weight: float = option(1.0, _NONNEG)
    h_levels: int = option(2, number(min=0, integer=True))
    h_course_samples: int = option(1, number(min=1, max=16, integer=True))
    retry_course_samples: int | None = option(4, or_none(number(min=2, max=16, integer=True)))
    retry_admissible: bool = option(True, boolean)
    rescue_above: float | None = option(0.5, or_none(number(above=0.01, max=1.0)))
    rescue_states: int | None = option(20_000, or_none(number(min=1, integer=True)))
    update_children: bool = option(True, boolean)
    short_step_km: float | None = option(None, or_none(_POS))
    short_step_within_km: float = option(0.0, _NONNEG)
    trials: int = option(3, number(min=1, integer=True))
    retry: str = option("poor", choice("always", "poor"))
    retry_length_ratio: float = option(1.5, _POS)
    retry_budget: float = option(2.0, number(above=0.0, finite=False))
    loop_cell_km: float | None = option(None, or_none(_POS))
    deep_horizon: int | None = option(None, or_none(number(min=1, integer=True)))
    start_turn: str = option("flown", choice("flown", "waypoint"))
    # option() is a dataclasses.field; StepRule is frozen, so one default is shared safely
    step_rule: StepRule = option(StepRule(), nested(StepRule))  # noqa: RUF009
    goal_leg_max_km: float | None = option(None, or_none(_POS))
    cell_km: float = option(0.5, _POS)
    cell_z_km: float = option(0.5, _POS)
    course_bin_deg: float = option(30.0, number(above=0.0, max=360.0))
    max_trial_steps: int | None = option(None, or_none(number(min=1, integer=True)))
    max_expansions: int = option(200_000, number(min=1, integer=True))
    pd_cache_mib: float = option(128.0, _NONNEG)
    popup_margin: float | None = option(None, or_none(number(min=0.0, max=1.0)))

    def __post_init__(self):
        check_fields(self)


IMPROVED = ImprovedAStarOptions()
"""The product planner's options (registry name ``improved-astar``)."""

PAPER = ImprovedAStarOptions(
    step_km=3.0, turns_deg=(-60.0, -30.0, 0.0, 30.0, 60.0), climbs_km=(0.0,), climb_depth=4,
    glide_deg=10.0, peak_weight=0.0, peak_margin=0.0, peak_rate=0.0, beam_width=None,
    fine_step=None, start_long_steps=None, initial_h="admissible", h_levels=0,
    update_children=False, trials=1, retry="always", retry_budget=math.inf,
    start_turn="waypoint", popup_margin=0.0, retry_course_samples=None,
    retry_admissible=False, rescue_above=None)
"""The rule as the paper writes it (registry name ``improved-astar-paper``)."""

PRESETS = {"improved": IMPROVED, "paper": PAPER}

_BIN_BIAS = 1e-7  # rad: see _HTable.keys
_UNPRICED = (math.nan, math.nan)  # an edge not in the edge cache
_COARSE_CUTS = 2  # loops cut per coarse loop key and trial (loop_cell_km)
_RESCUE_SLACK = 0.01  # the rescue's legs stay this far below rescue_above (_rescue)
_RESCUE_MIN_UNITS = 1e6  # P_Net point-radar pairs a rescue needs left to start (_rescue)
_RESCUE_MIN_S = 0.25  # seconds on a monotonic deadline a rescue needs left to start
_GOAL = -2  # first-move code of a sequence that goes straight to the goal from the root


@dataclass
class _Node:
    pos: np.ndarray  # (3,) km
    course: float  # rad, the paper's phi
    leg_km: float  # horizontal length of the leg that led here (inf at the start)
    flown_course: float | None = None  # course the vehicle arrives on (None: ``course``)


class _Best(NamedTuple):
    """The best complete route of a call so far, and what was priced of it."""

    score: float  # what routes compete by (ImprovedAStar._score)
    waypoints: np.ndarray
    cost: float  # eq. 18, route_cost: the result's cost
    flown_peak: float | None  # route_peak_p_net (None: not priced)
    edge_peak: float | None = None  # ImprovedAStar._edge_peak, priced when first asked


@dataclass
class _Trial:
    """One LRTA* trial: the route flown so far (the search's executed trajectory)."""

    start: _Node
    nodes: list = field(default_factory=list)
    keys: list = field(default_factory=list)  # learned-h key of each node
    lkeys: list = field(default_factory=list)  # coarse loop key of each node (or None)
    visited: dict = field(default_factory=dict)  # learned-h key -> index in nodes
    cvisited: dict = field(default_factory=dict)  # coarse loop key -> index in nodes
    cuts: dict = field(default_factory=dict)  # coarse loop key -> loops cut there
    steps: int = 0
    done: bool = False

    def __post_init__(self):
        if not self.nodes:
            self.nodes.append(self.start)

    def restart(self, key: int, lkey) -> None:
        """Back to the start state alone, under learned-h key ``key`` and loop key ``lkey``
        (a new trial, or one on another learned-h table)."""
        del self.nodes[1:]
        self.keys[:] = [key]
        self.lkeys[:] = [lkey]
        self.visited.clear()
        self.visited[key] = 0
        self.cvisited.clear()
        self.cvisited[lkey] = 0
        self.steps = 0

    def waypoints(self) -> np.ndarray:
        return np.array([n.pos for n in self.nodes])

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` nodes."""
        for k in self.keys[n:]:
            self.visited.pop(k, None)
        for k in self.lkeys[n:]:
            if self.cvisited.get(k, -1) >= n:
                del self.cvisited[k]
        del self.nodes[n:]
        del self.keys[n:]
        del self.lkeys[n:]


class _HTable:
    """The learned h, dense over (x cell, y cell, z cell, course bin); -inf where nothing is
    learned yet (the initial h is used there), +inf for a dead end.

    Course bins are ``bin_deg`` wide and centred on ``ref_course`` + k bin_deg, where
    ``ref_course`` is the start course of the first plan: the look-ahead's courses are the
    start course plus multiples of the turn step, so they fall in the middle of their bins.
    """

    def __init__(self, region, cell_km: float, cell_z_km: float, bin_deg: float,
                 ref_course: float, max_cells: int = 256):
        lo, hi = region.lo, region.hi
        ext = max(hi[0] - lo[0], hi[1] - lo[1])
        self.cell = max(cell_km, ext / max_cells)
        self.cell_z = cell_z_km
        self.lo = lo.copy()
        self.n = np.array([int(np.floor((hi[0] - lo[0]) / self.cell)) + 1,
                           int(np.floor((hi[1] - lo[1]) / self.cell)) + 1,
                           int(np.floor((hi[2] - lo[2]) / self.cell_z)) + 1])
        self.bin = math.radians(bin_deg)
        self.nb = max(round(2 * math.pi / self.bin), 1)
        self.ref = ref_course
        self.values = np.full(int(np.prod(self.n)) * self.nb, -np.inf)
        # the same numbers as plain floats and ints, for :meth:`key`
        self._lo = tuple(float(v) for v in lo)
        self._n = tuple(int(v) for v in self.n)

    def key(self, pos, course: float) -> int:
        """:meth:`keys` of one state, in plain floats: the same key (the same IEEE operations
        and truncation), without numpy's per-call cost, which the search paid once per step."""
        lx, ly, lz = self._lo
        nx, ny, nz = self._n
        ix = min(max(int((float(pos[0]) - lx) / self.cell), 0), nx - 1)
        iy = min(max(int((float(pos[1]) - ly) / self.cell), 0), ny - 1)
        iz = min(max(int((float(pos[2]) - lz) / self.cell_z), 0), nz - 1)
        rel = (float(course) - self.ref + 0.5 * self.bin + _BIN_BIAS) % (2 * math.pi)
        ib = min(int(rel / self.bin), self.nb - 1)
        return ((ix * ny + iy) * nz + iz) * self.nb + ib

    def keys(self, pos, course) -> np.ndarray:
        p = np.asarray(pos, dtype=float).reshape(-1, 3)
        # np.minimum(np.maximum()): np.clip's own wrapper costs more than the work here
        ix = np.minimum(np.maximum(((p[:, 0] - self.lo[0]) / self.cell).astype(int), 0),
                        self.n[0] - 1)
        iy = np.minimum(np.maximum(((p[:, 1] - self.lo[1]) / self.cell).astype(int), 0),
                        self.n[1] - 1)
        iz = np.minimum(np.maximum(((p[:, 2] - self.lo[2]) / self.cell_z).astype(int), 0),
                        self.n[2] - 1)
        # + _BIN_BIAS: a course on a bin edge (half-bin turns) always falls in the upper bin
        rel = np.mod(np.asarray(course, dtype=float).reshape(-1) - self.ref + 0.5 * self.bin
                     + _BIN_BIAS, 2 * math.pi)
        ib = np.minimum((rel / self.bin).astype(int), self.nb - 1)
        return ((ix * self.n[1] + iy) * self.n[2] + iz) * self.nb + ib

    def raise_to(self, keys, values) -> None:
        """h(key) <- max(h(key), value): the learning rule never lowers h."""
        np.maximum.at(self.values, np.asarray(keys, dtype=np.int64),
                      np.asarray(values, dtype=float))


@dataclass
class _Priced:
    cost: np.ndarray
    p_max: np.ndarray


class ImprovedAStar:
    """LRTA* + MPC multi-step search (the paper's improved A*). See the module docstring.

    ``variant="paper"`` is the rule as written: fixed step ``step_km``, exhaustive N-step
    look-ahead over the turn set, f = omega h + (1 - omega) k, initial h the CostModel's
    admissible heuristic, only the current state's h learned. ``variant="improved"`` (the
    product planner) has finer turns, climbs, a peak-aware choice, a lattice initial h, a
    beam and learning of the root's children (:class:`ImprovedAStarOptions` lists each).
    ``options`` replaces the variant's preset (:data:`PAPER`, :data:`IMPROVED`); keyword
    ``overrides`` change single fields, each checked (:class:`~.options.OptionError` names a
    bad or unknown one).
    """

    # an unfinished trial continues only from the start it began at (replan with that start)
    resumes_from_start = True

    def __init__(self, variant: str = "improved", *, options: ImprovedAStarOptions | None = None,
                 name: str | None = None, **overrides):
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r}: expected one of {VARIANTS}")
        if options is not None and not isinstance(options, ImprovedAStarOptions):
            raise TypeError(f"options must be ImprovedAStarOptions, not {type(options).__name__}")
        opt = options_from(PRESETS[variant] if options is None else options, overrides)
        self.options = opt
        self.variant = variant
        self.name = name or ("improved-astar" if variant == "improved" else "improved-astar-paper")
        # "auto": step, turns and closure sized per problem (planning/steps.py, in _adopt)
        self._auto_step = opt.step_km == "auto"
        self._auto_turns = opt.turns_deg == "auto"
        self.step_rule = opt.step_rule
        self.step_km = 3.0 if self._auto_step else opt.step_km  # until _adopt
        self.horizon = opt.horizon
        self.omega = opt.omega
        self.turns = (np.deg2rad([-60.0, -45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0])
                      if self._auto_turns else np.deg2rad(np.asarray(opt.turns_deg, float)))
        self.climbs = np.asarray(opt.climbs_km, dtype=float)
        self.climb_depth = opt.climb_depth
        self.peak_weight = opt.peak_weight
        self.peak_margin = opt.peak_margin
        self.peak_rate = opt.peak_rate
        self.start_turn = opt.start_turn
        self.deep_horizon = opt.deep_horizon
        self.fine_step = opt.fine_step
        self.start_long_steps = opt.start_long_steps
        self.keep_learned = opt.keep_learned
        self.glide = math.radians(opt.glide_deg)
        self.beam_width = opt.beam_width
        self.initial_h = opt.initial_h
        self.h_grid_km = opt.h_grid_km
        self.h_levels = opt.h_levels
        self.h_course_samples = opt.h_course_samples
        self.retry_course_samples = opt.retry_course_samples
        self.retry_admissible = opt.retry_admissible
        self.rescue_above = opt.rescue_above
        self.rescue_states = opt.rescue_states
        self.h_grid_weight = opt.h_grid_weight
        self.update_children = opt.update_children
        self.short_step_km = opt.short_step_km
        self.short_step_within_km = opt.short_step_within_km
        self.trials = opt.trials
        self.retry = opt.retry
        self.retry_length_ratio = opt.retry_length_ratio
        self.retry_budget = opt.retry_budget
        self.loop_cell_km = opt.loop_cell_km
        self._goal_leg_opt = opt.goal_leg_max_km
        self.goal_leg_max_km = (2.0 * self.step_km if opt.goal_leg_max_km is None
                                else opt.goal_leg_max_km)
        self.sizing = None  # the last problem's StepSizing (auto step or turns), else None
        self.cell_km, self.cell_z_km = opt.cell_km, opt.cell_z_km
        self.course_bin_deg = opt.course_bin_deg
        self.max_trial_steps = opt.max_trial_steps
        self.max_expansions = opt.max_expansions
        self._grid_cache: dict = {}
        self._field_s = 0.0  # the longest build of a main lattice field so far, s
        # the lattice h's P_D per radar (a pop-up adds one column); None: off
        self._pd_cache = PdCache(opt.pd_cache_mib) if opt.pd_cache_mib > 0 else None
        self._lattice_graphs: dict = {}  # the lattice h's snapped moves, per geometry
        # per problem (_adopt): the cost model, edge cache, resolved peak terms, initial h
        self._problem: PlanningProblem | None = None
        self._model: CostModel | None = None
        self._edge_cache: dict = {}
        self._peak_w = 0.0  # peak_weight, or the problem's kappa
        self._peak_r = 0.0  # peak_rate, or the problem's peak_rate
        self._h_grid = None
        self._h_init_s = 0.0
        # per trial (replan): the best complete route (cost, waypoints) and the search's counts
        self._best: _Best | None = None
        self._stats: dict = {}
        self.reset()

    # ------------------------------------------------------------------ session state
    def reset(self) -> None:
        """Forget the learned h and any unfinished trial."""
        self.table: _HTable | None = None
        self._ctx = None  # (goal, radius, region, limits, weights)
        self._net = None
        self._active = None
        self._picture = None
        self._trial: _Trial | None = None
        self._trial_id = None
        self._route: np.ndarray | None = None  # the last complete route (for the same trial)
        self._main = None  # (field, table) set aside while an extra trial runs on its field

    def plan(self, problem: PlanningProblem, termination: Termination | None = None
             ) -> PlanResult:
        """A fresh plan: forgets what was learned, then searches."""
        self.reset()
        return self.replan(problem, termination)

    def replan(self, problem: PlanningProblem, termination: Termination | None = None
               ) -> PlanResult:
        """Search from the problem's start, reusing the learned h when the goal, region, limits
        and weights are unchanged and the threat picture only gained threats (a removal or
        anything else forgets). Same picture and start as an unfinished (APPROXIMATE) trial:
        that trial continues."""
        termination = Never() if termination is None else termination
        t0 = wall_s()
        margin = self.options.popup_margin
        if margin is not None and margin != problem.weights.popup_margin:
            problem = replace(problem, weights=replace(problem.weights, popup_margin=margin))
        bad = problem.validate()
        if bad is not None:
            return invalid_result(problem, self.name, bad)
        self._adopt(problem)
        trial_id = (problem.picture_id, problem.active.tobytes(),
                    tuple(np.round(problem.start_km, 9)), round(problem.start_course_rad, 12))
        if self._trial is None or self._trial_id != trial_id:
            start = _Node(problem.start_km.copy(), float(problem.start_course_rad), math.inf)
            self._trial = _Trial(start)
            self._trial.restart(self.table.key(start.pos, start.course), self._loop_key(start))
            self._trial_id = trial_id
            self._route = None
            self._best = None
            self._stats = dict(trials=1, loops_cut=0, backtracks=0, restarts=0)
        stats = self._stats
        if self._trial.done and self._route is not None:
            return self._result(problem, PlannerStatus.EXACT, self._route, t0, stats, 0, 0,
                                "cached: the same problem was solved")
        return self._search(problem, termination, t0, stats)

    def _adopt(self, problem: PlanningProblem) -> None:
        """Keep or forget the learned h for ``problem`` (see :meth:`replan`)."""
        self._end_eq18_trial()
        ctx = (tuple(problem.goal_km), problem.goal_radius_km, problem.region, problem.limits,
               problem.weights)
        keep = self.table is not None and ctx == self._ctx
        if keep and problem.net is not self._net:
            old, new = self._net, problem.net
            keep = (len(new.sites) >= len(old.sites)
                    and tuple(new.sites[:len(old.sites)]) == tuple(old.sites)
                    and new.rcs is old.rcs and new.scans == old.scans
                    and new.fusion == old.fusion)
        if keep:
            old_act = self._active
            new_act = problem.active[:len(old_act)]
            keep = bool(np.all(new_act | ~old_act))  # nothing that was on went off
            if keep and self.keep_learned == "picture":  # only while the picture is the same
                keep = (problem.net is self._net and len(problem.active) == len(old_act)
                        and bool(np.all(problem.active == old_act)))
        if not keep:
            self.reset()
            self.table = self._new_table(problem, float(problem.start_course_rad))
            self._ctx = ctx
        self._net, self._active = problem.net, problem.active.copy()
        self._picture = problem.picture_id
        self._model = CostModel(problem)
        self._edge_cache: dict = {}  # per picture: the look-ahead trees of successive steps
        self._peak_w = (problem.weights.peak if self.peak_weight is None
                        else float(self.peak_weight))
        self._peak_r = (problem.weights.peak_rate if self.peak_rate is None
                        else float(self.peak_rate))
        self._problem = problem
        self._size_steps(problem)
        t = wall_s()
        self._h_grid = self._grid(problem) if self.initial_h != "admissible" else None
        self._h_init_s = wall_s() - t  # 0 when the cached field was reused

    def _new_table(self, problem, ref_course: float) -> _HTable:
        """An empty learned-h table over the problem's region, bins centred on ``ref_course``."""
        return _HTable(problem.region, self.cell_km, self.cell_z_km, self.course_bin_deg,
                       ref_course)

    def _size_steps(self, problem) -> None:
        """Step, turns and goal closure for ``problem`` where they are "auto": from its r_min
        and radar spacing (planning/steps.py); fixed options stay as given."""
        if not (self._auto_step or self._auto_turns):
            return
        sz = auto_step(problem, self.step_rule)
        if self._auto_step:
            self.step_km = sz.step_km
            if self._goal_leg_opt is None:
                self.goal_leg_max_km = sz.goal_leg_max_km
        if self._auto_turns:
            self.turns = turn_set(sz.r_min_km,
                                  math.radians(problem.limits.max_heading_change_deg),
                                  self.step_km, self.step_rule.turn_levels)
        self.sizing = sz

    def _grid(self, problem, margin: float | None = None, samples: int | None = None):
        """The initial-h field of this picture and goal (cached: computed once per picture).

        The field prices the soft limit from the threshold the choice uses, P_c -
        ``peak_margin``, not P_c: with P_c the field led the search into corridors at
        0.3-0.4 where every look-ahead sequence then met the choice's kappa term (a horizon
        effect; docs/planners.md, "Fly-throughs on dense nets")."""
        samples = self.h_course_samples if samples is None else samples
        key, problem = self._grid_key(problem, margin, samples)
        hit = self._grid_cache.get(key)
        if hit is not None:
            return hit[0]
        if len(self._grid_cache) >= 4:
            self._grid_cache.pop(next(iter(self._grid_cache)))
        if self.initial_h == "grid":
            field = GridCostToGo(problem, self.h_grid_km)
        else:
            nb = max(round(360.0 / self.course_bin_deg), 1)
            step, turns = self.step_km, self.turns
            if self._auto_step:  # moves the airframe can fly: whole bins that fit on them
                step, turns = lattice_moves(problem.limits.min_turn_radius_km,
                                            math.radians(problem.limits.max_heading_change_deg),
                                            step, 2 * math.pi / nb)
            field = LatticeCostToGo(problem, step, turns, self.table.ref, nb,
                                    self.h_grid_km, levels=self.h_levels,
                                    pd_cache=self._pd_cache, graph_cache=self._lattice_graphs,
                                    course_samples=samples)
        self._grid_cache[key] = (field, problem.net)  # the net kept alive: its id stays unique
        if self.initial_h == "lattice" and samples == self.h_course_samples:
            self._field_s = max(self._field_s, field.build_s)
        return field

    def _grid_key(self, problem, margin: float | None, samples: int):
        """The field cache's key for ``problem`` with course ``samples`` per bin, and the
        problem the field is built on (its soft limit at P_c - ``margin``, None: the
        options' ``peak_margin``)."""
        w = problem.weights
        margin = self.peak_margin if margin is None else margin
        if margin > 0.0:
            problem = replace(problem, weights=replace(w, p_limit=max(w.p_limit - margin, 0.0)))
        key = (self.initial_h, id(problem.net), problem.active.tobytes(), tuple(problem.goal_km),
               problem.region, problem.limits, problem.weights, self.h_grid_km, self.table.ref,
               self.step_km, self.turns.tobytes(), samples)
        return key, problem

    # ------------------------------------------------------------------ heuristic
    def _keys(self, pos, course) -> np.ndarray:
        return self.table.keys(pos, course)

    def _h(self, pos, course) -> np.ndarray:
        """h = max(initial h, learned h) at states (P, 3), (P,); the lattice h compiled in one
        pass (``_cost_kernel.state_h``) when the cost model is."""
        if self.initial_h == "lattice" and self._model.compiled:
            return self._h_compiled(pos, course)
        h0 = self._model.heuristic(pos)
        if self.initial_h == "grid":
            h0 = np.maximum(h0, self.h_grid_weight * self._h_grid(pos))
        elif self.initial_h == "lattice":  # straight-line bound + the lattice's threat excess
            h0 = h0 + self.h_grid_weight * self._h_grid(pos, course)
        return np.maximum(h0, self.table.values[self._keys(pos, course)])

    def _h_compiled(self, pos, course) -> np.ndarray:
        prob, w, f, t = self._problem, self._problem.weights, self._h_grid, self.table
        pos = np.ascontiguousarray(pos, dtype=float).reshape(-1, 3)
        course = np.ascontiguousarray(np.broadcast_to(
            np.asarray(course, dtype=float).reshape(-1), (len(pos),)))
        out = np.empty(len(pos))
        _cost_kernel.state_h(pos, course, self._model._goal, float(prob.goal_radius_km),
                             float(w.length), float(w.goal_distance), float(w.l_ref_km),
                             float(w.l_ref_km), float(self.h_grid_weight), f.values,
                             float(f.lo[0]), float(f.lo[1]), float(f.dx), float(f.dy),
                             float(f.ref), float(f.bin), t.values, t.lo, float(t.cell),
                             float(t.cell_z), int(t.n[0]), int(t.n[1]), int(t.n[2]),
                             float(t.bin), float(t.ref), _BIN_BIAS, out)
        return out

    def learned_h(self, pos, course) -> np.ndarray:
        """The learned part of h at states (for tests and reports): -inf where unlearned."""
        return self.table.values[self._keys(pos, course)]

    # ------------------------------------------------------------------ the search
    def _trial_cap(self, problem) -> int:
        if self.max_trial_steps is not None:
            return int(self.max_trial_steps)
        diag = float(np.linalg.norm(problem.region.hi[:2] - problem.region.lo[:2]))
        return int(4 * math.ceil(diag / self.step_km) + 20)

    def _search(self, problem, termination, t0, stats) -> PlanResult:
        trial = self._trial
        cap = self._trial_cap(problem)
        expansions = edges = 0
        retried_dead_ends = False
        while True:
            if termination:
                if self._best is not None:  # a complete route exists: later trials are extras
                    trial.done = True
                    self._route = self._best.waypoints
                    return self._result(problem, PlannerStatus.EXACT, self._route, t0, stats,
                                        expansions, edges, "budget ended before all trials")
                return self._result(problem, PlannerStatus.APPROXIMATE, trial.waypoints(), t0,
                                    stats, expansions, edges,
                                    f"stopped early ({termination.reason}): the route so far")
            if (self._best is not None and "first_complete_at" in stats
                    and expansions - stats.get("extra_from", 0)
                    > self.retry_budget * stats["first_complete_at"]):
                # later trials are extras: bounded by the first complete trial's effort
                self._end_eq18_trial()
                if self._extra_next(problem, trial, stats, expansions, termination):
                    continue
                trial.done = True
                break
            if expansions >= self.max_expansions:
                return self._result(problem, PlannerStatus.APPROXIMATE, trial.waypoints(), t0,
                                    stats, expansions, edges,
                                    f"gave up after {expansions} look-aheads")
            node = trial.nodes[-1]
            if np.linalg.norm(node.pos - problem.goal_km) < 1e-9:
                trial.done = True
                break
            la = self._lookahead(node)
            expansions += 1
            edges += la.edges
            termination.count()
            key = trial.keys[-1]
            if la.first is None:  # a dead end: h = inf, back up one step
                self.table.raise_to([key], [math.inf])
                if len(trial.nodes) == 1:
                    if not retried_dead_ends and np.isinf(self.table.values).any():
                        # dead-end marks are per (cell, course bin): forget them and retry once
                        self.table.values[np.isposinf(self.table.values)] = -np.inf
                        retried_dead_ends = True
                        continue
                    return self._result(problem, PlannerStatus.INFEASIBLE, trial.waypoints(),
                                        t0, stats, expansions, edges,
                                        "no feasible control sequence from the start")
                trial.truncate(len(trial.nodes) - 1)
                stats["backtracks"] += 1
                continue
            self.table.raise_to([key], [la.min_total])
            if self.update_children and la.child_ok.any():
                ok = la.child_ok
                self.table.raise_to(self._keys(la.child_pos[ok], la.child_course[ok]),
                               la.child_backed[ok])
            if la.first == _GOAL:
                goal_leg = float(np.hypot(*(problem.goal_km[:2] - node.pos[:2])))
                trial.nodes.append(_Node(problem.goal_km.copy(), node.course, goal_leg))
                trial.keys.append(-1)
                trial.lkeys.append(None)
                wp = trial.waypoints()
                best = self._score(problem, wp)
                if self._best is None or best.score < self._best.score:
                    self._best = best
                stats["completed_trials"] = stats.get("completed_trials", 0) + 1
                stats.setdefault("first_complete_at", max(expansions, 1))
                extra = self._main is not None
                self._end_eq18_trial()
                if extra or stats["completed_trials"] >= self.trials:
                    if not termination and self._extra_next(problem, trial, stats,
                                                            expansions, termination):
                        continue
                    trial.done = True
                    break
                if termination or (self.retry == "poor" and not self._poor(problem)):
                    if not termination and self._extra_next(problem, trial, stats,
                                                            expansions, termination):
                        continue
                    trial.done = True
                    break
                trial.truncate(1)  # another trial from the start with what was learned
                trial.steps = 0
                stats["trials"] += 1
                continue
            i = la.first
            child = _Node(la.child_pos[i].copy(), float(la.child_course[i]),
                          float(la.child_leg[i]), float(la.child_flown[i]))
            ckey = self.table.key(child.pos, child.course)
            lkey = self._loop_key(child)
            trial.steps += 1
            coarse = (lkey is not None and lkey in trial.cvisited
                      and trial.cuts.get(lkey, 0) < _COARSE_CUTS)
            if coarse or ckey in trial.visited:  # a loop on the executed route: cut it out
                if coarse:
                    trial.cuts[lkey] = trial.cuts.get(lkey, 0) + 1
                    trial.truncate(trial.cvisited[lkey] + 1)
                else:
                    trial.truncate(trial.visited[ckey] + 1)
                stats["loops_cut"] += 1
            else:
                trial.visited[ckey] = len(trial.nodes)
                if lkey is not None:
                    trial.cvisited.setdefault(lkey, len(trial.nodes))
                trial.nodes.append(child)
                trial.keys.append(ckey)
                trial.lkeys.append(lkey)
            if trial.steps > cap:  # repeated trials: start over with what was learned
                trial.truncate(1)
                trial.steps = 0
                stats["restarts"] += 1
                stats["trials"] += 1
        self._end_eq18_trial()
        self._rescue(problem, termination, stats)
        self._route = self._best.waypoints if self._best is not None else trial.waypoints()
        return self._result(problem, PlannerStatus.EXACT, self._route, t0, stats, expansions,
                            edges, "")

    def _rescue(self, problem, termination, stats) -> None:
        """After every trial: a best route whose flown track (``route_peak_p_net``) still
        peaks above ``rescue_above`` -- flown through the net -- gets a rescue search, the
        reference lattice search (planning/reference.py) with every leg whose priced peak
        is above ``rescue_above`` - ``_RESCUE_SLACK`` left out, shortest route first, at most
        ``rescue_states`` states. LRTA*'s trials follow their fields and can miss a corridor
        altogether; the rescue is complete on its lattice, so it answers whether a flyable
        route below the level exists there, and finds one. Its route is taken when it is
        flown at or below the level, or when it scores lower (:meth:`_score`). It runs
        under the call's termination (cut short, it is dropped: the trials' route stands),
        and is not started when that leaves less than ``_RESCUE_MIN_UNITS`` of work or
        ``_RESCUE_MIN_S`` on a monotonic deadline (a daemon cycle: it could not get far, and
        would take the refinement's share). ``stats["rescue"]`` says what it did
        (docs/planners.md, "A rescue search below the fly-through level")."""
        if self.rescue_above is None or self._best is None or termination:
            return
        peak = self._best_flown_peak(problem)
        if peak <= self.rescue_above:
            return
        info = dict(status="SKIPPED", elapsed_s=0.0, units=0, expansions=0,
                    level=self.rescue_above, before=peak, flown_peak=None, violations=0,
                    taken=False)
        stats["rescue"] = info
        if (left(termination)[1] < _RESCUE_MIN_UNITS
                or wall_seconds_left(termination) < _RESCUE_MIN_S):
            return
        t, units = wall_s(), work.done()
        search = ReferencePlanner(peak_quantum=1.0,
                                  peak_limit=self.rescue_above - _RESCUE_SLACK)
        if self.rescue_states is not None:
            termination = termination | ExpansionCap(self.rescue_states)
        r = search.plan(problem, termination)
        wp = r.waypoints_km
        exact = r.status is PlannerStatus.EXACT
        if exact and np.linalg.norm(wp[-1] - problem.goal_km) > 1e-9:
            # the reference may stop on a lattice node inside the goal's radius; the
            # improved A*'s routes end exactly at the goal
            wp = np.vstack([wp, problem.goal_km])
            viol = check_route(wp, problem.limits, problem.region,
                               start_course_rad=problem.start_course_rad)
            info["violations"] = len(viol)
        else:
            info["violations"] = int(r.stats.get("violations", 0))
        info.update(status=r.status.name, elapsed_s=wall_s() - t, units=work.done() - units,
                    expansions=r.stats.get("expansions", 0))
        stats["rescue_expansions"] = info["expansions"]
        if not exact or info["violations"]:
            return
        found = self._score(problem, wp)
        flown = (found.flown_peak if found.flown_peak is not None  # None at a peak_rate of 0
                 else route_peak_p_net(problem, wp))
        info["flown_peak"] = flown
        if flown <= self.rescue_above or found.score < self._best.score:
            self._best = found
            info["taken"] = True

    def _eq18_next(self, problem, trial, stats, expansions) -> bool:
        """After the trials (their count or budget reached), one more on the eq. 18 field
        when the best route still wanders (:meth:`_start_eq18_trial`), with a budget of its
        own (``retry_budget`` x the first complete trial's look-aheads). True if it starts."""
        if (self.retry != "poor" or "eq18_trial" in stats or self._best is None
                or not self._wanders(problem, self._best.waypoints)):
            return False
        if not self._start_eq18_trial(problem):
            return False
        trial.truncate(1)
        trial.steps = 0
        stats["trials"] += 1
        stats["eq18_trial"] = stats["trials"]
        stats["extra_from"] = expansions
        return True

    def _extra_next(self, problem, trial, stats, expansions, termination) -> bool:
        """The extra trials after the ordinary ones, each once: on the eq. 18 field for a
        wandering route, then on the worst-course field for a route through P_c, then on the
        admissible bound for a route still near P_c as flown. True if one starts."""
        return (self._eq18_next(problem, trial, stats, expansions)
                or self._worst_course_next(problem, trial, stats, expansions, termination)
                or self._admissible_next(problem, trial, stats, expansions))

    def _admissible_next(self, problem, trial, stats, expansions) -> bool:
        """One more trial when the best route's flown track (``route_peak_p_net``, what the
        vehicle meets: the priced edges see fewer points of a turn) still meets P_Net above
        P_c - ``peak_margin``: on the admissible bound alone (the field's values zero), with
        a fresh learned h and a budget of its own (``retry_budget`` x the first complete
        trial's look-aheads), its route competing as the others do (:meth:`_score`). The
        lattice field is not a lower bound and LRTA* never lowers an initial h: a corridor
        the field overprices is never tried by the trials on it (docs/planners.md, "A trial
        on the admissible bound"). The table and field are set back after it."""
        if (self.retry != "poor" or not self.retry_admissible or "admissible_trial" in stats
                or self._best is None or self.initial_h != "lattice" or self._main is not None):
            return False
        if self._best_flown_peak(problem) <= problem.weights.p_limit - self.peak_margin:
            return False
        flat = copy.copy(self._h_grid)  # the same lattice, its threat excess zero
        flat.values = np.zeros_like(flat.values)
        self._start_extra_trial(problem, trial, stats, expansions, flat, "admissible_trial")
        return True

    def _worst_course_next(self, problem, trial, stats, expansions, termination) -> bool:
        """One more trial when the best route still meets P_Net above P_c on an edge: on the
        field priced at each course bin's worst course (``retry_course_samples``), with a
        fresh learned h, a budget of its own (``retry_budget`` x the first complete trial's
        look-aheads), its route competing as the others do. Not started when its field is not
        cached and what ``termination`` leaves is less than that field is likely to cost (its build
        cannot be interrupted): n / ``h_course_samples`` times the main field's point-radar
        pairs in work units, and times the costliest main field built so far in wall
        seconds (against deadlines on the monotonic clock only, so that a sim clock's runs
        stay the same on any machine). The centre-priced field errs both ways
        near a radar, where P_Net moves by ~0.05 per degree of aspect: a bin whose centre is
        nose-on is a corridor no move holds (the trials wander around it), and a bin priced
        at its worst course closes corridors the moves can hold (docs/planners.md, "The
        field's course samples"). The table and field are set back after it."""
        n = self.retry_course_samples
        if (self.retry != "poor" or n is None or n <= self.h_course_samples
                or "worst_course_trial" in stats or self._best is None
                or self.initial_h != "lattice" or self._main is not None
                or self._best_edge_peak(problem) <= problem.weights.p_limit):
            return False
        if self._grid_key(problem, None, n)[0] not in self._grid_cache:
            seconds, units = wall_seconds_left(termination), left(termination)[1]
            scale = n / self.h_course_samples
            if seconds < scale * self._field_s or units < scale * self._h_grid.pairs:
                stats["worst_course_skipped"] = "budget"
                return False
        t = wall_s()
        worst = self._grid(problem, samples=n)
        self._h_init_s += wall_s() - t
        self._start_extra_trial(problem, trial, stats, expansions, worst, "worst_course_trial")
        return True

    def _start_extra_trial(self, problem, trial, stats, expansions, h_field, name) -> None:
        """The next trial runs on ``h_field`` with a fresh learned h, from the start; the main
        field and table are kept aside (:meth:`_end_eq18_trial` sets them back) and the trial
        is counted in ``stats`` under ``name``."""
        self._main = (self._h_grid, self.table)
        self._h_grid = h_field
        self.table = self._new_table(problem, self.table.ref)
        trial.restart(self.table.key(trial.start.pos, trial.start.course), trial.lkeys[0])
        stats["trials"] += 1
        stats[name] = stats["trials"]
        stats["extra_from"] = expansions

    def _start_eq18_trial(self, problem) -> bool:
        """The next trial runs on the lattice field priced as eq. 18 prices (its soft limit at
        P_c, not the choice's P_c - ``peak_margin``), with the learned h so far (it holds the
        wandering trials' states). The choice's field prices every step in that margin band
        at kappa, where the look-ahead's J has no such term and the choice meets it once per
        sequence: a corridor in the band all the way to the goal then costs several times its
        eq. 18 cost, LRTA* never lowers an initial h, and the trials walk around it, 2-4x the
        straight distance, often through a higher peak (docs/planners.md, "Long routes from a
        takeover"). Its route competes with the others (:meth:`_score`); the field is set
        back after it. False when there is no such field (no lattice, no margin)."""
        if self.initial_h != "lattice" or self.peak_margin <= 0.0 or self._main is not None:
            return False
        self._main = (self._h_grid, self.table)
        self._h_grid = self._grid(problem, margin=0.0)
        return True

    def _end_eq18_trial(self) -> None:
        """Set the choice's field (and table) back after an extra trial (eq. 18, worst course,
        admissible)."""
        if self._main is not None:
            self._h_grid, self.table = self._main
            self._main = None

    def _score(self, problem, wp) -> _Best:
        """A complete route with what it competes by, its eq. 18 ``route_cost`` and the
        flown peak the score used: J = eq. 18 cost + peak_rate x the flown track's peak P_Net
        (``route_peak_p_net``), the route trade-off the choice, the refinement and the
        daemon's decision use too; with a peak_rate of 0 (the paper variant) eq. 18 alone,
        and no peak."""
        cost = route_cost(problem, wp)
        if self._peak_r <= 0.0:
            return _Best(cost, wp, cost, None)
        peak = route_peak_p_net(problem, wp)
        return _Best(cost + self._peak_r * peak, wp, cost, peak)

    def _wanders(self, problem, wp) -> bool:
        """Is a complete route much longer than the straight line (``retry_length_ratio``
        x it + 2 steps)? The "poor" rule's length test."""
        d = np.diff(wp, axis=0)
        length = float(np.hypot(d[:, 0], d[:, 1]).sum())
        straight = float(np.hypot(*(problem.goal_km[:2] - problem.start_km[:2])))
        return length > self.retry_length_ratio * straight + 2 * self.step_km

    def _loop_key(self, node: _Node):
        """A coarse loop key (``loop_cell_km``): the trial's route coming back near where it
        was, on any course, is a loop too -- not only a return to the same learned-h key (cell
        and course bin). At most ``_COARSE_CUTS`` cuts per coarse key and trial, so the
        coarse rule cannot cycle (LRTA*'s own rule, on the learned-h keys, then applies).
        None when off."""
        if self.loop_cell_km is None:
            return None
        c = self.loop_cell_km
        return (math.floor(node.pos[0] / c), math.floor(node.pos[1] / c),
                math.floor(node.pos[2] / self.cell_z_km))

    def _poor(self, problem) -> bool:
        """Is the best complete route worth another trial (``retry="poor"``)? When it is much
        longer than the straight line (LRTA* wandering through a heuristic depression before
        its h filled it) or meets P_Net above P_c - peak_margin on some edge."""
        if self._wanders(problem, self._best.waypoints):
            return True
        return self._best_edge_peak(problem) > problem.weights.p_limit - self.peak_margin

    def _best_flown_peak(self, problem) -> float:
        """The best complete route's flown peak (``route_peak_p_net``), priced once: the
        score has it unless its peak_rate is 0 (the admissible trial and the rescue ask)."""
        if self._best.flown_peak is None:
            self._best = self._best._replace(
                flown_peak=route_peak_p_net(problem, self._best.waypoints))
        return self._best.flown_peak

    def _best_edge_peak(self, problem) -> float:
        """:meth:`_edge_peak` of the best complete route, priced once (the retry rule and
        the worst-course trial both ask)."""
        if self._best.edge_peak is None:
            self._best = self._best._replace(
                edge_peak=self._edge_peak(problem, self._best.waypoints))
        return self._best.edge_peak

    def _edge_peak(self, problem, wp) -> float:
        """The highest edge p_max of a complete route, priced as flown (route_cost): the
        start turn, then each turn from the course the vehicle arrives on."""
        d = np.diff(wp, axis=0)
        first = self._model.start_edges(wp[0], problem.start_course_rad, wp[1:2])
        p_max = float(first.p_max[0])
        if len(wp) > 2:
            crs = np.arctan2(d[1:-1, 1], d[1:-1, 0])
            c_in = np.concatenate([first.course_out[:1], crs])
            p_max = max(p_max, float(self._model.edges(wp[1:-1], wp[2:], c_in).p_max.max()))
        return p_max

    def _result(self, problem, status, wp, t0, stats, expansions, edges, message) -> PlanResult:
        s = dict(stats, expansions=expansions, edges_evaluated=edges,
                 elapsed_s=wall_s() - t0, variant=self.variant,
                 h_init_s=self._h_init_s,
                 learned_states=int(np.isfinite(self.table.values).sum()))
        best = self._best  # its eq. 18 cost is known: not priced again
        cost = best.cost if best is not None and wp is best.waypoints else None
        return make_result(problem, self.name, status, wp, s, message, cost=cost)

    # ------------------------------------------------------------------ the look-ahead
    def _controls(self, dist_goal_km: float, extra_km=()):
        """(turn, climb, length) of every control, each (b,); ``extra_km``: further step
        lengths offered."""
        lengths = [self.step_km, *extra_km]
        if (self.short_step_km is not None and dist_goal_km <= self.short_step_within_km):
            lengths.append(float(self.short_step_km))
        t, c, L = np.meshgrid(self.turns, self.climbs, np.asarray(lengths), indexing="ij")
        return t.ravel(), c.ravel(), L.ravel()

    def _edges(self, p0, p1, course_in, n_samples):
        """(cost, p_max) of edges, each priced once per picture by ``CostModel.edges``: the
        look-ahead from the next state re-walks most of this state's tree (same start, course
        and end of an edge give the same eq. 18 cost), so the cache saves most P_Net calls."""
        if _search_kernel.usable(self):  # the same cache, compiled (planning/_search_kernel.py)
            return _Priced(*_search_kernel.edges(self, p0, p1, course_in, n_samples))
        q = np.ascontiguousarray(
            np.round(np.column_stack([p0, course_in, p1]) * 1e7).astype(np.int64))
        keys = q.view(np.dtype((np.void, q.shape[1] * 8))).ravel().tolist()  # a bytes per row
        cache = self._edge_cache.setdefault(n_samples, {})
        got = np.array(list(map(cache.get, keys, repeat(_UNPRICED))), dtype=float
                       ).reshape(len(keys), 2)
        cost, p_max = got[:, 0].copy(), got[:, 1].copy()
        m = np.flatnonzero(np.isnan(cost))
        if len(m):
            e = self._model.edges(np.asarray(p0)[m], np.asarray(p1)[m],
                                  np.asarray(course_in)[m], n_samples=n_samples)
            cost[m], p_max[m] = e.cost, e.p_max
            cache.update(zip([keys[i] for i in m.tolist()],
                             zip(e.cost.tolist(), e.p_max.tolist(), strict=True), strict=True))
        return _Priced(cost, p_max)

    def _start_edges(self, p0, course0: float, p1, courses) -> _Priced:
        """eq. 18 of first legs from the start state as ``sample_route`` flies them
        (:meth:`CostModel.start_edges`)."""
        e = self._model.start_edges(p0, course0, p1, courses)
        return _Priced(e.cost, e.p_max)

    def _lookahead_feasible(self, root: _Node, extra_km=()) -> _Lookahead:
        """The beam's look-ahead, redone exhaustively when the beam lost every feasible
        sequence."""
        la = self._lookahead_once(root, self.beam_width, self.horizon, extra_km)
        if la.first is None and self.beam_width is not None:
            la = self._lookahead_once(root, None, self.horizon, extra_km)
        return la

    def _lookahead(self, root: _Node) -> _Lookahead:
        la = self._lookahead_feasible(root)
        if (self.deep_horizon is not None and la.first is not None
                and la.peak > self._problem.weights.p_limit - self.peak_margin):
            # the best sequence meets a threat: look further before committing
            deep = self._lookahead_once(root, self.beam_width, self.deep_horizon)
            if deep.first is not None:
                deep.edges += la.edges
                la = deep
        if self.fine_step is not None and (
                la.first is None or la.peak > self._problem.weights.p_limit - self.peak_margin):
            # no sequence, or the best meets a threat: offer steps of fine_step x the step too
            # (room to turn near the region's edge; a gap narrower than the step's turns can
            # thread); kept when it finds a sequence of lower f
            extra = (self.fine_step * self.step_km,)
            fine = self._lookahead_once(root, self.beam_width, self.horizon, extra)
            if fine.first is None and la.first is None and self.beam_width is not None:
                fine = self._lookahead_once(root, None, self.horizon, extra)
            if fine.first is not None and (la.first is None or fine.best_f < la.best_f):
                fine.edges += la.edges
                la = fine
            else:
                la.edges += fine.edges
        if (la.first is None and self.start_long_steps is not None
                and not math.isfinite(root.leg_km)):
            # nothing leaves the start state: a start turn whose circle holds every step-long
            # leg's end (a large r_min near the region's edge); longer legs end outside it
            long = self._lookahead_feasible(
                root, tuple(m * self.step_km for m in self.start_long_steps))
            long.edges += la.edges
            la = long
        return la

    def _lookahead_once(self, root: _Node, beam, horizon: int, extra_km=()) -> _Lookahead:
        if self.initial_h == "lattice" and _search_kernel.usable(self):
            # compiled: planning/_search_kernel.py (this method stays its reference)
            return _search_kernel.lookahead_once(self, root, beam, horizon, extra_km, _BIN_BIAS)
        prob, model = self._problem, self._model
        lim, region = prob.limits, prob.region
        goal = prob.goal_km
        phi_max = math.radians(lim.max_heading_change_deg) + 1e-9
        tan_beta = math.tan(math.radians(lim.max_pitch_deg))
        r_min = lim.min_turn_radius_km
        w = self.omega
        turns, climbs, lengths = self._controls(
            float(np.hypot(*(goal[:2] - root.pos[:2]))), extra_km)
        b = len(turns)
        level = climbs == 0.0  # controls used past ``climb_depth``
        # frontier arrays: position, planned course, course flown on arrival, leg length in
        P = root.pos[None, :].copy()
        C = np.array([root.course])
        Cf = np.array([root.course if root.flown_course is None else root.flown_course])
        Lp = np.array([root.leg_km])
        J = np.zeros(1)
        Pk = np.zeros(1)  # the sequence's peak P_Net so far (edges' p_max)
        first = np.full(1, -1)
        kappa = self._peak_w
        thr = prob.weights.p_limit - self.peak_margin
        rate = self._peak_r
        best_f, best_first, min_total = math.inf, None, math.inf
        backed = np.full(b + 1, math.inf)  # per first move: min J + h(leaf); index b: goal
        first_cost = np.zeros(b)
        root_ok = np.zeros(b, dtype=bool)
        root_pos = np.zeros((b, 3))
        root_course = np.zeros(b)
        root_flown = np.zeros(b)
        root_leg = np.zeros(b)
        n_edges = 0
        at_start = not math.isfinite(root.leg_km)
        # "flown": a waypoint's turn priced from the course the vehicle arrives on (after a
        # start turn the arc's tangent, not the chord), as route_cost prices it
        price_flown = self.start_turn == "flown"
        best_peak = 0.0
        for depth in range(1, horizon + 1):
            # --- closure: straight legs onto the goal from every frontier node
            g = goal[None, :] - P
            dh = np.hypot(g[:, 0], g[:, 1])
            gc = np.arctan2(g[:, 1], g[:, 0])
            gok = ((dh > 1e-9) & (dh <= self.goal_leg_max_km)
                   & _turn_ok(gc - C, gc - Cf, Lp, dh, r_min, phi_max)
                   & (np.abs(g[:, 2]) <= tan_beta * dh + 1e-9))
            if depth == 1 and at_start and gok[0]:
                s_leg, _ = start_arc(P[0], C[0], gc[:1], dh[:1], r_min)
                gok[0] = s_leg[0] > 0 and abs(g[0, 2]) <= tan_beta * s_leg[0] + 1e-9
            if gok.any():
                idx = np.flatnonzero(gok)
                if depth == 1 and at_start and self.start_turn == "flown":
                    e = self._start_edges(P[0], float(C[0]), goal[None, :], gc[idx])
                else:
                    e = self._edges(P[idx], np.broadcast_to(goal, (len(idx), 3)),
                                    (Cf if price_flown else C)[idx], None)
                n_edges += len(idx)
                tot = J[idx] + e.cost
                pk = np.maximum(Pk[idx], e.p_max)
                f = (1.0 - w) * (tot + kappa * np.maximum(pk - thr, 0.0) + rate * pk)
                k = int(np.argmin(f))
                fid = first[idx] if depth > 1 else np.full(len(idx), _GOAL)
                if f[k] < best_f:
                    best_f, best_first, best_peak = float(f[k]), int(fid[k]), float(pk[k])
                min_total = min(min_total, float(tot.min()))
                np.minimum.at(backed, np.where(fid == _GOAL, b, fid), tot)
            # --- expand every control from every frontier node
            n = len(P)
            ctl = np.arange(b) if depth <= self.climb_depth else np.flatnonzero(level)
            m = len(ctl)
            par = np.repeat(np.arange(n), m)
            cid = np.tile(ctl, n)
            tt, cc, ll = turns[cid], climbs[cid], lengths[cid]
            crs = C[par] + tt
            z0 = P[par, 2]
            glide = np.clip(goal[2] - z0, -ll * math.tan(self.glide), ll * math.tan(self.glide))
            z1 = z0 + glide + cc
            # a climb saturates at the altitude band (so the band's edge is reachable from any
            # altitude); one that the band cancels altogether duplicates another control
            z1c = np.clip(z1, region.lo[2], region.hi[2])
            dup = (cc != 0.0) & (np.abs(z1c - (z0 + glide)) < 1e-9)
            dz = z1c - z0
            Q = np.column_stack([P[par, 0] + ll * np.cos(crs), P[par, 1] + ll * np.sin(crs),
                                 z1c])
            flown = crs.copy()
            room = ll.copy()  # the straight part of the new leg a later turn may use
            ok = (region.contains(Q) & ~dup
                  & _turn_ok(tt, crs - Cf[par], Lp[par], ll, r_min, phi_max)
                  & (np.abs(dz) <= tan_beta * ll + 1e-9))
            if depth == 1 and at_start:
                # the vehicle turns from its course where it is (sample_route's start turn):
                # an arc at the roll limit to the tangent to the new leg, then straight on
                s_leg, c_t = start_arc(P[0], C[0], crs, ll, r_min)
                ok &= (s_leg > 0) & (np.abs(dz) <= tan_beta * np.maximum(s_leg, 0) + 1e-9)
                flown, room = c_t, np.maximum(s_leg, 0.0)
            if not ok.any():
                break
            idx = np.flatnonzero(ok)
            par, Q, crs, ll, cid = par[idx], Q[idx], crs[idx], ll[idx], cid[idx]
            flown, room = flown[idx], room[idx]
            if depth == 1 and at_start and self.start_turn == "flown":
                e = self._start_edges(P[0], float(C[0]), Q, crs)
            else:
                e = self._edges(P[par], Q, (Cf if price_flown else C)[par],
                                model.samples_for(float(ll.max())))
            ec = e.cost
            n_edges += len(idx)
            Jc = J[par] + ec
            Pc = np.maximum(Pk[par], e.p_max)
            Jf = Jc + kappa * np.maximum(Pc - thr, 0.0) + rate * Pc  # what the choice sees
            if depth == 1:
                fc = cid  # control index (n == 1 at the root)
                root_ok[cid] = True
                root_pos[cid], root_course[cid], root_leg[cid] = Q, crs, room
                root_flown[cid] = flown
                first_cost[cid] = ec
            else:
                fc = first[par]
            hc = self._h(Q, crs)
            live = np.isfinite(hc)
            if depth == horizon or not live.any():
                if live.any():
                    tot = Jc[live] + hc[live]
                    f = w * hc[live] + (1.0 - w) * Jf[live]
                    k = int(np.argmin(f))
                    if f[k] < best_f:
                        best_f, best_first = float(f[k]), int(fc[live][k])
                        best_peak = float(Pc[live][k])
                    min_total = min(min_total, float(tot.min()))
                    np.minimum.at(backed, fc[live], tot)
                break
            sel = np.flatnonzero(live)
            if beam is not None and len(sel) > beam:
                f = w * hc[sel] + (1.0 - w) * Jf[sel]
                sel = sel[np.argpartition(f, beam - 1)[:beam]]
            P, C, Cf, Lp, J, first = Q[sel], crs[sel], flown[sel], room[sel], Jc[sel], fc[sel]
            Pk = Pc[sel]
        ok_first = root_ok & np.isfinite(backed[:b])
        child_backed = np.where(ok_first, backed[:b] - first_cost, math.inf)
        return _Lookahead(best_first, min_total, root_pos, root_course, root_leg, root_flown,
                          ok_first, child_backed, n_edges, best_peak, best_f)
