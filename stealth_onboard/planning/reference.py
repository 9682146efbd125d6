"""A slow, careful reference search: the lowest peak P_Net a flyable route can have, then the
shortest such route, on a fine lattice of legs sized to the airframe's turn radius.

The search space: routes of legs of one horizontal length ``step_km`` on absolute courses that
are multiples of ``heading_step_deg``, each leg on one of the altitude levels (or changing to
a neighbouring level within beta_max). At a waypoint the course may change by any multiple
that :func:`~..physics.turns.turn_fits` at r_min (the lead r_min tan(turn / 2) within half of
each leg beside it, the predicate ``check_route`` judges by) and eq. 3 allows. The first leg
starts with the turn the autopilot flies from the vehicle's course (an arc at the roll limit
onto the chosen course, then ``step_km`` straight, as ``sample_route`` flies it); the last
leg runs from a lattice waypoint to exactly the goal, when its turn fits.

Every leg is priced by P_Net at points of the track flown on it, at the attitude flown there:
the whole turn arc at its first waypoint (radius r_min, banked at the limit, the course
turning, its altitude linear from the incoming leg to the outgoing one) and the straight line
from the arc's end to the next waypoint (wings level, climbing with the leg). The
flown track is contained in these pieces (the next turn cuts inside the leg's end, priced
already), so the largest edge peak of a route bounds its flown peak from above, and the
result is then judged on the flown track itself (``route_peak_p_net``, ``check_route``).

Order: a best-first search on (peak so far, in steps of ``peak_quantum``; length so far +
straight distance to the goal). The first route to reach the goal has the lowest quantised
peak in the lattice; among routes with that peak the search is A* on length. Peaks below the
goal's own lowest P_Net (every route ends there) count as that floor. Two states are
"the same" when they share a cell of ``cell_km``, a course bin and a level (the first one
expanded wins; a state already waiting in the heap at as good a priority is not pushed
again). ``termination.count()`` is called once per state expanded (duplicates popped are not
counted), so a cap of :meth:`ReferencePlanner.lattice_states` can never stop the search
before it has tried every state. It runs until the goal is reached, the lattice is
exhausted (INFEASIBLE) or ``termination`` says stop, then answers the best partial route
(APPROXIMATE). With ``peak_limit`` legs priced above it are never pushed, and a goal whose
own P_Net is above it on every course is INFEASIBLE at once. It may take seconds to minutes: a
measuring stick for benchmarks, not an onboard planner. Stateless: ``replan`` is a new search.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from ..clock import wall_s
from ..physics.limits import check_route
from ..physics.turns import is_straight_on, lead_km, start_arc, turn_fits
from .base import invalid_result, make_result
from .cost import route_peak_p_net
from .problem import PlanningProblem
from .result import PlannerStatus, PlanResult
from .termination import Never, Termination

_TWO_PI = 2.0 * math.pi
_FLOOR_SLACK = 0.05  # a goal's P_Net above a peak_limit by more than this refuses at once


def _lowest_p_net(problem: PlanningProblem, pts, courses) -> float:
    """The lowest P_Net at ``pts`` (N, 3) over ``courses``, level or banked at the limit."""
    bank = problem.limits.max_roll_rad
    p = np.repeat(pts, len(courses) * 3, axis=0)
    c = np.tile(np.repeat(courses, 3), len(pts))
    r = np.tile([0.0, bank, -bank], len(pts) * len(courses))
    return float(problem.p_net(p, c, r).min())


def _wrap(a):
    return np.mod(np.asarray(a, dtype=float) + math.pi, _TWO_PI) - math.pi


class ReferencePlanner:
    """Minimax-P_Net lattice search (module docstring).

    Options:

    - ``step_km`` (None: 0.6 r_min clipped to [1.5, 4] km and to a sixth of the region's
      smaller side): horizontal length of every leg but the last;
    - ``heading_step_deg`` (5): the course lattice;
    - ``cell_km`` (None: step_km / 2): duplicate detection cell;
    - ``altitudes_km`` (None: every ``level_km`` = 1 km above the region's floor): the
      altitude levels legs fly at (the start's and the goal's are always added);
    - ``climb_km`` (1.0): the largest altitude change over one leg (and beta_max);
    - ``peak_quantum`` (0.01): peaks closer than this count as equal, so length decides;
    - ``sample_km`` (0.25): P_Net sample spacing on straight pieces and arcs;
    - ``start_sweep_deg`` (150): the largest start turn tried;
    - ``goal_leg_steps`` (4): the last leg is tried from waypoints within this many steps of
      the goal;
    - ``peak_limit`` (None: none): legs whose priced peak is above it are left out (the
      improved A*'s rescue search, with ``peak_quantum`` 1: the shortest route below it).
    """

    name = "reference"

    def __init__(self, step_km: float | None = None, heading_step_deg: float = 5.0,
                 cell_km: float | None = None, altitudes_km=None, peak_quantum: float = 0.01,
                 sample_km: float = 0.25, start_sweep_deg: float = 150.0,
                 goal_leg_steps: float = 4.0, climb_km: float = 1.0, level_km: float = 1.0,
                 peak_limit: float | None = None):
        self.peak_limit = math.inf if peak_limit is None else float(peak_limit)
        if math.isnan(self.peak_limit):
            raise ValueError("peak_limit must be a number or None")
        if step_km is not None and step_km <= 0:
            raise ValueError("step_km must be positive")
        if not 0 < heading_step_deg <= 90 or peak_quantum <= 0 or sample_km <= 0:
            raise ValueError("heading_step_deg in (0, 90], peak_quantum and sample_km > 0")
        self.step_km = step_km
        self.heading_step = math.radians(heading_step_deg)
        self.n_headings = round(_TWO_PI / self.heading_step)
        self.cell_km = cell_km
        self.altitudes_km = None if altitudes_km is None else tuple(float(z) for z in
                                                                    altitudes_km)
        self.quantum = float(peak_quantum)
        self.sample_km = float(sample_km)
        self.start_sweep = math.radians(start_sweep_deg)
        self.goal_leg_steps = float(goal_leg_steps)
        self.climb_km = float(climb_km)
        self.level_km = float(level_km)
        if self.climb_km < 0 or self.level_km <= 0:
            raise ValueError("climb_km must be >= 0 and level_km > 0")
        self._floor = 0.0  # the goal's lowest P_Net, set per search

    def reset(self) -> None:
        """Nothing is kept between searches."""

    def replan(self, problem: PlanningProblem, termination: Termination | None = None
               ) -> PlanResult:
        return self.plan(problem, termination)

    # --- geometry and pricing --------------------------------------------------------------

    def _step_for(self, problem: PlanningProblem) -> float:
        return self._step(problem.limits, problem.region)

    def _step(self, limits, region) -> float:
        if self.step_km is not None:
            return float(self.step_km)
        r = limits.min_turn_radius_km
        side = min(region.x_km[1] - region.x_km[0], region.y_km[1] - region.y_km[0])
        return float(min(max(0.6 * r, 1.5), 4.0, side / 6.0))

    def _levels(self, region, start_z: float, goal_z: float) -> np.ndarray:
        """The altitude levels legs fly at: every level_km above the region's floor (or the
        ``altitudes_km`` given), and the start's and the goal's."""
        if self.altitudes_km is not None:
            levels = np.array(self.altitudes_km, dtype=float)
        else:
            levels = np.arange(region.z_km[0] + self.level_km, region.z_km[1] + 1e-9,
                               self.level_km)
        levels = np.unique(np.concatenate([levels, [start_z, goal_z]]))
        return levels[(levels >= region.z_km[0]) & (levels <= region.z_km[1])]

    def lattice_states(self, limits, region, goal_z: float) -> int:
        """How many distinct states (key cell, course bin, level) a search over this region
        can expand, whatever its start (one more level for a start between levels): a cap
        of this many expansions never stops a search before it has tried every state."""
        step = self._step(limits, region)
        cell = self.cell_km or step / 2.0
        ncx = math.floor((region.x_km[1] - region.x_km[0]) / cell) + 2
        ncy = math.floor((region.y_km[1] - region.y_km[0]) / cell) + 2
        n_lv = len(self._levels(region, goal_z, goal_z)) + 1
        return int(ncx * ncy * self.n_headings * n_lv)

    def _qpeak(self, p: float) -> int:
        return math.floor(max(p, self._floor) / self.quantum)

    def _goal_floor(self, problem: PlanningProblem) -> float:
        """The lowest P_Net at the goal (its centre and 8 points on its rim, every lattice
        course, level or banked at the limit): every route ends there, so peaks below it need
        not be told apart (without it, a goal inside the net's coverage made the search
        exhaust the region below the goal's own P_Net before finishing)."""
        ang = np.arange(8) * (_TWO_PI / 8)
        rim = problem.goal_radius_km * np.column_stack([np.cos(ang), np.sin(ang),
                                                         np.zeros(8)])
        pts = np.vstack([problem.goal_km, problem.goal_km + rim])
        pts = pts[problem.region.contains(pts)]
        if len(pts) == 0:
            return 0.0
        return _lowest_p_net(problem, pts, np.arange(self.n_headings) * self.heading_step)

    def _centre_floor(self, problem: PlanningProblem) -> float:
        """The lowest P_Net at the goal's centre over courses every degree, level or banked
        at the limit: a bound on every route's peak (they all end there), checked before the
        search is refused for a ``peak_limit`` (within ``_FLOOR_SLACK``: between the
        sampled courses P_Net can be lower by a few hundredths)."""
        return _lowest_p_net(problem, problem.goal_km[None, :], np.radians(np.arange(360.0)))

    def _straight(self, a, b, course, n):
        """(E, n, 3) points on segments a -> b (exclusive of a), with their courses."""
        f = (np.arange(1, n + 1) / n)[None, :, None]
        pts = a[:, None, :] + (b - a)[:, None, :] * f
        return pts, np.broadcast_to(np.asarray(course, float)[:, None], pts.shape[:2])

    def _corner_arcs(self, p, z, course_in, turn, r, bank, n):
        """(E, n + 1, 3) points of the turn arcs at waypoint ``p`` from ``course_in`` by
        ``turn`` (E,), their courses and rolls; a straight-on turn gives the point itself."""
        lead = lead_km(r, turn)
        u_in = np.array([math.cos(course_in), math.sin(course_in)])
        sgn = np.where(turn > 0, 1.0, -1.0)
        a = p[None, :2] - lead[:, None] * u_in[None, :]
        normal = np.column_stack([-u_in[1] * sgn, u_in[0] * sgn])
        centre = a + r * normal
        a0 = np.arctan2(a[:, 1] - centre[:, 1], a[:, 0] - centre[:, 0])
        f = np.arange(n + 1) / n
        ang = a0[:, None] + turn[:, None] * f[None, :]
        xy = centre[:, None, :] + r * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        straight = is_straight_on(turn)
        xy = np.where(straight[:, None, None], p[None, None, :2], xy)
        pts = np.concatenate([xy, np.full((*xy.shape[:2], 1), z)], axis=-1)
        course = course_in + turn[:, None] * f[None, :]
        roll = np.where(straight, 0.0, -sgn * bank)[:, None] * np.ones_like(f)[None, :]
        return pts, course, roll, lead

    @staticmethod
    def _arc_altitudes(pts, z_start, z_end):
        """``pts`` (E, n + 1, 3) of turn arcs with their altitude as flown: linear along the
        arc from where it leaves the incoming leg (``z_start``, (E,)) to where it joins the
        outgoing one (``z_end``), as ``sample_route`` flies a turn between climbing legs (at
        the waypoint's altitude a climbing turn was priced up to 0.2 km too high, and a
        route whose legs all priced below 0.49 flew at 0.549)."""
        f = np.linspace(0.0, 1.0, pts.shape[1])
        out = pts.copy()
        out[..., 2] = z_start[:, None] + (z_end - z_start)[:, None] * f[None, :]
        return out

    def _price(self, problem, pieces) -> np.ndarray:
        """Peak P_Net per edge: ``pieces`` is a list of (points (E, k, 3), course, roll)."""
        pts = np.concatenate([p[0] for p in pieces], axis=1)
        course = np.concatenate([np.broadcast_to(p[1], p[0].shape[:2]) for p in pieces], axis=1)
        roll = np.concatenate([np.broadcast_to(p[2], p[0].shape[:2]) for p in pieces], axis=1)
        e, k = pts.shape[:2]
        pn = problem.p_net(pts.reshape(-1, 3), course.reshape(-1), roll.reshape(-1))
        return pn.reshape(e, k).max(axis=1)

    # --- the search ------------------------------------------------------------------------

    def plan(self, problem: PlanningProblem, termination: Termination | None = None
             ) -> PlanResult:
        termination = Never() if termination is None else termination
        t_start = wall_s()
        bad = problem.validate()
        if bad is not None:
            return invalid_result(problem, self.name, bad)
        lim, region = problem.limits, problem.region
        self._floor = self._goal_floor(problem)
        if (self._floor > self.peak_limit
                and self._centre_floor(problem) > self.peak_limit + _FLOOR_SLACK):
            # every route ends at the goal's centre: none below the limit
            return make_result(problem, self.name, PlannerStatus.INFEASIBLE,
                               problem.start_km[None, :],
                               {"expansions": 0, "goal_floor": self._floor,
                                "elapsed_s": wall_s() - t_start},
                               f"the goal's own P_Net ({self._floor:.3f}) is above the peak "
                               f"limit {self.peak_limit:g}")
        r, bank = lim.min_turn_radius_km, lim.max_roll_rad
        phi_max = math.radians(lim.max_heading_change_deg)
        beta_max = math.radians(lim.max_pitch_deg)
        step = self._step_for(problem)
        cell = self.cell_km or step / 2.0
        start, goal = problem.start_km, problem.goal_km
        levels = self._levels(region, start[2], goal[2])
        n_straight = max(1, math.ceil(step / self.sample_km))
        max_turn = min(phi_max, math.pi - 1e-6)
        n_arc = max(2, math.ceil(r * max_turn / self.sample_km))
        headings = np.arange(self.n_headings) * self.heading_step
        goal_reach = self.goal_leg_steps * step
        x0, y0 = float(region.x_km[0]), float(region.y_km[0])
        ncy = math.floor((region.y_km[1] - y0) / cell) + 2  # key cells along y, with room
        n_lv = len(levels)

        # node arrays: position (3,), course, incoming leg length, parent, length so far, peak,
        # state key
        pos: list[np.ndarray] = [start.copy()]
        crs: list[float] = [float(problem.start_course_rad)]
        leg_in: list[float] = [0.0]
        parent: list[int] = [-1]
        length: list[float] = [0.0]
        peak: list[float] = [0.0]
        keys: list[int] = []
        heap: list[tuple] = []
        counter = 0
        seen: set = set()
        queued: dict[int, tuple] = {}  # the best priority a state was pushed with
        gx, gy, gz = (float(v) for v in goal)

        def h(p) -> float:
            return math.sqrt((gx - p[0]) ** 2 + (gy - p[1]) ** 2 + (gz - p[2]) ** 2)

        def key_of(p, c) -> tuple[int, int, int, int]:
            """(key cell x, y, course bin, level index), vectorised over rows of ``p``."""
            p = np.atleast_2d(p)
            kx = np.floor((p[:, 0] - x0) / cell).astype(np.int64)  # points outside the
            ky = np.floor((p[:, 1] - y0) / cell).astype(np.int64)  # region are never added
            kc = np.rint(_wrap(c) / self.heading_step).astype(np.int64) % self.n_headings
            zi = np.abs(levels[None, :] - p[:, 2:3]).argmin(axis=1)
            return kx, ky, kc, zi

        def keys_of(p, c) -> np.ndarray:
            kx, ky, kc, zi = key_of(p, c)
            return ((kx * ncy + ky) * self.n_headings + kc) * n_lv + zi

        def add_many(ends, courses, lin, par, g, pk) -> None:
            """New nodes at rows of ``ends`` (their courses, peaks, lengths so far), pushed;
            one whose state already waits in the heap at a priority as good is left out (the
            first one popped of a state wins, so it could never be expanded)."""
            nonlocal counter
            keep = pk <= self.peak_limit
            if not keep.all():
                ends, courses, g, pk = ends[keep], courses[keep], g[keep], pk[keep]
            ks = keys_of(ends, courses).tolist()
            qs = np.floor(np.maximum(pk, self._floor) / self.quantum).astype(np.int64).tolist()
            d = ends - goal
            fs = (g + np.sqrt((d * d).sum(axis=1))).tolist()
            for i, k in enumerate(ks):
                pri = (qs[i], fs[i])
                old = queued.get(k)
                if old is not None and old <= pri:
                    continue
                queued[k] = pri
                heapq.heappush(heap, (qs[i], fs[i], counter, len(pos), None))
                counter += 1
                pos.append(ends[i])
                crs.append(float(courses[i]))
                leg_in.append(float(lin))
                parent.append(par)
                length.append(float(g[i]))
                peak.append(float(pk[i]))
                keys.append(k)

        def z_in(node: int, lead):
            """Altitude on the leg into ``node`` at ``lead`` km before it (linear in
            horizontal distance, as flown)."""
            par = parent[node]
            if par < 0 or leg_in[node] <= 0.0:
                return np.full(np.shape(lead), pos[node][2])
            dz = pos[node][2] - pos[par][2]
            return pos[node][2] - dz * np.minimum(np.asarray(lead) / leg_in[node], 1.0)

        def inside(pts) -> np.ndarray:
            return region.contains(pts.reshape(-1, 3)).reshape(pts.shape[:-1]).all(axis=-1)

        def try_goal(node: int) -> None:
            nonlocal counter
            p, c = pos[node], crs[node]
            d_xy = float(np.hypot(*(goal[:2] - p[:2])))
            if d_xy > goal_reach or d_xy < 1e-9:
                return
            if abs(math.atan2(goal[2] - p[2], d_xy)) > beta_max:
                return
            bearing = math.atan2(goal[1] - p[1], goal[0] - p[0])
            if node == 0:
                pk = self._start_pieces_peak(problem, p, c, np.array([bearing]),
                                             np.array([d_xy]), r, bank, phi_max, goal[2])
                if pk is None:
                    return
                pk = float(pk[0])
            else:
                turn = float(_wrap(bearing - c))
                if abs(turn) > phi_max or not bool(turn_fits(r, turn, leg_in[node], d_xy)):
                    return
                arcs = self._corner_arcs(p, p[2], c, np.array([turn]), r, bank, n_arc)
                lead = float(arcs[3][0])
                a = (p + lead / d_xy * (goal - p))[None, :]
                n = max(1, math.ceil((d_xy - lead) / self.sample_km))
                spts, scrs = self._straight(a, goal[None, :], [bearing], n)
                apts = self._arc_altitudes(arcs[0], np.array([z_in(node, lead)]),
                                           np.array([a[0, 2]]))
                pk = float(self._price(problem, [(apts, *arcs[1:3]), (spts, scrs, 0.0)])[0])
            total_peak = max(peak[node], pk)
            if total_peak > self.peak_limit:
                return
            g = length[node] + h(p)
            heapq.heappush(heap, (self._qpeak(total_peak), g, counter, node, total_peak))
            counter += 1

        # the start's children: a start turn onto each lattice course, then one step
        sweep = _wrap(headings - crs[0])
        ok = np.abs(sweep) <= self.start_sweep
        cand = headings[ok]
        cand = np.concatenate([[crs[0]], cand[~is_straight_on(sweep[ok])]])
        keys.append(int(keys_of(start, crs[0])[0]))
        self._expand_start(problem, cand, step, levels, r, bank, phi_max, beta_max, pos, crs,
                           add_many, inside)
        try_goal(0)
        expanded = 1
        best_partial = 0
        status = PlannerStatus.INFEASIBLE
        final, final_peak, goal_leg = None, None, False
        while heap and not termination:
            _, _, _, node, goal_peak = heapq.heappop(heap)
            if goal_peak is not None:  # the last lattice waypoint of a route to the goal
                final, final_peak, goal_leg = node, goal_peak, True
                status = PlannerStatus.EXACT
                break
            k = keys[node]
            if k in seen:  # a duplicate: not an expansion (and not counted)
                continue
            seen.add(k)
            termination.count()
            expanded += 1
            if (self._qpeak(peak[node]), h(pos[node])) < (self._qpeak(peak[best_partial]),
                                                          h(pos[best_partial])):
                best_partial = node
            if problem.at_goal(pos[node])[0]:
                final, final_peak = node, peak[node]
                status = PlannerStatus.EXACT
                break
            try_goal(node)
            self._expand(problem, node, step, levels, headings, r, bank, phi_max, beta_max,
                         n_arc, n_straight, pos, crs, leg_in, length, peak, add_many, inside,
                         seen, keys_of, z_in)
        else:
            if heap:  # stopped by the termination
                status = PlannerStatus.APPROXIMATE
        if status is PlannerStatus.EXACT:
            chain = self._chain(parent, final)
            wp = np.array([pos[i] for i in chain] + ([goal] if goal_leg else []))
        elif status is PlannerStatus.APPROXIMATE:
            wp = np.array([pos[i] for i in self._chain(parent, best_partial)])
        else:
            wp = start[None, :]
        lattice_peak = final_peak if final is not None else peak[best_partial]
        stats = {"expansions": expanded, "nodes": len(pos), "step_km": step, "cell_km": cell,
                 "heading_step_deg": math.degrees(self.heading_step),
                 "levels_km": [float(z) for z in levels], "lattice_peak": float(lattice_peak),
                 "goal_floor": self._floor,
                 "elapsed_s": wall_s() - t_start}
        message = termination.reason if status is PlannerStatus.APPROXIMATE else ""
        if len(wp) >= 2:
            stats["flown_peak"] = route_peak_p_net(problem, wp)
            viol = check_route(wp, lim, region, start_course_rad=problem.start_course_rad)
            stats["violations"] = len(viol)
            if viol:
                message = "; ".join([message] + [v.message for v in viol[:3]]).strip("; ")
        return make_result(problem, self.name, status, wp, stats, message)

    @staticmethod
    def _chain(parent, node) -> list[int]:
        out = []
        while node != -1:
            out.append(node)
            node = parent[node]
        return out[::-1]

    def _start_pieces_peak(self, problem, p0, course0, courses, lengths, r, bank, phi_max,
                           z_end):
        """Peak P_Net of start legs p0 -> p0 + lengths u(courses) as flown from ``course0``
        (the start arc, then straight), or None where a leg is not flyable (inside the turn
        circle, eq. 3 at waypoint 0, or the arc leaving the region); (E,) or None for E == 1."""
        s, c_t, cx, cy, a0, sweep = start_arc(p0, course0, courses, lengths, r, geometry=True)
        off = np.abs(_wrap(courses - course0))
        ok = (s > 0) & (off <= phi_max + 1e-9)
        n = max(2, math.ceil(r * math.pi / self.sample_km))
        f = np.arange(n + 1) / n
        ang = a0[:, None] + sweep[:, None] * f[None, :]
        xy = p0[None, None, :2] + np.stack([cx[:, None] + r * np.cos(ang),
                                             cy[:, None] + r * np.sin(ang)], axis=-1)
        arc = np.concatenate([xy, np.full((*xy.shape[:2], 1), p0[2])], axis=-1)
        region = problem.region
        ok &= region.contains(arc.reshape(-1, 3)).reshape(arc.shape[:2]).all(axis=1)
        roll = np.where(np.abs(sweep) > 0, -np.sign(sweep) * bank, 0.0)[:, None] * np.ones(n + 1)
        arc_course = course0 + sweep[:, None] * f[None, :]
        end = p0[None, :] + np.column_stack([lengths * np.cos(courses),
                                             lengths * np.sin(courses),
                                             np.full(len(courses), z_end - p0[2])])
        m = max(1, math.ceil(float(np.max(lengths)) / self.sample_km))
        spts, scrs = self._straight(arc[:, -1, :], end, c_t, m)
        pk = self._price(problem, [(arc, arc_course, roll), (spts, scrs, 0.0)])
        if len(courses) == 1:
            return pk if ok[0] else None
        return np.where(ok, pk, np.inf)

    def _expand_start(self, problem, courses, step, levels, r, bank, phi_max, beta_max, pos,
                      crs, add_many, inside):
        """Children of the start: arc from the start course onto each course in ``courses``
        (the first is straight on), then ``step`` km straight, at each reachable level."""
        p0, c0 = pos[0], crs[0]
        sweep = _wrap(courses - c0)
        sgn = np.where(sweep > 0, 1.0, -1.0)
        u0 = np.array([math.cos(c0), math.sin(c0)])
        centre = p0[None, :2] + r * np.column_stack([-u0[1] * sgn, u0[0] * sgn])
        a0 = np.arctan2(p0[1] - centre[:, 1], p0[0] - centre[:, 0])
        tangent = centre + r * np.column_stack([np.cos(a0 + sweep), np.sin(a0 + sweep)])
        tangent[0] = p0[:2]  # straight on: no arc
        for z in levels:
            if (abs(z - p0[2]) > self.climb_km + 1e-9
                    or abs(math.atan2(z - p0[2], step)) > beta_max):
                continue
            wp1 = np.column_stack([tangent + step * np.column_stack([np.cos(courses),
                                                                      np.sin(courses)]),
                                   np.full(len(courses), z)])
            d = wp1[:, :2] - p0[None, :2]
            direct = np.arctan2(d[:, 1], d[:, 0])
            lengths = np.hypot(d[:, 0], d[:, 1])
            # sample_route flies the start arc only where wp1 is off the start course
            fine = np.ones(len(courses), dtype=bool)
            fine[1:] = ~is_straight_on(_wrap(direct[1:] - c0))
            if not fine.any():
                continue
            pk = self._start_pieces_peak(problem, p0, c0, direct, lengths, r, bank, phi_max, z)
            pk = np.atleast_1d(pk if pk is not None else np.inf)
            sel = np.flatnonzero(fine & np.isfinite(pk) & inside(wp1[:, None, :]))
            add_many(wp1[sel], courses[sel], step, 0, np.linalg.norm(wp1[sel] - p0, axis=1),
                     pk[sel])

    def _expand(self, problem, node, step, levels, headings, r, bank, phi_max, beta_max, n_arc,
                n_straight, pos, crs, leg_in, length, peak, add_many, inside, seen, keys_of,
                z_in):
        """Children of ``node``: every fitting turn onto a lattice course, one step, at each
        level within ``climb_km`` (and beta_max); all priced in one P_Net call."""
        p, c = pos[node], crs[node]
        turn = _wrap(headings - c)
        ok = (np.abs(turn) <= phi_max + 1e-9) & turn_fits(r, turn, leg_in[node], step)
        zs = [z for z in levels if abs(z - p[2]) <= self.climb_km + 1e-9
              and abs(math.atan2(z - p[2], step)) <= beta_max]
        if not ok.any() or not zs:
            return
        turn, course = turn[ok], headings[ok]
        n_t = len(turn)
        arcs = self._corner_arcs(p, p[2], c, turn, r, bank, n_arc)
        lead = arcs[3]
        u = np.column_stack([np.cos(course), np.sin(course)])
        z_end = np.repeat(zs, n_t)
        ti = np.tile(np.arange(n_t), len(zs))
        end = np.column_stack([p[None, :2] + step * u[ti], z_end])
        room = inside(end[:, None, :])
        ks = keys_of(end, course[ti])
        fresh = room & np.fromiter((k not in seen for k in ks.tolist()), bool, len(ks))
        if not fresh.any():
            return
        dz = z_end - p[2]
        a = np.column_stack([p[None, :2] + lead[ti, None] * u[ti], p[2] + dz * lead[ti] / step])
        f_ti = ti[fresh]
        spts, scrs = self._straight(a[fresh], end[fresh], course[f_ti], n_straight)
        apts = self._arc_altitudes(arcs[0][f_ti], z_in(node, lead[f_ti]), a[fresh][:, 2])
        pk = self._price(problem, [(apts, arcs[1][f_ti], arcs[2][f_ti]), (spts, scrs, 0.0)])
        sel = np.flatnonzero(fresh)
        add_many(end[sel], course[ti[sel]], step, node,
                 length[node] + np.hypot(step, dz[sel]), np.maximum(peak[node], pk))
