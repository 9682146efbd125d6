"""Sparse A* search (SAS): the paper's section IV.C baseline, after Szczerba et al. (2000).

A best-first A* over vehicle states (position + course). A state is expanded (the paper's
Fig. 5) into the states one step of horizontal length ``step_km`` (the paper's l_min) away on
``n_headings`` courses spread evenly over the sector of 2 rho about its course, each on the
same altitude or climbing/descending by one of ``climb_km`` (kept only within the pitch limit
beta_max and the region's altitude band). Every child of an expansion is priced in one
``CostModel.edges`` call (eq. 18 with the turn onto the step), so g is exactly the shared cost
model's; h is ``CostModel.heuristic`` evaluated at the goal's altitude (the cost model prices
horizontal length only, so the straight 3D distance the heuristic measures would overestimate
a climb; at the goal's altitude it is the horizontal distance and admissible).

The paper's steps 1-5: OPEN (a binary heap on f = g + h) and CLOSED lists with parent
pointers; the state with the lowest f leaves OPEN for CLOSED; when it is the goal the route is
traced back through the parents; otherwise its children that are in neither list go on OPEN,
and a child already on OPEN replaces it when its g is lower. "The same state" is decided on a
discretised state: cells of ``cell_xy_km`` x ``cell_xy_km`` x ``cell_z_km`` and course bins of
``course_bin_deg`` (by default the sector's heading spacing), the bins centred on the courses
the sector can reach from the start course.

The goal: every expanded state within ``final_leg_km`` (horizontally) of the goal also gets a
final child at exactly ``goal_km``, provided the leg there is flyable: its turn within the
sector (rho), its pitch within beta_max and the turn's lead r_min tan(turn / 2) within half of
each leg beside it. A route ends at the goal when such a goal child leaves OPEN, so the route
always ends exactly at ``goal_km`` (a state within ``goal_radius_km`` is within
``final_leg_km`` of the goal and so has that final child). When stopped early the answer is
APPROXIMATE: the route to the state generated so far with the smallest h. OPEN emptying means
INFEASIBLE in this search space. SAS has no memory: ``replan`` is a new search.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from ..clock import wall_s
from ..physics.turns import max_turn_rad, start_arc, turn_fits
from .base import invalid_result, make_result
from .cost import CostModel
from .options import (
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
from .problem import PlanningProblem
from .result import PlannerStatus, PlanResult
from .steps import StepRule, auto_step
from .termination import Never, Termination

_GOAL = -1  # the key of every state at the goal


@dataclass(frozen=True, slots=True)
class SasOptions:
    """SAS's options, typed and checked field by field (:mod:`.options`); the
    :class:`SparseAStar` docstring says what each does."""

    step_km: float | str = option("auto", or_auto(number(above=0.0)))
    rho_deg: float | str = option("auto", or_auto(number(above=0.0, below=180.0)))
    n_headings: int = option(7, number(min=1, integer=True))
    climb_km: tuple[float, ...] = option((-0.5, 0.0, 0.5), numbers_tuple(number()))
    cell_xy_km: float = option(1.0, number(above=0.0))
    cell_z_km: float = option(0.5, number(above=0.0))
    course_bin_deg: float | None = option(None, or_none(number(above=0.0, max=360.0)))
    final_leg_km: float | None = option(None, or_none(number(above=0.0)))
    price_batch: int = option(16, number(min=1, integer=True))
    # option() is a dataclasses.field; StepRule is frozen, so one default is shared safely
    step_rule: StepRule = option(StepRule(), nested(StepRule))  # noqa: RUF009
    start_turn: str = option("flown", choice("flown", "waypoint"))

    def __post_init__(self):
        check_fields(self)


class SparseAStar:
    """The paper's SAS baseline.

    Options (``SparseAStar(step_km=3.0, rho_deg=30.0)`` is the paper's rule):

    - ``step_km`` ("auto"; the paper's l_min is 3.0): horizontal length of every expansion
      step; "auto" sizes it per problem from r_min and the radar spacing
      (planning/steps.py, ``step_rule``), as the improved A* does;
    - ``rho_deg`` ("auto"; the paper: 30): half-width of the expansion sector about the
      current course; "auto" is 30 deg or, if less, the largest turn whose lead fits on two
      step-long legs (so every heading of the sector is flyable);
    - ``n_headings`` (7): courses in the sector, evenly spaced from -rho to +rho (odd keeps
      straight on among them);
    - ``climb_km`` ((-0.5, 0.0, 0.5)): altitude changes per step;
    - ``cell_xy_km`` (1.0), ``cell_z_km`` (0.5), ``course_bin_deg`` (None: the heading
      spacing 2 rho / (n_headings - 1)): the duplicate-detection discretisation;
    - ``final_leg_km`` (None: 2 step_km, with an "auto" step max(2 step, 2 r_min)): how close
      (horizontally) a state must be to try the final leg to the goal;
    - ``price_batch`` (16): states whose children one ``edges`` call prices: the state being
      expanded and, speculatively, the next ones on OPEN (1: one call per expansion). It
      changes the time only: costs, expansion order and routes are the same for every value.
    - ``start_turn`` ("flown"): price the first steps from the start state as flown (the arc
      from the start, ``CostModel.start_edges``, as the improved A* does) or, "waypoint", with
      the shared model's waypoint turn (half of it behind the start). Either way the start
      turn's geometry decides which first steps are flyable.
    """

    name = "sas"

    def __init__(self, options: SasOptions | None = None, **overrides):
        o = options_from(SasOptions() if options is None else options, overrides)
        self.options = o
        self.start_turn = o.start_turn
        self._auto_step, self._auto_rho = o.step_km == "auto", o.rho_deg == "auto"
        self.step_rule = o.step_rule
        self.n_headings = o.n_headings
        self.climb_km = o.climb_km
        self.cell_xy_km = o.cell_xy_km
        self.cell_z_km = o.cell_z_km
        self._course_bin_deg = o.course_bin_deg
        self._final_leg_opt = o.final_leg_km
        self.price_batch = o.price_batch
        self._size(3.0 if self._auto_step else o.step_km,
                   math.radians(30.0 if self._auto_rho else o.rho_deg), None)

    def _size(self, step: float, rho: float, auto_final_leg: float | None) -> None:
        """Set the step, sector, heading set, duplicate bins and final-leg reach."""
        self.step_km = float(step)
        self.rho = float(rho)
        n = self.n_headings
        spacing = 2 * rho / (n - 1) if n > 1 else 2 * rho
        self.course_bin = (spacing if self._course_bin_deg is None
                           else math.radians(self._course_bin_deg))
        self.final_leg_km = (float(self._final_leg_opt) if self._final_leg_opt is not None
                             else auto_final_leg if auto_final_leg is not None
                             else 2 * self.step_km)
        self.turns = np.linspace(-rho, rho, n) if n > 1 else np.zeros(1)

    def _size_for(self, problem) -> None:
        """The "auto" step and sector for ``problem`` (planning/steps.py)."""
        if not (self._auto_step or self._auto_rho):
            return
        r_min = problem.limits.min_turn_radius_km
        step, final = self.step_km, None
        if self._auto_step:
            sz = auto_step(problem, self.step_rule)
            step, final = sz.step_km, sz.goal_leg_max_km
        rho = self.rho
        if self._auto_rho:
            rho = min(math.radians(30.0), float(max_turn_rad(r_min, step, step))) * (1 - 1e-9)
        self._size(step, rho, final)

    def reset(self) -> None:
        """SAS keeps nothing between searches."""

    def replan(self, problem: PlanningProblem, termination: Termination | None = None
               ) -> PlanResult:
        """A new search from the new state: the paper's SAS has no memory."""
        return self.plan(problem, termination)

    def plan(self, problem: PlanningProblem, termination: Termination | None = None
             ) -> PlanResult:
        termination = Never() if termination is None else termination
        t0 = wall_s()
        bad = problem.validate()
        if bad is not None:
            return invalid_result(problem, self.name, bad)
        self._size_for(problem)
        lim = problem.limits
        model = CostModel(problem)
        goal = problem.goal_km
        region = problem.region
        lo, hi = region.lo, region.hi
        tan_pitch = math.tan(math.radians(lim.max_pitch_deg))
        phi_max = math.radians(lim.max_heading_change_deg)
        r_min = lim.min_turn_radius_km
        step = self.step_km
        # the expansion pattern: (turn, dz) pairs within the sector, eq. 3 and eq. 4
        pattern = [(tn, dz) for tn in self.turns if abs(tn) <= phi_max + 1e-12
                   for dz in self.climb_km if abs(dz) <= tan_pitch * step + 1e-12]
        p_turn = np.array([p[0] for p in pattern])
        p_dz = np.array([p[1] for p in pattern])
        c0 = problem.start_course_rad
        nbins = max(1, round(2 * math.pi / self.course_bin))
        cxy, cz, cb = self.cell_xy_km, self.cell_z_km, 2 * math.pi / nbins
        gz = float(goal[2])

        def h_of(xyz):
            q = np.array(xyz, dtype=float).reshape(-1, 3)
            q[:, 2] = gz
            return model.heuristic(q)

        cell = np.array([cxy, cxy, cz])
        dims = np.maximum(np.rint((hi - lo) / cell).astype(np.int64) + 3, 1)

        def keys_of(xyz, course):
            # one integer per (x cell, y cell, z cell, course bin); -1 is the goal
            ijk = np.rint((np.asarray(xyz).reshape(-1, 3) - lo) / cell).astype(np.int64) + 1
            ijk = np.clip(ijk, 0, dims - 1)
            b = np.rint(np.mod(np.asarray(course) - c0, 2 * math.pi) / cb).astype(np.int64)
            return (((ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]) * nbins
                    + b % nbins)

        # node arrays (index = node id)
        px, py, pz, crs, gs, hs, parent, leg_in, is_goal, keys = ([] for _ in range(10))

        def add(x, y, z, c, g, h, par, leg, goal_flag, key):
            px.append(x)
            py.append(y)
            pz.append(z)
            crs.append(c)
            gs.append(g)
            hs.append(h)
            parent.append(par)
            leg_in.append(leg)
            is_goal.append(goal_flag)
            keys.append(key)
            return len(px) - 1

        n_reg = model.samples_for(step)  # P_Net samples per step (fixed: batch-independent)
        n_fin = model.samples_for(self.final_leg_km)  # ... per final leg
        final_turn = min(self.rho, phi_max)
        priced: dict = {}  # node id -> its children, priced (see price())

        def valid(m) -> bool:
            return keys[m] not in closed and gs[m] <= best_g[keys[m]]

        def price(batch) -> None:
            """Children of every node in ``batch`` (Fig. 5: the sector and the final leg),
            priced with one ``edges`` call for the steps (and one for the final legs)."""
            bx = np.array([px[m] for m in batch])
            by = np.array([py[m] for m in batch])
            bz = np.array([pz[m] for m in batch])
            bc = np.array([crs[m] for m in batch])
            lin = np.array([leg_in[m] for m in batch])
            heads = bc[:, None] + p_turn[None, :]
            cx = bx[:, None] + step * np.cos(heads)
            cy = by[:, None] + step * np.sin(heads)
            czz = bz[:, None] + p_dz[None, :]
            ok = (turn_fits(r_min, p_turn[None, :], lin[:, None], step)  # eq. 5, as checked
                  & (cx >= lo[0] - 1e-9) & (cx <= hi[0] + 1e-9)
                  & (cy >= lo[1] - 1e-9) & (cy <= hi[1] + 1e-9)
                  & (czz >= lo[2] - 1e-9) & (czz <= hi[2] + 1e-9))
            kleg = np.full(ok.shape, step)  # the straight part a later turn's lead may use
            flown = heads.copy()  # the course the vehicle arrives at the child on
            roots = np.flatnonzero(~np.isfinite(lin))
            for j in roots:
                # from the start state the vehicle turns where it is (sample_route's start
                # turn): an arc at the roll limit to the tangent of the step, then straight on
                s_leg, c_t = start_arc((bx[j], by[j]), bc[j], heads[j], np.full(len(p_turn), step),
                                       r_min)
                ok[j] = ((cx[j] >= lo[0] - 1e-9) & (cx[j] <= hi[0] + 1e-9)
                         & (cy[j] >= lo[1] - 1e-9) & (cy[j] <= hi[1] + 1e-9)
                         & (czz[j] >= lo[2] - 1e-9) & (czz[j] <= hi[2] + 1e-9) & (s_leg > 0)
                         & (np.abs(p_dz) <= tan_pitch * np.maximum(s_leg, 0.0) + 1e-12))
                kleg[j], flown[j] = np.maximum(s_leg, 0.0), c_t
            owner = np.nonzero(ok)[0]
            kids = np.column_stack([cx[ok], cy[ok], czz[ok]])
            kcrs = flown[ok]
            kl = kleg[ok]
            p0 = np.column_stack([bx, by, bz])
            cost = model.edges(p0[owner], kids, bc[owner], n_samples=n_reg).cost
            for j in roots if self.start_turn == "flown" else ():  # first steps, as flown
                at = owner == j
                if at.any():
                    cost[at] = model.start_edges(p0[j], float(bc[j]), kids[at],
                                                 heads[ok][at], n_samples=n_reg).cost
            hk = h_of(kids)
            kk = keys_of(kids, kcrs)
            counts = np.bincount(owner, minlength=len(batch))
            # final legs straight onto the goal, where flyable
            fin = []
            for j, m in enumerate(batch):
                dgx, dgy = goal[0] - px[m], goal[1] - py[m]
                dh = math.hypot(dgx, dgy)
                if not 1e-9 < dh <= self.final_leg_km + 1e-9:
                    continue
                gcourse = math.atan2(dgy, dgx)
                turn = (gcourse - crs[m] + math.pi) % (2 * math.pi) - math.pi
                if not math.isfinite(leg_in[m]):  # from the start state: its start turn
                    room = float(start_arc((px[m], py[m]), crs[m], [gcourse], [dh], r_min)[0][0])
                    fits = room > 0
                else:
                    room = dh
                    fits = bool(turn_fits(r_min, turn, leg_in[m], dh))
                if (abs(turn) <= final_turn + 1e-9 and fits
                        and abs(goal[2] - pz[m]) <= tan_pitch * room + 1e-12):
                    fin.append((j, gcourse, dh))
            fcost = {}
            if fin:
                fj = [f[0] for f in fin]
                c_fin = model.edges(p0[fj], np.broadcast_to(goal, (len(fin), 3)), bc[fj],
                                    n_samples=n_fin).cost
                for i, f in enumerate(fin):
                    if self.start_turn == "flown" and not math.isfinite(leg_in[batch[f[0]]]):
                        c_fin[i] = model.start_edges(p0[f[0]], float(bc[f[0]]), goal[None, :],
                                                     [f[1]], n_samples=n_fin).cost[0]
                fcost = {f[0]: (f[1], f[2], float(c)) for f, c in zip(fin, c_fin, strict=True)}
            lo_i = 0
            for j, m in enumerate(batch):
                hi_i = lo_i + int(counts[j])
                sl = slice(lo_i, hi_i)
                priced[m] = (kids[sl].tolist(), kcrs[sl].tolist(), kl[sl].tolist(),
                             cost[sl].tolist(),
                             hk[sl].tolist(), kk[sl].tolist(), fcost.get(j))
                lo_i = hi_i

        s = problem.start_km
        h0 = float(h_of(s)[0])
        at_goal = bool(np.linalg.norm(s - goal) <= 1e-9)
        k_root = _GOAL if at_goal else int(keys_of(s, c0)[0])
        root = add(float(s[0]), float(s[1]), float(s[2]), c0, 0.0, h0, -1, math.inf, at_goal,
                   k_root)
        best_g = {k_root: 0.0}
        closed: set = set()
        open_heap = [(h0, 0, root)]
        tie = 1
        best = root  # the generated state with the smallest h (APPROXIMATE's answer)
        expansions = 0
        found = -1
        stopped = ""
        batches = 0
        while open_heap:  # step 2
            if termination:
                stopped = termination.reason or "terminated"
                break
            _, _, n = heapq.heappop(open_heap)  # step 3: the lowest f
            if not valid(n):
                priced.pop(n, None)
                continue  # stale: this state was closed or reached more cheaply since
            if is_goal[n]:  # step 4
                found = n
                break
            closed.add(keys[n])
            termination.count()
            expansions += 1
            if n not in priced:
                # price n's children, and speculatively those of the next states on OPEN
                # (they are likely expanded soon; the order of expansion is unchanged)
                batch, held = [n], []
                while open_heap and len(batch) < self.price_batch:
                    e = heapq.heappop(open_heap)
                    held.append(e)
                    m = e[2]
                    if m not in priced and not is_goal[m] and valid(m) and m not in batch:
                        batch.append(m)
                for e in held:
                    heapq.heappush(open_heap, e)
                price(batch)
                batches += 1
            # step 5: children in neither list go on OPEN; on OPEN, a lower g replaces
            kids, kcrs, kl, cost, hk, kk, fin = priced.pop(n)
            g = gs[n]
            if fin is not None:
                kids = [*kids, goal.tolist()]
                kcrs = [*kcrs, fin[0]]
                cost = [*cost, fin[2]]
                hk = [*hk, 0.0]
                kk = [*kk, _GOAL]
            nk = len(kids)
            for i in range(nk):
                key = kk[i]
                if key in closed:
                    continue
                gk = g + cost[i]
                old = best_g.get(key)
                if old is not None and old <= gk:
                    continue
                best_g[key] = gk
                last = fin is not None and i == nk - 1
                kx, ky, kz = kids[i]
                m = add(kx, ky, kz, kcrs[i], gk, hk[i], n, fin[1] if last else kl[i], last,
                        key)
                if hk[i] < hs[best]:
                    best = m
                heapq.heappush(open_heap, (gk + hk[i], tie, m))
                tie += 1
        stats = {"expansions": expansions, "generated": len(px), "closed": len(closed),
                 "open": len(open_heap), "edges_evaluated": model.evaluated,
                 "pricing_batches": batches,
                 "elapsed_s": wall_s() - t0, "stopped": stopped}

        def route_to(n):
            ids = []
            while n >= 0:
                ids.append(n)
                n = parent[n]
            ids.reverse()
            return np.array([[px[i], py[i], pz[i]] for i in ids])

        if found >= 0:
            stats["g"] = gs[found]
            return make_result(problem, self.name, PlannerStatus.EXACT, route_to(found), stats)
        if stopped:
            stats["g"] = gs[best]
            stats["h_best"] = hs[best]
            return make_result(problem, self.name, PlannerStatus.APPROXIMATE, route_to(best),
                               stats, message=f"stopped ({stopped}): the state nearest the "
                               f"goal by h, {hs[best]:.2f} from it")
        return make_result(problem, self.name, PlannerStatus.INFEASIBLE,
                           problem.start_km[None, :], stats, cost=float("inf"),
                           message="OPEN emptied: no route in the SAS search space")
