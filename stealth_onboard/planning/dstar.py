"""Stentz's original D* (1994) on a 3D grid of the region: the paper's D-Star baseline.

A. Stentz, "Optimal and Efficient Path Planning for Partially-Known Environments", ICRA 1994;
the paper's section IV.B, eq. 14 and Tables 1-2. Every state X has a tag t(X) (NEW, OPEN,
CLOSED), a path cost h(X) to the goal, a key k(X) (the minimum of h(X) since X was last put on
OPEN) and a back-pointer b(X). The search runs backward from the goal. PROCESS-STATE is
Stentz's full function (the paper's Table 1 is an abbreviated transcription of it: its lines
8-17 merge Stentz's L8-L25; the full version is what is implemented), MODIFY-COST is Table 2,
and ``replan`` is one pass of the move loop (Move_UAV): the new threat picture's changed arc
costs go to MODIFY-COST, then PROCESS-STATE runs until k_min >= h(start).

Notation (as in Stentz): c(X, Y) is the cost of the arc from Y to X, so a state Y whose
back-pointer is X has h(Y) = h(X) + c(X, Y). Here c(X, Y) = ``CostModel.edges`` of the grid
edge Y -> X flown on the edge's own course (course_in = that course: the grid has no heading
state, so no turn term enters a cost -- the baseline's limitation, see docs/baselines.md).

Grid: nodes every ``res_xy_km`` (at most) in x and y and ``res_z_km`` in z over the region,
the spacings adjusted so the region's bounds are nodes. Arcs: to the 8 (``horizontal=8``) or
16 (``horizontal=16``: adds the knight moves) horizontal neighbours, each on the same level or
one level up or down; pure vertical arcs are left out (pitch 90 degrees, unflyable, and the
shared cost model prices horizontal length only, so they would be free) and so is any arc
steeper than the pitch limit. With the defaults this is the 26-neighbourhood minus its two
vertical neighbours: 24 arcs per interior node.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..clock import wall_s
from .base import invalid_result, make_result
from .cost import CostModel
from .options import OptionError, boolean, check_fields, number, option, options_from
from .problem import PlanningProblem
from .result import PlannerStatus, PlanResult
from .termination import Never, Termination

NEW, OPEN, CLOSED = 0, 1, 2
_NO_STATE = -1

_DIRS_8 = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
_DIRS_16 = (*_DIRS_8, (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1))


class Grid:
    """The lattice of a region: node coordinates, arc offsets and the neighbour table."""

    def __init__(self, region, res_xy_km: float, res_z_km: float, horizontal: int,
                 max_pitch_rad: float):
        lo, hi = region.lo.astype(float), region.hi.astype(float)
        span = hi - lo
        res = np.array([res_xy_km, res_xy_km, res_z_km], dtype=float)
        n = np.maximum(np.ceil(span / res - 1e-9).astype(int) + 1, 1)
        step = np.where(n > 1, span / np.maximum(n - 1, 1), res)
        self.lo, self.hi, self.shape, self.step = lo, hi, tuple(int(v) for v in n), step
        nx, ny, nz = self.shape
        self.n = nx * ny * nz
        ii, jj, ll = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
        # node index = (l * ny + j) * nx + i
        order = np.argsort(((ll * ny + jj) * nx + ii).ravel())
        self.ijl = np.column_stack([ii.ravel(), jj.ravel(), ll.ravel()])[order]
        self.xyz = lo + self.ijl * step
        dirs = {8: _DIRS_8, 16: _DIRS_16}.get(horizontal)
        if dirs is None:
            raise ValueError(f"horizontal must be 8 or 16, got {horizontal!r}")
        offs = []
        for di, dj in dirs:
            for dl in (0, 1, -1):
                if nz == 1 and dl != 0:
                    continue
                horiz = np.hypot(di * step[0], dj * step[1])
                if np.arctan2(abs(dl) * step[2], horiz) <= max_pitch_rad + 1e-12:
                    offs.append((di, dj, dl))
        self.offsets = np.array(offs, dtype=int).reshape(-1, 3)
        self.d = len(self.offsets)
        key = {tuple(o): k for k, o in enumerate(offs)}
        self.opposite = np.array([key[(-a, -b, -c)] for a, b, c in offs], dtype=int)
        tgt = self.ijl[:, None, :] + self.offsets[None, :, :]  # (N, D, 3)
        ok = np.all((tgt >= 0) & (tgt < np.array(self.shape)), axis=2)
        idx = (tgt[..., 2] * ny + tgt[..., 1]) * nx + tgt[..., 0]
        self.nbr = np.where(ok, idx, _NO_STATE)  # (N, D)

    def nearest(self, xyz_km) -> int:
        ijl = np.rint((np.asarray(xyz_km, float) - self.lo) / self.step).astype(int)
        ijl = np.clip(ijl, 0, np.array(self.shape) - 1)
        nx, ny, _ = self.shape
        return int((ijl[2] * ny + ijl[1]) * nx + ijl[0])

    def arcs(self):
        """Every arc as (tail node, offset index, head node), arrays of shape (A,)."""
        x, d = np.nonzero(self.nbr >= 0)
        return x, d, self.nbr[x, d]


def simplify_collinear(xyz, tol: float = 1e-9) -> np.ndarray:
    """The polyline without its interior points that lie on a straight run (3D)."""
    p = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if len(p) < 3:
        return p.copy()
    d = np.diff(p, axis=0)
    u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    same = np.linalg.norm(np.cross(u[:-1], u[1:]), axis=1) < tol
    same &= np.einsum("ij,ij->i", u[:-1], u[1:]) > 0
    keep = np.concatenate([[True], ~same, [True]])
    return p[keep]


@dataclass(frozen=True, slots=True)
class DStarOptions:
    """D*'s options, typed and checked field by field (:mod:`.options`); the :class:`DStar`
    docstring says what each does."""

    res_xy_km: float = option(1.0, number(above=0.0))
    res_z_km: float = option(0.5, number(above=0.0))
    horizontal: int = option(8, number(min=8, max=16, integer=True))
    simplify: bool = option(True, boolean)
    chunk_edges: int = option(2000, number(min=1, integer=True))
    cost_change_rtol: float = option(0.0, number(min=0.0))

    def __post_init__(self):
        check_fields(self)
        if self.horizontal not in (8, 16):
            raise OptionError("horizontal", "8 or 16", self.horizontal)


class DStar:
    """The paper's D-Star baseline: Stentz's original D* on a 3D grid of the region.

    Options: ``res_xy_km`` (1.0) and ``res_z_km`` (0.5) grid spacings (upper bounds),
    ``horizontal`` 8 or 16 horizontal arc directions, ``simplify`` (True) drops collinear grid
    points from the returned route (the raw back-pointer chain is in ``stats['raw_route_km']``),
    ``chunk_edges`` arcs per ``CostModel.edges`` call when pricing a picture, and
    ``cost_change_rtol`` (0.0: exact) -- an arc counts as changed (gets its new cost and goes
    to MODIFY-COST) only when its cost moved by more than this relative amount; the others keep
    their old cost, so the search stays consistent with the costs it holds.

    ``plan`` forgets everything and searches from scratch; ``replan`` keeps the states and
    repairs them (MODIFY-COST on the arcs whose cost changed, then PROCESS-STATE until the new
    start is settled). A ``replan`` with another goal, region, grid or pitch limit cannot be
    repaired and is a fresh search (``stats['fresh']``).
    """

    name = "dstar"

    def __init__(self, options: DStarOptions | None = None, **overrides):
        o = options_from(DStarOptions() if options is None else options, overrides)
        self.options = o
        self.res_xy_km = o.res_xy_km
        self.res_z_km = o.res_z_km
        self.horizontal = o.horizontal
        self.simplify = o.simplify
        self.chunk_edges = o.chunk_edges
        self.cost_change_rtol = o.cost_change_rtol
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the grid, the costs and every state."""
        self.grid: Grid | None = None
        self._grid_key = None
        self._picture_key = None
        self._problem: PlanningProblem | None = None
        self._cost = None  # (N, D) cost of arc node -> nbr[node, d]; inf where no arc
        self._pending = None  # a picture being priced: (key, problem, array, next arc)
        self.goal = _NO_STATE
        self.total_expansions = 0

    def _grid_key_of(self, problem: PlanningProblem):
        return (tuple(problem.region.lo), tuple(problem.region.hi), tuple(problem.goal_km),
                self.res_xy_km, self.res_z_km, self.horizontal, problem.limits.max_pitch_deg)

    @staticmethod
    def _picture_key_of(problem: PlanningProblem):
        return (id(problem.net), problem.active.tobytes(), problem.weights, problem.limits,
                problem.picture_id)

    def _init_grid(self, problem: PlanningProblem) -> None:
        self.grid = g = Grid(problem.region, self.res_xy_km, self.res_z_km, self.horizontal,
                             np.deg2rad(problem.limits.max_pitch_deg))
        self._grid_key = self._grid_key_of(problem)
        self._nbr = g.nbr.ravel().tolist()
        self._arc_x, self._arc_d, self._arc_y = g.arcs()
        n = g.n
        self.t = [NEW] * n
        self.h = [float("inf")] * n
        self.k = [float("inf")] * n
        self.b = [_NO_STATE] * n
        self.open: list[tuple[float, int]] = []
        self.goal = g.nearest(problem.goal_km)
        self._cost = None
        self._picture_key = None
        self._pending = None

    # -------------------------------------------------------- arc costs (C)
    def _price(self, problem: PlanningProblem, termination: Termination) -> bool:
        """Price every arc of the grid for ``problem``'s picture, resumably. True when done."""
        key = self._picture_key_of(problem)
        if self._pending is None or self._pending[0] != key:
            self._pending = [key, problem, np.full((self.grid.n, self.grid.d), np.inf), 0]
        _, _, arr, nxt = self._pending
        g = self.grid
        x, d, y = self._arc_x, self._arc_d, self._arc_y
        model = CostModel(problem)
        longest = float(np.hypot(*(np.abs(g.offsets[:, :2]) * g.step[:2]).T).max())
        n_samples = model.samples_for(longest)  # the same sample count on every arc
        while nxt < len(x):
            if termination:
                self._pending[3] = nxt
                return False
            sl = slice(nxt, nxt + self.chunk_edges)
            p0, p1 = g.xyz[x[sl]], g.xyz[y[sl]]
            course = np.arctan2(p1[:, 1] - p0[:, 1], p1[:, 0] - p0[:, 0])
            arr[x[sl], d[sl]] = model.edges(p0, p1, course, n_samples=n_samples).cost
            nxt = sl.stop
        self._pending[3] = nxt
        return True

    def _install_costs(self, new_cost: np.ndarray) -> tuple[int, int]:
        """Make ``new_cost`` the arc costs; MODIFY-COST on every arc that changed.

        Returns (arcs changed, states put on OPEN by MODIFY-COST)."""
        g = self.grid
        if self._cost is None:
            changed_x = np.empty(0, dtype=int)
            n_changed = 0
        else:
            old = self._cost
            with np.errstate(invalid="ignore"):
                diff = np.abs(new_cost - old) > self.cost_change_rtol * np.abs(old)
            diff &= g.nbr >= 0
            if self.cost_change_rtol > 0:  # an arc below the tolerance keeps its old cost
                new_cost = np.where(diff, new_cost, old)
            tails, ds = np.nonzero(diff)
            n_changed = len(tails)
            # Stentz's MODIFY-COST(X, Y, cval) for the arc Y -> X: c(X, Y) = cval; if X is
            # CLOSED, INSERT(X, h(X)). For the arc tail -> head, X is the head.
            changed_x = np.unique(g.nbr[tails, ds])
        self._cost = new_cost
        flat = new_cost.ravel()
        self._cout = flat.tolist()  # cost of X -> nbr[X, d] at X * D + d
        nbr = g.nbr
        cin = np.full_like(new_cost, np.inf)  # cost of nbr[X, d] -> X
        ok = nbr >= 0
        cin[ok] = new_cost[nbr[ok], np.broadcast_to(g.opposite, nbr.shape)[ok]]
        self._cin = cin.ravel().tolist()
        inserted = 0
        t, h = self.t, self.h
        for xs in changed_x.tolist():
            if t[xs] == CLOSED:  # Table 2, line 2
                self._insert(xs, h[xs])
                inserted += 1
        return n_changed, inserted

    # --------------------------------------------------------- OPEN list ops
    def _insert(self, x: int, h_new: float) -> None:
        """Stentz's INSERT(X, h_new): k(X) is the minimum h(X) has had since it went OPEN."""
        tx = self.t[x]
        if tx == NEW:
            kx = h_new
        elif tx == OPEN:
            kx = min(self.k[x], h_new)
        else:
            kx = min(self.h[x], h_new)
        if tx == OPEN and kx == self.k[x]:
            self.h[x] = h_new  # same key: the heap entry already there stays valid
            return
        self.k[x] = kx
        self.h[x] = h_new
        self.t[x] = OPEN
        heapq.heappush(self.open, (kx, x))

    def _clean_top(self) -> None:
        """Drop stale heap entries (lazy deletion): the top is then MIN-STATE, or empty."""
        op, t, k = self.open, self.t, self.k
        while op and (t[op[0][1]] != OPEN or k[op[0][1]] != op[0][0]):
            heapq.heappop(op)

    def get_kmin(self) -> float:
        """GET-KMIN: the smallest key on OPEN, -1 when OPEN is empty."""
        self._clean_top()
        return self.open[0][0] if self.open else -1.0

    def process_state(self) -> float:
        """Stentz's PROCESS-STATE (the paper's Table 1). Returns GET-KMIN, -1 when OPEN empties.
        """
        self._clean_top()
        if not self.open:  # L1-L2
            return -1.0
        k_old, x = heapq.heappop(self.open)  # L3: k_old = GET-KMIN; DELETE(X)
        t, h, b, nbr, cout, cin = self.t, self.h, self.b, self._nbr, self._cout, self._cin
        t[x] = CLOSED
        hx = h[x]
        base = x * self.grid.d
        rng = range(base, base + self.grid.d)
        if k_old < hx:  # L4: a RAISE state: try to lower h(X) through a settled neighbour
            for a in rng:  # L5
                y = nbr[a]
                if y < 0:
                    continue
                hy = h[y]
                c_yx = cout[a]  # c(Y, X): the arc X -> Y
                if hy <= k_old and hx > hy + c_yx:  # L6
                    b[x] = y  # L7
                    hx = hy + c_yx
            h[x] = hx
        if k_old == hx:  # L8: a LOWER state: pass the (optimal) cost on
            for a in rng:  # L9
                y = nbr[a]
                if y < 0:
                    continue
                hn = hx + cin[a]  # h(X) + c(X, Y): the arc Y -> X
                if (t[y] == NEW or (b[y] == x and h[y] != hn)  # L10-L11
                        or (b[y] != x and h[y] > hn)):  # L12
                    b[y] = x  # L13
                    self._insert(y, hn)
        else:  # L14: still RAISE: pass the raise on, or queue a better neighbour
            for a in rng:  # L15
                y = nbr[a]
                if y < 0:
                    continue
                hn = hx + cin[a]
                if t[y] == NEW or (b[y] == x and h[y] != hn):  # L16-L17
                    b[y] = x  # L18
                    self._insert(y, hn)
                elif b[y] != x and h[y] > hn:  # L20
                    self._insert(x, hx)  # L21
                elif (b[y] != x and hx > h[y] + cout[a] and t[y] == CLOSED  # L23
                      and h[y] > k_old):  # L24
                    self._insert(y, h[y])  # L25
        return self.get_kmin()  # L26

    def _settled(self, s: int) -> bool:
        kmin = self.get_kmin()
        return self.t[s] != NEW and (kmin < 0 or kmin >= self.h[s])

    def settle(self, s: int, termination: Termination | None = None) -> int:
        """PROCESS-STATE until state ``s`` is settled (k_min >= h(s), s not NEW), OPEN empties
        or ``termination`` says stop. Returns the number of PROCESS-STATE calls."""
        termination = Never() if termination is None else termination
        n = 0
        while not self._settled(s):  # Step 2 / the move loop's repair
            if termination or not self.open:  # stopped, or OPEN empty: NO-PATH
                break
            self.process_state()
            termination.count()
            n += 1
        return n

    def install_costs(self, new_cost) -> tuple[int, int]:
        """Make ``new_cost`` ((N, D): cost of the arc node -> ``grid.nbr[node, d]``) the arc
        costs, calling MODIFY-COST on each arc whose cost changed (the first call on a fresh
        search also puts the goal on OPEN). Returns (arcs changed, MODIFY-COST inserts)."""
        first = self._cost is None
        out = self._install_costs(np.asarray(new_cost, dtype=float))
        if first:
            self._insert(self.goal, 0.0)  # Step 1: h(G) = 0, G on OPEN
        return out

    def cost_matrix(self):
        """The arc costs as a scipy CSR matrix, entry [tail, head] (for checks)."""
        from scipy.sparse import csr_matrix

        x, d, y = self._arc_x, self._arc_d, self._arc_y
        return csr_matrix((self._cost[x, d], (x, y)), shape=(self.grid.n, self.grid.n))

    # --------------------------------------------------------------- search
    def plan(self, problem: PlanningProblem, termination: Termination | None = None
             ) -> PlanResult:
        """A fresh search: every state NEW, the goal on OPEN with h = 0."""
        self.reset()
        return self._run(problem, Never() if termination is None else termination, fresh=True)

    def replan(self, problem: PlanningProblem, termination: Termination | None = None
               ) -> PlanResult:
        """Repair the previous search for ``problem``'s start and threat picture."""
        fresh = self.grid is None or self._grid_key != self._grid_key_of(problem)
        if fresh:
            self.reset()
        return self._run(problem, Never() if termination is None else termination, fresh=fresh)

    def _run(self, problem: PlanningProblem, termination: Termination, fresh: bool
             ) -> PlanResult:
        t0 = wall_s()
        bad = problem.validate()
        if bad is not None:
            return invalid_result(problem, self.name, bad)
        if fresh:
            self._init_grid(problem)
        stats = {"fresh": fresh, "grid_shape": self.grid.shape, "grid_step_km":
                 tuple(float(s) for s in self.grid.step), "arcs_per_node": self.grid.d,
                 "expansions": 0, "arcs_changed": 0, "modify_cost_inserts": 0}
        key = self._picture_key_of(problem)
        priced = True
        if key != self._picture_key:
            priced = self._price(problem, termination)
            if priced:
                new_cost = self._pending[2]
                self._pending = None
                stats["arcs_changed"], stats["modify_cost_inserts"] = \
                    self.install_costs(new_cost)
                self._picture_key = key
                self._problem = problem
        stats["pricing_s"] = wall_s() - t0
        start = self.grid.nearest(problem.start_km)
        expansions = self.settle(start, termination) if priced else 0
        self.total_expansions += expansions
        stats["expansions"] = expansions
        stats["total_expansions"] = self.total_expansions
        stats["open_size"] = sum(1 for _, s in self.open if self.t[s] == OPEN)
        stats["elapsed_s"] = wall_s() - t0
        if not priced or self._cost is None:
            stats["stopped"] = termination.reason
            msg = "stopped while pricing the new threat picture"
            if self._cost is None:
                return make_result(problem, self.name, PlannerStatus.APPROXIMATE,
                                   problem.start_km[None, :], stats, message=msg)
            return self._result(problem, start, PlannerStatus.APPROXIMATE, stats, msg)
        if self._settled(start):
            return self._result(problem, start, PlannerStatus.EXACT, stats, "")
        if not self.open and self.t[start] == NEW:
            stats["stopped"] = ""
            return make_result(problem, self.name, PlannerStatus.INFEASIBLE,
                               problem.start_km[None, :], stats, cost=float("inf"),
                               message="NO-PATH: OPEN emptied before the start was reached")
        stats["stopped"] = termination.reason
        return self._result(problem, start, PlannerStatus.APPROXIMATE, stats,
                            f"stopped ({termination.reason}) before the start was settled")

    # ---------------------------------------------------------------- route
    def chain(self, s: int) -> list[int] | None:
        """The back-pointer chain from state ``s`` to the goal, or None if it does not reach it.
        """
        out = [s]
        seen = {s}
        b = self.b
        while out[-1] != self.goal:
            nxt = b[out[-1]]
            if nxt < 0 or nxt in seen:
                return None
            out.append(nxt)
            seen.add(nxt)
        return out

    def _result(self, problem, start: int, status, stats, message) -> PlanResult:
        g = self.grid
        states = self.chain(start) if self.t[start] != NEW else None
        unsearched = 0.0
        if states is None:
            # Stopped before the start was reached: the best known state by a lower bound on
            # the whole route (straight length to it + its h), joined by an unsearched leg.
            known = np.flatnonzero(np.array(self.t) != NEW)
            if known.size == 0:
                return make_result(problem, self.name, status, problem.start_km[None, :],
                                   stats, message=message)
            model = CostModel(problem)
            d = np.hypot(*(g.xyz[known, :2] - problem.start_km[:2]).T)
            f = model.w.length * d + np.array(self.h)[known]
            best = int(known[np.argmin(f)])
            states = self.chain(best) or [best]
            unsearched = float(d[np.argmin(f)])
        stats["unsearched_leg_km"] = unsearched
        stats["h_start"] = float(self.h[start]) if self.t[start] != NEW else float("inf")
        raw = g.xyz[states]
        pts = [problem.start_km[None, :]]
        pts.append(raw[1:] if np.allclose(raw[0], problem.start_km, atol=1e-9) else raw)
        if not np.allclose(pts[-1][-1], problem.goal_km, atol=1e-9):
            pts.append(problem.goal_km[None, :])
        route = np.vstack(pts)
        stats["raw_route_km"] = route
        stats["grid_states"] = states
        if self.simplify:
            route = simplify_collinear(route)
        return make_result(problem, self.name, status, route, stats, message=message)
