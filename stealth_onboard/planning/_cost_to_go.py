"""A coarse backward Dijkstra over a grid of the eq. 18 threat cost field (private helper).

Used by the improved A* (``initial_h="grid"``) as a better-informed initial heuristic than the
straight-line bound: the cost to the goal of the cheapest 8/16-connected grid path, with each
grid edge priced by the same eq. 18 terms as :class:`CostModel.edges` (length, mean and peak
P_Net flown level on the edge's course, goal distance) but without turns. It is not a lower
bound (a grid path can be shorter than a flyable one or thread a gap a 3 km step cannot), which
the docs say. Computed once per threat picture and goal (the planner caches it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..clock import wall_s
from ..physics import kernel
from ..physics.turns import lead_km
from . import _cost_kernel


@dataclass(frozen=True)
class _LatticeGraph:
    """The snapped moves of one lattice geometry (see :meth:`LatticeCostToGo._graph`)."""

    tgt: np.ndarray  # (moves, nodes) target state, -1 off the region
    smp: np.ndarray  # (moves, nodes, 3) sample nodes
    mk2: np.ndarray  # per move: the course bin it ends on
    mkt: np.ndarray  # the course bin half-way through its turn
    m_left: np.ndarray  # a left turn (the left-wing-down table)
    m_in_turn: np.ndarray  # (moves, 3) which samples are in the turn
    indptr: np.ndarray  # moves grouped by target state (reverse_csr)
    move: np.ndarray
    node: np.ndarray
    src: np.ndarray
    free: np.ndarray  # the threat-free cost-to-go of every state

# 16-connected moves: the 8 king moves and the 8 knight moves (finer course resolution)
_MOVES = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1),
                   (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)])


class GridCostToGo:
    """Cost-to-goal on an (nx, ny) grid at the goal's altitude, bilinearly interpolated."""

    def __init__(self, problem, cell_km: float = 1.0, max_cells: int = 64,
                 connectivity: int = 16):
        region, w = problem.region, problem.weights
        lo, hi = region.lo, region.hi
        ext = max(hi[0] - lo[0], hi[1] - lo[1])
        cell = max(cell_km, ext / max_cells)
        nx = max(int(np.ceil((hi[0] - lo[0]) / cell - 1e-9)), 1) + 1
        ny = max(int(np.ceil((hi[1] - lo[1]) / cell - 1e-9)), 1) + 1
        xs = np.linspace(lo[0], hi[0], nx)
        ys = np.linspace(lo[1], hi[1], ny)
        self.lo = lo[:2].copy()
        self.dx = (xs[1] - xs[0]) if nx > 1 else 1.0
        self.dy = (ys[1] - ys[0]) if ny > 1 else 1.0
        self.nx, self.ny = nx, ny
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        z = float(np.clip(problem.goal_km[2], lo[2], hi[2]))
        nodes = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
        moves = _MOVES[:connectivity]
        courses = np.arctan2(moves[:, 1] * self.dy, moves[:, 0] * self.dx)
        n, m = len(nodes), len(moves)
        # P_Net at every node flown level on every move's course: (m, n)
        pts = np.broadcast_to(nodes, (m, n, 3)).reshape(-1, 3)
        p = problem.p_net(pts, np.repeat(courses, n), np.zeros(m * n)).reshape(m, n)
        ix, iy = np.divmod(np.arange(n), ny)
        rows, cols, vals = [], [], []
        for k, (mx, my) in enumerate(moves):
            jx, jy = ix + mx, iy + my
            ok = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
            u = np.flatnonzero(ok)
            v = jx[ok] * ny + jy[ok]
            length = float(np.hypot(mx * self.dx, my * self.dy))
            pu, pv = p[k, u], p[k, v]
            p_mean, p_max = 0.5 * (pu + pv), np.maximum(pu, pv)
            b1 = np.sum((nodes[v] - problem.goal_km) ** 2, axis=1)
            steps = length / w.l_ref_km
            cost = (w.length * length
                    + steps * (w.goal_distance * b1 + w.threat * p_mean
                               + w.peak * np.maximum(p_max - w.p_limit, 0.0)))
            rows.append(u)
            cols.append(v)
            vals.append(cost)
        graph = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(n, n))
        # cost-to-go: distances from the goal on the reversed graph
        gxi = int(np.clip(np.rint((problem.goal_km[0] - lo[0]) / self.dx), 0, nx - 1))
        gyi = int(np.clip(np.rint((problem.goal_km[1] - lo[1]) / self.dy), 0, ny - 1))
        dist = dijkstra(graph.T.tocsr(), directed=True, indices=gxi * ny + gyi)
        # from the goal's grid node to the goal itself: its straight distance
        off = float(np.hypot(*(nodes[gxi * ny + gyi, :2] - problem.goal_km[:2])))
        self.values = (dist + w.length * off).reshape(nx, ny)
        self.values[~np.isfinite(self.values)] = 1e12

    def __call__(self, xyz_km) -> np.ndarray:
        """Bilinear interpolation of the grid cost-to-go at points (P, 3)."""
        p = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
        fx = np.clip((p[:, 0] - self.lo[0]) / self.dx, 0.0, self.nx - 1.0)
        fy = np.clip((p[:, 1] - self.lo[1]) / self.dy, 0.0, self.ny - 1.0)
        x0 = np.minimum(fx.astype(int), max(self.nx - 2, 0))
        y0 = np.minimum(fy.astype(int), max(self.ny - 2, 0))
        tx, ty = fx - x0, fy - y0
        x1 = np.minimum(x0 + 1, self.nx - 1)
        y1 = np.minimum(y0 + 1, self.ny - 1)
        v = self.values
        return ((1 - tx) * (1 - ty) * v[x0, y0] + tx * (1 - ty) * v[x1, y0]
                + (1 - tx) * ty * v[x0, y1] + tx * ty * v[x1, y1])


