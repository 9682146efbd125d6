"""Route refinement: local, continuous improvement of a complete waypoint route.

Every planner here searches a discrete space (the improved A*'s lattice of 3 km steps and
15 deg turns, SAS's sparse grid, D*'s cells), so its route carries the discretisation: the
turns are where the lattice allows them, not where the radars make them cheapest, and the
same planner gives a route translated by a few hundred metres from a start 0.1 km away. Near
the radars P_Net changes by about 0.05 per degree of aspect, so those few hundred metres and
degrees decide the peak the vehicle meets.

:func:`refine_route` takes a complete route and moves its interior waypoints (never the start,
never the last point) by pattern search: for each waypoint in turn, ``MOVES`` trial positions
at distance ``step`` (8 horizontal directions and, within the region, up and down by
``climb_fraction`` of it) are priced with the planners' own cost model (eq. 18, turns at the
bank limit, :class:`~.cost.CostModel`), and the best one that lowers

    J = sum of the edge costs + peak_rate * (peak P_Net of the route)

and keeps the route flyable (eq. 3-5 from the start course, the region: the same
:func:`~stealth_onboard.physics.limits.check_route` the daemon applies) is taken. Dropping a
waypoint is tried too (fewer turns, each turn banks the airframe towards the radars). When a
sweep over all waypoints finds nothing the step is halved, down to ``min_step_km``. Only the
three edges next to a moved waypoint are priced again, in one vectorised call per waypoint.

The peak term is there because the peak P_Net, not the mean, decides detection (P_h): eq. 18's
soft limit prices P_Net only above P_c. ``peak_rate`` is the problem's
``CostWeights.peak_rate`` (the one route trade-off, which the improved A*'s choice and the
daemon's decision use too), in the cost's units (km of path): at the default 20, a route 0.05
lower in peak is worth 1 km more of path.

The result is never worse than the input: at the end both are priced with
:func:`~.cost.route_cost` and the dense peak of :func:`route_peak_p_net`, and the input is
returned unless the refined route is no higher in peak and no higher in J. Anytime: it stops
when ``termination`` says so and returns the best route so far. Pure, no I/O.

:class:`RefinedPlanner` wraps any planner: its complete routes are refined in a share of the
remaining time. Choices and measurements: docs/planners.md (Route refinement).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..clock import wall_s
from ..physics.limits import check_route
from ..physics.trajectory import distance_to_polyline_km, feet_on_segments
from .base import Planner, make_result
from .cost import CostModel, route_cost, route_peak_p_net, start_arc
from .options import OptionError, boolean, check_fields, number, option
from .problem import PlanningProblem
from .result import PlannerStatus, PlanResult
from .termination import AnyOf, Deadline, Never, Termination, share

__all__ = ["RefineParams", "RefineStats", "RefinedPlanner", "reanchor", "refine_route",
           "remaining_s", "route_figures"]

# 8 horizontal unit directions in the waypoint's own frame (along, left), then up and down
_DIRS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0),
                  (1, 1, 0), (1, -1, 0), (-1, 1, 0), (-1, -1, 0),
                  (0, 0, 1), (0, 0, -1)], dtype=float)
_DIRS[4:8, :2] /= math.sqrt(2.0)
MOVES = len(_DIRS)


@dataclass(frozen=True, slots=True)
class RefineParams:
    """Knobs of :func:`refine_route` (config: ``planner.refine``, docs/configuration.md), each
    checked as it is set (:mod:`.options`)."""

    step_km: float = option(0.4, number(above=0.0))  # first move size, horizontal
    min_step_km: float = option(0.05, number(above=0.0))  # stop halving below this
    # vertical move = this * the horizontal step (0: level only)
    climb_fraction: float = option(0.25, number(min=0.0, max=1.0))
    # P_Net samples on each edge while searching
    samples_per_km: float = option(5.0, number(above=0.0))
    drop_waypoints: bool = option(True, boolean)  # try removing waypoints
    max_sweeps: int = option(40, number(min=1, integer=True))  # sweeps over all waypoints

    def __post_init__(self):
        check_fields(self)
        if self.min_step_km > self.step_km:
            raise OptionError("min_step_km", f"a number <= step_km ({self.step_km:g})",
                              self.min_step_km)


@dataclass(frozen=True, slots=True)
class RefineStats:
    sweeps: int
    moves: int  # accepted waypoint moves
    dropped: int  # waypoints removed
    peak_before: float
    peak_after: float
    cost_before: float
    cost_after: float
    elapsed_s: float
    kept_input: bool  # the refined route was not better: the input came back
    stopped_early: bool  # termination ended it before the step reached min_step_km

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


def remaining_s(termination: Termination | None) -> float:
    """Seconds left before the earliest :class:`Deadline` in ``termination`` (inf: none)."""
    if termination is None:
        return math.inf
    if isinstance(termination, Deadline):
        return termination.remaining()
    if isinstance(termination, AnyOf):
        return min((remaining_s(p) for p in termination.parts), default=math.inf)
    return math.inf


class _Route:
    """The route being refined, with its per-edge costs and peaks under one sampling.

    Edge 0 is priced as flown from the start state (:meth:`CostModel.start_edges`, the start
    turn from ``problem.start_course_rad``), every later edge with its waypoint turn from the
    course the vehicle arrives on, as :func:`~.cost.route_cost` prices the route."""

    def __init__(self, problem: PlanningProblem, wp: np.ndarray, params: RefineParams):
        self.problem = problem
        self.model = CostModel(problem)
        self.params = params
        self.peak_rate = problem.weights.peak_rate
        self.wp = wp.copy()
        self.cost, self.peak = self._price_all()

    def _samples(self, p0, p1) -> np.ndarray:
        """Each edge's own sample count (never its batch's: an edge's price must not depend
        on the edges priced with it, or the kept figures drift from a fresh pricing)."""
        length = np.hypot(*(np.asarray(p1)[:, :2] - np.asarray(p0)[:, :2]).T)
        # per started km, so the trial edges of one waypoint mostly share a count (one call)
        per_km = math.ceil(self.params.samples_per_km)
        return np.maximum(3, per_km * np.ceil(length - 1e-9)).astype(int)

    @staticmethod
    def _per_count(n, price, fields):
        """``fields`` of ``price(mask, k)`` for every edge, in one vectorised call per sample
        count ``k`` of ``n`` (the edges in ``mask``)."""
        out = [np.empty(len(n)) for _ in fields]
        for k in np.unique(n):
            m = n == k
            e = price(m, int(k))
            for o, f in zip(out, fields, strict=True):
                o[m] = getattr(e, f)
        return out

    def _price(self, p0, p1, c_in):
        p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
        p1 = np.asarray(p1, dtype=float).reshape(-1, 3)
        c_in = np.asarray(c_in, dtype=float).reshape(-1)
        return self._per_count(
            self._samples(p0, p1),
            lambda m, k: self.model.edges(p0[m], p1[m], c_in[m], n_samples=k),
            ("cost", "p_max"))

    def _price_start(self, ends):
        """(cost, p_max, arrival course) of start edges from the start state to ``ends``."""
        ends = np.asarray(ends, dtype=float).reshape(-1, 3)
        return self._per_count(
            self._samples(np.broadcast_to(self.wp[0], ends.shape), ends),
            lambda m, k: self.model.start_edges(self.wp[0], self.problem.start_course_rad,
                                                ends[m], n_samples=k),
            ("cost", "p_max", "course_out"))

    def _price_all(self):
        wp = self.wp
        c0, p0, arrive = self._price_start(wp[1:2])
        if len(wp) == 2:
            return c0, p0
        d = np.diff(wp[1:], axis=0)
        c_in = np.concatenate([arrive, np.arctan2(d[:-1, 1], d[:-1, 0])])
        c, p = self._price(wp[1:-1], wp[2:], c_in)
        return np.concatenate([c0, c]), np.concatenate([p0, p])

    def objective(self) -> float:
        return float(self.cost.sum() + self.peak_rate * self.peak.max())

    def course_into(self, i: int) -> float:
        """Course on which the vehicle arrives at waypoint ``i`` (the start course at 0, the
        start turn's final course at 1)."""
        wp = self.wp
        if i == 0:
            return self.problem.start_course_rad
        if i == 1:
            d = wp[1] - wp[0]
            _, c_t = start_arc(wp[0], self.problem.start_course_rad,
                               [math.atan2(d[1], d[0])], [math.hypot(d[0], d[1])],
                               self.problem.limits.min_turn_radius_km)
            return float(c_t[0])
        d = wp[i] - wp[i - 1]
        return float(math.atan2(d[1], d[0]))

    def window_ok(self, wp: np.ndarray, lo: int, hi: int) -> bool:
        """Eq. 3-5 and the region on waypoints lo..hi of ``wp`` (lo = 0: from the start)."""
        lo, hi = max(lo, 0), min(hi, len(wp) - 1)
        start_course = self.problem.start_course_rad if lo == 0 else None
        return not check_route(wp[lo:hi + 1], self.problem.limits, self.problem.region,
                               start_course_rad=start_course)

    def improve(self, i: int, step: float, drop: bool) -> str:
        """Waypoint ``i`` moved to the best trial position, or dropped (``drop``), whichever
        lowers J most and keeps the route flyable: "moved", "dropped" or "" (unchanged).
        The trial routes' touched edges are priced in two vectorised calls."""
        wp, n = self.wp, len(self.wp)
        chord = wp[i + 1, :2] - wp[i - 1, :2]
        norm = float(np.hypot(*chord))
        along = chord / norm if norm > 1e-9 else np.array([1.0, 0.0])
        left = np.array([-along[1], along[0]])
        dz = step * self.params.climb_fraction
        dirs = _DIRS if dz > 0 else _DIRS[:8]
        delta = np.zeros((len(dirs), 3))
        delta[:, :2] = (dirs[:, :1] * along + dirs[:, 1:2] * left) * step
        delta[:, 2] = dirs[:, 2] * dz
        cand = wp[i][None, :] + delta
        cand = cand[self.problem.region.contains(cand)]
        k = len(cand)
        if k == 0 and not drop:
            return ""
        last_turn = i + 1 < n - 1  # the turn at i + 1 changes with the course into it
        m = 3 if last_turn else 2  # edges a move touches: i - 1, i and (its turn) i + 1
        # the edge into i for each candidate, and for the drop the edge i - 1 -> i + 1
        ends = np.vstack([cand, wp[i + 1][None, :]]) if drop else cand
        if i == 1:
            in_cost, in_peak, in_course = self._price_start(ends)
        else:
            start = np.broadcast_to(wp[i - 1], ends.shape)
            in_cost, in_peak = self._price(start, ends, np.full(len(ends),
                                                                self.course_into(i - 1)))
            in_course = np.arctan2(ends[:, 1] - wp[i - 1, 1], ends[:, 0] - wp[i - 1, 0])
        nxt = np.broadcast_to(wp[i + 1], (k, 3))
        p0, p1, c_in = [cand], [nxt], [in_course[:k]]
        if last_turn:
            p0.append(nxt)
            p1.append(np.broadcast_to(wp[i + 2], (k, 3)))
            c_in.append(np.arctan2(nxt[:, 1] - cand[:, 1], nxt[:, 0] - cand[:, 0]))
            if drop:
                p0.append(wp[i + 1][None, :])
                p1.append(wp[i + 2][None, :])
                c_in.append(in_course[k:])
        cost, peak = self._price(np.vstack(p0), np.vstack(p1), np.concatenate(c_in))
        mc = np.vstack([in_cost[:k], cost[:(m - 1) * k].reshape(m - 1, k)])
        mp = np.vstack([in_peak[:k], peak[:(m - 1) * k].reshape(m - 1, k)])
        touched = list(range(i - 1, i - 1 + m))
        rest_cost = float(self.cost.sum() - self.cost[touched].sum())
        others = np.delete(self.peak, touched)
        rest_peak = float(others.max()) if len(others) else 0.0
        w = self.peak_rate
        j = list(rest_cost + mc.sum(axis=0) + w * np.maximum(mp.max(axis=0), rest_peak))
        if drop:
            dc = np.concatenate([in_cost[k:], cost[(m - 1) * k:]])
            dp = np.concatenate([in_peak[k:], peak[(m - 1) * k:]])
            j.append(rest_cost + dc.sum() + w * max(dp.max(), rest_peak))
        current = self.objective()
        for c in np.argsort(j):
            if j[c] >= current - 1e-9:
                return ""
            if c == k:  # the drop
                trial = np.delete(wp, i, axis=0)
                if self.window_ok(trial, i - 2, i + 1):
                    self.wp = trial
                    self.cost = np.concatenate([self.cost[:i - 1], dc, self.cost[i - 1 + m:]])
                    self.peak = np.concatenate([self.peak[:i - 1], dp, self.peak[i - 1 + m:]])
                    return "dropped"
                continue
            trial = wp.copy()
            trial[i] = cand[c]
            if self.window_ok(trial, i - 2, i + 2):
                self.wp = trial
                self.cost[touched] = mc[:, c]
                self.peak[touched] = mp[:, c]
                return "moved"
        return ""


def route_figures(problem: PlanningProblem, waypoints_km) -> tuple[float, float]:
    """``(route_cost, route_peak_p_net)`` of a route: what refinement is judged by."""
    return route_cost(problem, waypoints_km), route_peak_p_net(problem, waypoints_km)


def refine_route(problem: PlanningProblem, waypoints_km, termination: Termination | None = None,
                 params: RefineParams | None = None,
                 figures: tuple[float, float] | None = None) -> tuple[np.ndarray, RefineStats]:
    """A route no worse than ``waypoints_km`` (see the module docstring), and what was done.

    ``waypoints_km`` (N, 3) must start at ``problem.start_km``; its first and last points are
    kept. Routes of fewer than 3 points come back unchanged. ``figures``: the input's
    :func:`route_figures` when the caller has them already.
    """
    t0 = wall_s()
    p = params or RefineParams()
    w = problem.weights.peak_rate
    term = Never() if termination is None else termination
    wp0 = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    cost0, peak0 = route_figures(problem, wp0) if figures is None else figures
    if len(wp0) < 3:
        return wp0, RefineStats(0, 0, 0, peak0, peak0, cost0, cost0,
                                wall_s() - t0, True, False)
    route = _Route(problem, wp0, p)
    step = p.step_km
    sweeps = moves = dropped = 0
    stopped = False
    while sweeps < p.max_sweeps:
        if term:
            stopped = True
            break
        sweeps += 1
        improved = False
        i = 1
        while i < len(route.wp) - 1:
            if term:
                stopped = True
                break
            done = route.improve(i, step, p.drop_waypoints)
            if done:
                improved = True
                moves += done == "moved"
                dropped += done == "dropped"
            if done != "dropped":  # else the next waypoint is at i now
                i += 1
        if stopped:
            break
        if not improved:
            if step <= p.min_step_km:
                break
            step = max(step / 2.0, p.min_step_km)
    wp = route.wp
    cost1, peak1 = route_figures(problem, wp)
    better = (peak1 <= peak0 + 1e-12
              and cost1 + w * peak1 <= cost0 + w * peak0 + 1e-9
              and not check_route(wp, problem.limits, problem.region,
                                  start_course_rad=problem.start_course_rad))
    if not better or np.array_equal(wp, wp0):
        better = False
        wp, cost1, peak1 = wp0, cost0, peak0
    return wp, RefineStats(sweeps, moves, dropped, peak0, peak1, cost0, cost1,
                           wall_s() - t0, not better, stopped)


REANCHOR_KM = 0.5
"""How far (horizontally) a start may lie from a route for what is left of it to be flown from
there (:func:`reanchor`), and an unfinished search to be resumed (:class:`RefinedPlanner`)."""


def offset_km(route_km, point_km) -> float:
    """Horizontal distance from ``point_km`` to the polyline ``route_km`` (to its only point
    when it has one; inf when it has none)."""
    wp = np.asarray(route_km, dtype=float).reshape(-1, 3)
    if len(wp) == 0:
        return math.inf
    return float(distance_to_polyline_km(np.asarray(point_km, dtype=float).reshape(1, 3), wp)[0])


def reanchor(route_km, start_km, max_offset_km: float = REANCHOR_KM) -> np.ndarray | None:
    """What is left of ``route_km`` seen from ``start_km``: the start, then the waypoints
    after the foot point of ``start_km`` on the leg it is on. None when the start is more
    than ``max_offset_km`` from the route (horizontally) or nothing is left.

    The leg it is on is the first within ``max_offset_km`` whose foot point is short of the
    leg's end, else the nearest: the routes re-anchored here began a cycle or so behind the
    start, so the start is on one of their first legs. The nearest leg alone is wrong on a
    route that comes back past its start (a later leg 0.10 km away beats the first one at
    0.15 km, and what is left skips the loop); the first one alone is wrong just past a
    corner (it ends within reach, and what is left goes back to the corner)."""
    wp = np.asarray(route_km, dtype=float).reshape(-1, 3)
    here = np.asarray(start_km, dtype=float).reshape(3)
    if len(wp) < 2:
        return None
    u, _, off = (v[0] for v in feet_on_segments(here[None, :], wp))
    if off.min() > max_offset_km:
        return None
    on = np.flatnonzero((off <= max_offset_km) & (u < 1.0))
    i = int(on[0]) if len(on) else int(np.argmin(off))
    rest = wp[i + 1:]
    if len(rest) and np.linalg.norm(rest[0] - here) < 1e-6:
        rest = rest[1:]
    if len(rest) == 0:
        return None
    return np.vstack([here[None, :], rest])


class RefinedPlanner:
    """``inner``'s routes, refined (:func:`refine_route`) when complete.

    The inner planner gets ``plan_share`` of the time left before the termination's deadline
    (all of it when there is none); the refinement has the rest. ``reset`` and the learned
    state are the inner planner's.

    **Warm start.** Like the inner planner's learned h, the refinement carries over between
    calls: the last refined route, re-anchored at the new start (:func:`reanchor`), competes
    with the inner planner's new route, and the one with the lower J (priced under the new
    picture, flyable from the new start) is refined further. A receding-horizon replanner
    called every second thus keeps improving one route instead of starting from the lattice
    each time. ``reset`` forgets it; so does a new goal.

    **Seeds.** :meth:`offer` adds a route for the next call only: the daemon offers the
    mission being flown. It competes, re-anchored, like the last refined route, so what
    comes back is never worse (in J, under the call's picture) than flying on, and after a
    pop-up the flown route is moved off the new radar's coverage rather than replaced by a
    lattice route planned from scratch in one budget.

    **An unfinished search** (inner status APPROXIMATE, its best so far not reaching the
    goal) of an inner planner whose search goes on only from the start it began at
    (``resumes_from_start``, the improved A*) is resumed from that start in the next calls of
    the same picture and goal, for as long as the call's start lies within ``REANCHOR_KM``
    (horizontally) of the route the search has built so far: its route, once complete, is of
    use only if it can be re-anchored at the start of the call it completes in
    (:func:`reanchor`). A vehicle waiting or flying along the search's route thus lets a
    search take as many budgets as it needs (a slow machine, a long route); one that has
    flown off it starts a new search from where it is (the inner planner keeps what it
    learned), and the caller need not plan from a start far enough ahead to resume from.
    SAS and D* are asked from each call's own start. Each call's refinement works from that
    call's start: when the previous refined route or an offered one is flyable from the start
    and reaches the goal, the best of them is refined in the time left and returned as a
    complete route (EXACT; ``stats["refine"]["inner_status"]`` says the search did not
    finish), so a complete answer exists every call once one ever did. Without one, the
    unfinished result comes back as it is.
    """

    def __init__(self, inner: Planner, params: RefineParams | None = None,
                 plan_share: float = 0.75, name: str | None = None, warm_start: bool = True):
        if not 0 < plan_share <= 1:
            raise ValueError(f"plan_share must be in (0, 1], not {plan_share!r}")
        self.inner = inner
        self.params = params or RefineParams()
        self.plan_share = float(plan_share)
        self.warm_start = bool(warm_start)
        self.name = name or f"{getattr(inner, 'name', type(inner).__name__)}+refine"
        self._last: tuple[tuple, np.ndarray] | None = None  # (goal, route)
        self._offered: list[np.ndarray] = []
        self._search: PlanningProblem | None = None  # an unfinished search's problem
        self._search_route: np.ndarray | None = None  # and the route it has built so far
        self._resumed = 0

    def reset(self) -> None:
        self.inner.reset()
        self._last = None
        self._offered = []
        self._search = self._search_route = None

    def offer(self, route_km) -> None:
        """A route (N, 3) km to compete in the next call only (see the class docstring).
        It need not start at that call's start: it is re-anchored there."""
        wp = np.asarray(route_km, dtype=float).reshape(-1, 3)
        if len(wp) >= 2 and np.all(np.isfinite(wp)):
            self._offered.append(wp.copy())

    def plan(self, problem: PlanningProblem, termination: Termination | None = None
             ) -> PlanResult:
        return self._run(self.inner.plan, problem, termination)

    def replan(self, problem: PlanningProblem, termination: Termination | None = None
               ) -> PlanResult:
        return self._run(self.inner.replan, problem, termination)

    def _alternatives(self, problem: PlanningProblem) -> list[tuple[str, np.ndarray]]:
        """The last refined route (same goal) and the offered ones, re-anchored at the start,
        that are flyable from it and end at the goal."""
        routes = []
        if self.warm_start and self._last is not None and self._last[0] == tuple(
                problem.goal_km):
            routes.append(("previous", self._last[1]))
        routes += [("offered", r) for r in self._offered]
        self._offered = []
        out = []
        for origin, route in routes:
            wp = self._flyable(problem, reanchor(route, problem.start_km))
            if wp is not None:
                out.append((origin, wp))
        return out

    @staticmethod
    def _flyable(problem: PlanningProblem, wp: np.ndarray | None) -> np.ndarray | None:
        """``wp`` if it ends at the goal and passes eq. 3-5 and the region from the start."""
        if (wp is None or not problem.at_goal(wp[-1])[0]
                or check_route(wp, problem.limits, problem.region,
                               start_course_rad=problem.start_course_rad)):
            return None
        return wp

    def _resumable(self, problem: PlanningProblem) -> bool:
        """Resume the unfinished search? An inner planner that resumes from its start, the same
        picture, goal and active radars, and the call's start within ``REANCHOR_KM`` of the
        route the search has built so far."""
        old = self._search
        return (old is not None and getattr(self.inner, "resumes_from_start", False)
                and old.picture_id == problem.picture_id
                and tuple(old.goal_km) == tuple(problem.goal_km)
                and np.array_equal(old.active, problem.active)
                and offset_km(self._search_route, problem.start_km) <= REANCHOR_KM)

    def _run(self, call, problem, termination) -> PlanResult:
        term = Never() if termination is None else termination
        part = share(term, self.plan_share)  # of the time or the work left
        inner_term = term if part is None else term | part
        search = problem
        if self._resumable(problem):
            search, call = self._search, self.inner.replan
            self._resumed += 1
        t0 = wall_s()
        result = call(search, inner_term)
        search_s = wall_s() - t0
        if result.status is PlannerStatus.APPROXIMATE:
            if search is not self._search:
                self._search, self._resumed = search, 0
            wp = np.asarray(result.waypoints_km, dtype=float).reshape(-1, 3)
            self._search_route = wp if len(wp) else search.start_km.reshape(1, 3)
        else:
            self._search = self._search_route = None
        complete = result.status is PlannerStatus.EXACT
        if not complete and result.status is not PlannerStatus.APPROXIMATE:
            self._offered = []
            return result
        options = []
        if complete:
            wp = np.asarray(result.waypoints_km, dtype=float)
            if search is not problem:  # a resumed search: its route seen from this start
                wp = self._flyable(problem, reanchor(wp, problem.start_km))
            if wp is not None:
                options.append(("planner", wp))
        options += self._alternatives(problem)
        if not options:
            if complete:  # the resumed search's route is not flyable from here: next time
                return make_result(problem, self.name, PlannerStatus.APPROXIMATE,
                                   [problem.start_km], dict(result.stats),
                                   "the resumed search's route is not flyable from the start")
            return result
        w = problem.weights.peak_rate
        priced = [(origin, wp, route_figures(problem, wp)) for origin, wp in options]
        origin, start, figures = min(priced, key=lambda o: o[2][0] + w * o[2][1])
        wp, stats = refine_route(problem, start, term, self.params, figures)
        self._last = (tuple(problem.goal_km), wp.copy())
        # the peaks are priced ones: eq. 12 plus the problem's pop-up margin (weights.py)
        info = dict(stats.to_dict(), start=origin, search_s=search_s,
                    popup_margin=problem.weights.popup_margin)
        if search is not problem:
            info["resumed"] = self._resumed
        message = result.message
        if not complete:
            info["inner_status"] = result.status.value
            message = f"search unfinished, the {origin} route refined"
        out = make_result(problem, self.name, PlannerStatus.EXACT, wp,
                          dict(result.stats, refine=info), message, cost=stats.cost_after)
        out.interim = not complete  # the search goes on in the next calls
        return out