class LatticeCostToGo:
    """Cost-to-goal over a (x, y, course) lattice: a backward Dijkstra whose moves are the
    planner's own steps (length ``step_km``, turns of ``turns`` rad from course bins centred on
    ``ref_course`` + k 2 pi / n_bins), endpoints snapped to the nearest grid node.

    Each move is priced with eq. 18's length, mean-P and peak-P terms from tables of P_Net at
    the grid nodes flown level and banked at the roll limit on every course bin (three samples
    per move; the first lead = r_min tan(turn / 2) of a move is flown banked), so the field
    knows that a broadside leg or a turn near the radars is expensive. A state within
    ``goal_reach_km`` of the goal ends with a straight leg priced by length. Not a lower bound.

    A bin's table entry is the highest P_Net over ``course_samples`` courses per bin spacing
    across the bin (its centre and, for an even count, both edges: 4 gives 5 courses 7.5 deg
    apart over a 30 deg bin); 1 prices the centre only. The search's moves are not on the
    bin centres and it looks h up by the nearest bin, while near a radar P_Net moves by about
    0.05 per degree of aspect: priced at the centre, a bin whose centre happens to be nose-on
    is a cheap corridor no move can hold, and the trials wander around it (docs/planners.md,
    "The field's course samples").

    P_Net is tabled at the goal's altitude and, with ``levels`` >= 2, at that many altitudes
    evenly across the region's band too (0 and 1: the goal's only); each node takes the
    lowest (the field is 2D: it assumes the vehicle flies each place at its best altitude,
    which the search's climbs can reach). At the goal's altitude alone, a field for a region
    whose ceiling is safer than the goal's altitude steered the search into the corridor that
    was best at that altitude:
    from a takeover at 2 km the improved A* chose a route peaking at 0.79 after refinement,
    while the corridor it found from 2.5 or 3 km peaked at 0.36-0.43. When every active radar
    is at or below the lowest of these altitudes, P_Net falls with altitude everywhere and only
    the highest is tabled (the same envelope, a third of the P_Net work).

    ``values`` is the *threat excess*: the lattice cost-to-go minus the same lattice's
    threat-free cost-to-go (a second Dijkstra on the same moves priced by length only). The
    planner adds it to the straight-line bound, so snapping errors of the lattice cancel and in
    threat-free space h is exactly the admissible heuristic.

    ``pd_cache``: a :class:`.pd_cache.PdCache` that keeps the tables' P_D per radar, so the
    field of a picture with a pop-up computes only the new radar's column and the fusion.
    """

    def __init__(self, problem, step_km: float, turns, ref_course: float, n_bins: int = 12,
                 cell_km: float = 1.0, max_cells: int = 48, goal_reach_km: float = 1.5,
                 levels: int = 0, pd_cache=None, graph_cache: dict | None = None,
                 backend: str | None = None, course_samples: int = 1):
        t_build = wall_s()
        region, lim = problem.region, problem.limits
        lo, hi = region.lo, region.hi
        ext = max(hi[0] - lo[0], hi[1] - lo[1])
        cell = max(cell_km, ext / max_cells)
        nx = max(int(np.ceil((hi[0] - lo[0]) / cell - 1e-9)), 1) + 1
        ny = max(int(np.ceil((hi[1] - lo[1]) / cell - 1e-9)), 1) + 1
        xs, ys = np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny)
        self.lo = lo[:2].copy()
        self.dx = (xs[1] - xs[0]) if nx > 1 else 1.0
        self.dy = (ys[1] - ys[0]) if ny > 1 else 1.0
        self.nx, self.ny, self.nb = nx, ny, n_bins
        self.bin = 2 * np.pi / n_bins
        self.ref = ref_course
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        n = gx.size
        z = float(np.clip(problem.goal_km[2], lo[2], hi[2]))
        nodes = np.column_stack([gx.ravel(), gy.ravel(), np.full(n, z)])
        courses = ref_course + self.bin * np.arange(n_bins)
        # the tabled courses: n_sub per bin spacing; each bin takes the highest P_Net of the
        # fine courses within half a bin of its centre (its window), 1: the centre alone
        n_sub = int(course_samples)
        if n_sub < 1:
            raise ValueError(f"course_samples must be at least 1, got {course_samples!r}")
        n_fine = n_bins * n_sub
        fine = ref_course + (self.bin / n_sub) * np.arange(n_fine)
        half = n_sub // 2
        window = (n_sub * np.arange(n_bins)[:, None] + np.arange(-half, half + 1)) % n_fine
        bank = lim.max_roll_rad
        self.altitudes = np.unique(np.concatenate(
            [[z], np.linspace(lo[2], hi[2], levels) if levels >= 2 else []]))
        level = left = right = None
        tabled = self.altitudes
        z_radar = [st.z_km for st, on in zip(problem.net.sites, problem.active, strict=True)
                   if on]
        if not z_radar or max(z_radar) <= tabled[0]:
            # every radar at or below the lowest altitude: P_Net falls with altitude at every
            # node and course (only the range depends on it, eq. 1-2 and 7; P_Net rises with
            # each P_D), so the envelope is the highest altitude's table
            tabled = tabled[-1:]
        self.tabled = tabled  # the altitudes whose P_Net was tabled
        for alt in tabled:  # the lower envelope over the altitudes (see the docstring)
            at = nodes.copy()
            at[:, 2] = alt
            pts = np.broadcast_to(at, (n_fine, n, 3)).reshape(-1, 3)
            crs = np.repeat(fine, n)
            # level; left turn: left wing down; right. With a ``pd_cache`` (planning/
            # pd_cache.py) a new picture prices only its new radars' P_D at these nodes
            tables = [(problem.p_net(pts, crs, roll) if pd_cache is None else pd_cache.p_net(
                ("lattice", tuple(lo), tuple(hi), nx, ny, ref_course, n_bins, n_sub, alt,
                 roll), problem.net, problem.active, pts, crs, roll,
                problem.weights.popup_margin, problem.weights.popup_margin_cap)
                ).reshape(n_fine, n)[window].max(axis=1) for roll in (0.0, -bank, bank)]
            if level is None:
                level, left, right = tables
            else:
                level, left, right = (np.minimum(a, b) for a, b in
                                      zip((level, left, right), tables, strict=True))
        self.tables = (level, left, right)  # (n_bins, nodes) P_Net: level, left, right bank
        # the point-radar pairs its tables cost priced whole (a P_D cache may price fewer)
        self.pairs = 3 * n_fine * n * len(tabled) * int(np.count_nonzero(problem.active))
        turn_bins = np.rint(np.asarray(turns, dtype=float) / self.bin).astype(int)
        d_goal = np.hypot(nodes[:, 0] - problem.goal_km[0], nodes[:, 1] - problem.goal_km[1])
        near = np.flatnonzero(d_goal <= max(goal_reach_km, 0.75 * max(self.dx, self.dy)))
        args = (problem, nodes, courses, turn_bins, step_km, (level, left, right), d_goal, near)
        if kernel.backend(backend) == "numba":
            full, free = self._search_compiled(*args, graph_cache)
        else:
            full, free = self._search_numpy(*args)
        with np.errstate(invalid="ignore"):
            excess = np.where(np.isfinite(full) & np.isfinite(free), full - free, 1e12)
        self.values = np.maximum(excess, 0.0).reshape(nx, ny, n_bins)
        self.build_s = wall_s() - t_build  # wall time of this construction

    def _search_numpy(self, problem, nodes, courses, turn_bins, step_km, tables, d_goal, near):
        """The moves' eq. 18 costs and the two backward Dijkstras (threat and length only) on
        scipy's sparse graphs: the reference of :meth:`_search_compiled`."""
        w, lo, hi = problem.weights, problem.region.lo, problem.region.hi
        level, left, right = tables
        n_bins, nx, ny = self.nb, self.nx, self.ny
        r_min = problem.limits.min_turn_radius_km
        rows, cols, vals, lens = [], [], [], []
        f = np.array([1 / 6, 1 / 2, 5 / 6])
        for k in range(n_bins):
            for tb in np.unique(turn_bins):
                k2 = (k + tb) % n_bins
                turn = tb * self.bin
                c = courses[k2]
                ex = nodes[:, 0] + step_km * np.cos(c)
                ey = nodes[:, 1] + step_km * np.sin(c)
                jx = np.rint((ex - lo[0]) / self.dx).astype(int)
                jy = np.rint((ey - lo[1]) / self.dy).astype(int)
                ok = ((ex >= lo[0] - 1e-9) & (ex <= hi[0] + 1e-9) & (ey >= lo[1] - 1e-9)
                      & (ey <= hi[1] + 1e-9))
                u = np.flatnonzero(ok)
                v = (jx[ok] * ny + jy[ok]) * n_bins + k2
                lead = lead_km(r_min, turn)
                # samples along the move: nearest node of each sample point
                sx = nodes[u, 0][:, None] + f * step_km * np.cos(c)
                sy = nodes[u, 1][:, None] + f * step_km * np.sin(c)
                si = (np.clip(np.rint((sx - lo[0]) / self.dx), 0, nx - 1).astype(int) * ny
                      + np.clip(np.rint((sy - lo[1]) / self.dy), 0, ny - 1).astype(int))
                in_turn = f * step_km < lead
                banked = left if turn > 0 else right
                kt = (k + tb // 2) % n_bins if tb else k2  # course half-way through the turn
                p = np.where(in_turn, banked[kt, si], level[k2, si])
                p_mean, p_max = p.mean(axis=1), p.max(axis=1)
                b1 = np.sum((nodes[v // n_bins] - problem.goal_km) ** 2, axis=1)
                steps = step_km / w.l_ref_km
                cost = (w.length * step_km
                        + steps * (w.goal_distance * b1 + w.threat * p_mean
                                   + w.peak * np.maximum(p_max - w.p_limit, 0.0)))
                rows.append(u * n_bins + k)
                cols.append(v)
                vals.append(cost)
                lens.append(np.full(len(u), w.length * step_km))
        sink = len(nodes) * n_bins
        for k in range(n_bins):
            rows.append(near * n_bins + k)
            cols.append(np.full(len(near), sink))
            vals.append(w.length * d_goal[near] + 1e-6)
            lens.append(w.length * d_goal[near] + 1e-6)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        out = []
        for weights in (np.concatenate(vals), np.concatenate(lens)):
            graph = csr_matrix((weights, (cols, rows)), shape=(sink + 1, sink + 1))  # reversed
            out.append(dijkstra(graph, directed=True, indices=sink)[:sink])
        return out[0], out[1]

    def _search_compiled(self, problem, nodes, courses, turn_bins, step_km, tables, d_goal,
                         near, graph_cache):
        """:meth:`_search_numpy` compiled (planning/_cost_kernel.py): the moves snapped once
        per geometry (kept in ``graph_cache`` with the threat-free cost-to-go, which a new
        picture does not change), then the moves priced from the tables and one backward
        Dijkstra. Equal to the reference (same sums, same graph; tests/planning/
        test_cost_kernel.py)."""
        w, lo, hi = problem.weights, problem.region.lo, problem.region.hi
        nb, n = self.nb, len(nodes)
        near_w = w.length * d_goal[near] + 1e-6
        key = (tuple(lo), tuple(hi), self.nx, self.ny, nb, self.ref, step_km,
               tuple(turn_bins.tolist()), float(nodes[0, 2]), tuple(problem.goal_km),
               near.tobytes(), w.length, problem.limits.min_turn_radius_km)
        graph = None if graph_cache is None else graph_cache.get(key)
        if graph is None:
            graph = self._graph(problem, nodes, courses, turn_bins, step_km, near, near_w)
            if graph_cache is not None:
                if len(graph_cache) >= 2:
                    graph_cache.pop(next(iter(graph_cache)))
                graph_cache[key] = graph
        level, left, right = (np.ascontiguousarray(t) for t in tables)
        b1 = np.sum((nodes - problem.goal_km) ** 2, axis=1)
        weights = _cost_kernel.lattice_weights(
            graph.move, graph.node, graph.smp, graph.mk2, graph.mkt, graph.m_left,
            graph.m_in_turn, level, left, right, b1, graph.tgt, w.length * step_km,
            step_km / w.l_ref_km, float(w.goal_distance), float(w.threat), float(w.peak),
            float(w.p_limit))
        full = _cost_kernel.backward_dijkstra(graph.indptr, graph.src, nb, weights, near,
                                              near_w, n * nb)
        return full, graph.free

    def _graph(self, problem, nodes, courses, turn_bins, step_km, near, near_w):
        """The lattice's moves snapped to nodes (as :meth:`_search_numpy` snaps them), grouped
        by target, and the threat-free cost-to-go over them."""
        r_min = problem.limits.min_turn_radius_km
        lo, hi = problem.region.lo, problem.region.hi
        nb = self.nb
        f = np.array([1 / 6, 1 / 2, 5 / 6])
        mk, mk2, mkt, m_left, m_in = [], [], [], [], []
        ex_off, ey_off, sx_off, sy_off = [], [], [], []
        for k in range(nb):
            for tb in np.unique(turn_bins):
                k2 = (k + tb) % nb
                turn = tb * self.bin
                c = courses[k2]
                mk.append(k)
                mk2.append(k2)
                mkt.append((k + tb // 2) % nb if tb else k2)
                m_left.append(turn > 0)
                m_in.append(f * step_km < lead_km(r_min, turn))
                ex_off.append(step_km * np.cos(c))
                ey_off.append(step_km * np.sin(c))
                sx_off.append(f * step_km * np.cos(c))
                sy_off.append(f * step_km * np.sin(c))
        ints = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
        mk, mk2, mkt = ints(mk), ints(mk2), ints(mkt)
        tgt, smp = _cost_kernel.lattice_moves(
            np.ascontiguousarray(nodes[:, 0]), np.ascontiguousarray(nodes[:, 1]), float(lo[0]),
            float(lo[1]), float(hi[0]), float(hi[1]), float(self.dx), float(self.dy),
            self.nx, self.ny, nb, mk, mk2, np.asarray(ex_off, float), np.asarray(ey_off, float),
            np.asarray(sx_off, float), np.asarray(sy_off, float))
        n_states = len(nodes) * nb
        indptr, move, node, src = _cost_kernel.reverse_csr(tgt, mk, nb, n_states)
        free = _cost_kernel.backward_dijkstra(indptr, src, nb,
                                              np.full(len(move), problem.weights.length
                                                      * step_km), near, near_w, n_states)
        return _LatticeGraph(tgt, smp, mk2, mkt, np.asarray(m_left, dtype=np.bool_),
                             np.asarray(m_in, dtype=np.bool_), indptr, move, node, src, free)

    def __call__(self, xyz_km, course_rad) -> np.ndarray:
        """Cost-to-go at states: bilinear in position, nearest course bin."""
        p = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
        rel = np.mod(np.asarray(course_rad, dtype=float).reshape(-1) - self.ref + 0.5 * self.bin
                     + 1e-7, 2 * np.pi)  # a course on a bin edge: the upper bin, always
        kb = np.minimum((rel / self.bin).astype(int), self.nb - 1)
        fx = np.clip((p[:, 0] - self.lo[0]) / self.dx, 0.0, self.nx - 1.0)
        fy = np.clip((p[:, 1] - self.lo[1]) / self.dy, 0.0, self.ny - 1.0)
        x0 = np.minimum(fx.astype(int), max(self.nx - 2, 0))
        y0 = np.minimum(fy.astype(int), max(self.ny - 2, 0))
        tx, ty = fx - x0, fy - y0
        x1, y1 = np.minimum(x0 + 1, self.nx - 1), np.minimum(y0 + 1, self.ny - 1)
        v = self.values
        return ((1 - tx) * (1 - ty) * v[x0, y0, kb] + tx * (1 - ty) * v[x1, y0, kb]
                + (1 - tx) * ty * v[x0, y1, kb] + tx * ty * v[x1, y1, kb])
