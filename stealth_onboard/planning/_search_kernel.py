"""The improved A*'s look-ahead and edge cache, compiled (numba).

With the cost model and the detection kernel compiled, a scenario 3 replan spent most of its
time in the look-ahead's numpy bookkeeping: per depth some hundred small array operations
(the control expansion, the turn, climb and region checks, the closure onto the goal, the
edge cache's keys and dict). Here one compiled call per look-ahead depth
(:func:`_depth`) does all of it for the frontier: the closure legs, the expansion of every
control, the pricing of the edges not in the cache (:func:`_price`: the cost model's
``edge_samples`` and ``edge_reduce`` around the detection kernel's P_Net, called in the same
compiled code), h (``_cost_kernel.state_h``) and the choice and learning bookkeeping. The
beam's selection stays ``np.argpartition`` between depths, so the frontier comes out in the
same order as in numpy and ties are broken alike.

The edge cache (:class:`EdgeTable`) is an open-addressing hash table of the same keys as the
numpy form's dict (start, course in and end of an edge rounded to 1e-7, and its sample
count), looked up before and filled (later entries overwrite) after each batch is priced, as
the dict is. The numpy form in ``improved_astar.py`` stays the reference:
tests/planning/test_search_kernel.py holds the two to the same choices and 1e-12 relative.
Used when the cost model is compiled, the initial h is the lattice and the net's RCS is one
the detection kernel computes (ellipsoid, constant), for every root but the start state (its
turn from the vehicle's course is priced by ``CostModel.start_edges``, in numpy).
"""

from __future__ import annotations

import math

import numpy as np

from ..physics import kernel, work
from ..physics.kernel import _chain_kernel, _njit, _njit_inline
from ..physics.turns import FIT_TOL_KM, STRAIGHT_ON_RAD, start_arc
from ..physics.turns import lead as _lead_py
from . import _cost_kernel
from . import cost as _cost
from ._lookahead import Lookahead
from ._lookahead import turn_ok as turn_ok_np

_lead = _njit_inline(_lead_py)

_GOAL = -2  # as improved_astar._GOAL: a sequence straight to the goal from the root
_EMPTY = -2  # key[0] of an empty slot (sample-count codes are -1 (default) or >= 1)
_NONE_GROUP = -1  # the sample-count code of the default count (n_samples None)
_KEY = 8  # sample-count code, then start (3), course in, end (3), each rounded to 1e-7


# --------------------------------------------------------------------------- the edge cache
@_njit_inline
def _slot(tk, key):
    """The slot of ``key`` (8,) in the table ``tk``: its own, or the empty one it would take."""
    h = 1469598103934665603
    for j in range(_KEY):
        h = (h ^ key[j]) * 1099511628211
    h ^= h >> 29
    mask = tk.shape[0] - 1
    s = h & mask
    while True:
        if tk[s, 0] == _EMPTY:
            return s
        same = True
        for j in range(_KEY):
            if tk[s, j] != key[j]:
                same = False
                break
        if same:
            return s
        s = (s + 1) & mask


@_njit
def _rehash(tk, tv, cap):
    nk = np.full((cap, _KEY), _EMPTY, dtype=np.int64)
    nv = np.empty((cap, 2))
    for s in range(tk.shape[0]):
        if tk[s, 0] != _EMPTY:
            d = _slot(nk, tk[s])
            nk[d] = tk[s]
            nv[d] = tv[s]
    return nk, nv


class EdgeTable:
    """The edge cache of one picture: keys (cap, 8) int64, values (cap, 2) (cost, p_max)."""

    __slots__ = ("count", "keys", "values")

    def __init__(self, cap: int = 16384):
        self.keys = np.full((cap, _KEY), _EMPTY, dtype=np.int64)
        self.values = np.empty((cap, 2))
        self.count = np.zeros(1, dtype=np.int64)

    def reserve(self, more: int) -> None:
        """Room for ``more`` new entries at a load of at most one half."""
        cap = self.keys.shape[0]
        need = 2 * (int(self.count[0]) + more)
        if need > cap:
            while cap < need:
                cap *= 2
            self.keys, self.values = _rehash(self.keys, self.values, cap)

    def clear(self) -> None:
        self.keys[:, 0] = _EMPTY
        self.count[0] = 0

    def __len__(self) -> int:
        return int(self.count[0])


# --------------------------------------------------------------------------- pricing
@_njit
def _price(p0, p1, c_in, group, k, tk, tv, tcount, r_min, bank, n_turn, wts, goal, rx, ry,
           rz, c1, n1, log_c2, c2k, act, k0s, margin, kind, rc, scans, cost, pmax, stats):
    """(cost, p_max) of E edges into ``cost``, ``pmax``: from the table where the key is
    there, else priced as ``CostModel.edges`` prices them (``k`` straight samples) and
    entered (a later duplicate in the batch overwrites an earlier one, as dict.update
    does). ``stats`` += (edges priced, P_Net points)."""
    e = p0.shape[0]
    keys = np.empty((e, _KEY), dtype=np.int64)
    miss = np.empty(e, dtype=np.int64)
    nm = 0
    for i in range(e):
        keys[i, 0] = group
        for j in range(3):
            keys[i, 1 + j] = np.int64(np.rint(p0[i, j] * 1e7))
            keys[i, 5 + j] = np.int64(np.rint(p1[i, j] * 1e7))
        keys[i, 4] = np.int64(np.rint(c_in[i] * 1e7))
        s = _slot(tk, keys[i])
        if tk[s, 0] == _EMPTY:
            miss[nm] = i
            nm += 1
        else:
            cost[i] = tv[s, 0]
            pmax[i] = tv[s, 1]
    if nm == 0:
        return
    q0, q1, qc = np.empty((nm, 3)), np.empty((nm, 3)), np.empty(nm)
    for a in range(nm):
        i = miss[a]
        for j in range(3):
            q0[a, j] = p0[i, j]
            q1[a, j] = p1[i, j]
        qc[a] = c_in[i]
    ns = n_turn + k
    pts, crs, rll, geo = np.empty((nm * ns, 3)), np.empty(nm * ns), np.empty(nm * ns), \
        np.empty((nm, 5))
    _cost_kernel.edge_samples(q0, q1, qc, r_min, bank, k, n_turn, pts, crs, rll, geo)
    pts_m = pts * 1000.0  # kernel.p_net's km -> m
    p = np.zeros(nm * ns)
    if rx.shape[0] > 0:
        _chain_kernel(pts_m, crs, rll, rx, ry, rz, c1, n1, log_c2, c2k, act, k0s, margin, kind,
                      rc, scans, p, np.empty((0, 0)), np.empty((0, 0)))
    mc, mm, mx = np.empty(nm), np.empty(nm), np.empty(nm)
    _cost_kernel.edge_reduce(p.reshape(nm, ns), geo, q1, goal, n_turn, wts[0], wts[1], wts[2],
                             wts[3], wts[4], wts[5], wts[6], wts[7], mc, mm, mx)
    for a in range(nm):
        i = miss[a]
        cost[i] = mc[a]
        pmax[i] = mx[a]
        s = _slot(tk, keys[i])
        if tk[s, 0] == _EMPTY:
            tcount[0] += 1
        tk[s] = keys[i]
        tv[s, 0] = mc[a]
        tv[s, 1] = mx[a]
    stats[0] += nm
    stats[1] += nm * ns


# --------------------------------------------------------------------------- one depth
@_njit_inline
def _fits(r_min, turn, leg_in, leg_out):
    """``turns.turn_fits`` of one turn."""
    half = min(leg_in, leg_out) / 2.0
    t = abs(turn)
    return t < STRAIGHT_ON_RAD or _lead(r_min, min(t, math.pi)) <= half + FIT_TOL_KM


@_njit_inline
def _turn_ok(turn_planned, turn_flown, leg_in, leg_out, r_min, phi_max):
    """``improved_astar._turn_ok`` of one waypoint."""
    tp = abs(_cost_kernel._wrap_pi(turn_planned))
    tf = abs(_cost_kernel._wrap_pi(turn_flown))
    return (max(tp, tf) <= phi_max and _fits(r_min, tp, leg_in, leg_out)
            and _fits(r_min, tf, leg_in, leg_out))


@_njit
def _depth(depth, horizon, F, first, turns, climbs, lengths, ctl, gp, wts, k_goal, spk, hp, hn,
           lv, hv, hlo, tk, tv, tcount, rx, ry, rz, c1, n1, log_c2, c2k, act, k0s, margin, kind,
           rc, scans, accf, acci, backed, root_ok, R):
    """One depth of ``ImprovedAStar._lookahead_once`` (a root other than the start state;
    edges priced from the course flown on arrival when ``gp[19]``, start_turn "flown")
    from the frontier ``F`` (n, 9: position, planned course, course flown on arrival, leg
    length in, J, peak, -) and its first moves: the closure legs, then every control's
    child. Updates the accumulators (``accf``: best f, its peak, min J + h; ``acci``: best
    first move, whether there is one, edges, edges priced, P_Net points; ``backed``; at depth
    1 the root's children ``root_ok`` and ``R`` (b, 7: position, course, flown course, leg,
    first edge's cost)). Returns (go on, children (nl, 9) as ``F`` with f in column 8, their
    first moves): the live children, for the next depth after the beam's selection; go on is
    False when the look-ahead ends here (nothing feasible, nothing live, or the last depth)."""
    gmax, r_min, phi_max, tan_beta, tan_glide = gp[0], gp[1], gp[2], gp[3], gp[4]
    w, kappa, thr, rate, bank = gp[5], gp[6], gp[7], gp[8], gp[9]
    price_flown = gp[19] != 0.0  # turns priced from the course flown on arrival
    n_turn = int(gp[20])  # cost.TURN_SAMPLES, passed in: a global would be frozen in the cache
    goal = gp[10:13]
    lo, hi = gp[13:16], gp[16:19]
    tol = 1e-6  # Region.contains
    n = F.shape[0]
    stats = acci[3:5]
    b = turns.shape[0]
    # --- closure: straight legs onto the goal from every frontier node
    gidx = np.empty(n, dtype=np.int64)
    ng = 0
    for i in range(n):
        gx, gy, gz = goal[0] - F[i, 0], goal[1] - F[i, 1], goal[2] - F[i, 2]
        dh = math.hypot(gx, gy)
        gc = math.atan2(gy, gx)
        if (dh > 1e-9 and dh <= gmax
                and _turn_ok(gc - F[i, 3], gc - F[i, 4], F[i, 5], dh, r_min, phi_max)
                and abs(gz) <= tan_beta * dh + 1e-9):
            gidx[ng] = i
            ng += 1
    if ng:
        g0, g1, gcs = np.empty((ng, 3)), np.empty((ng, 3)), np.empty(ng)
        for a in range(ng):
            i = gidx[a]
            for j in range(3):
                g0[a, j] = F[i, j]
                g1[a, j] = goal[j]
            gcs[a] = F[i, 4] if price_flown else F[i, 3]
        ec, ep = np.empty(ng), np.empty(ng)
        _price(g0, g1, gcs, _NONE_GROUP, k_goal, tk, tv, tcount, r_min, bank, n_turn,
               wts, goal, rx, ry, rz, c1, n1, log_c2, c2k, act, k0s, margin, kind, rc, scans, ec,
               ep, stats)
        acci[2] += ng
        for a in range(ng):
            i = gidx[a]
            tot = F[i, 6] + ec[a]
            pk = max(F[i, 7], ep[a])
            f = (1.0 - w) * (tot + kappa * max(pk - thr, 0.0) + rate * pk)
            fid = first[i] if depth > 1 else _GOAL
            if f < accf[0]:
                accf[0], accf[1] = f, pk
                acci[0], acci[1] = fid, 1
            accf[2] = min(accf[2], tot)
            bi = b if fid == _GOAL else fid
            backed[bi] = min(backed[bi], tot)
    # --- expand every control from every frontier node
    m = ctl.shape[0]
    cap = n * m
    Qb = np.empty((cap, 3))
    crb, llb, pab, cib = np.empty(cap), np.empty(cap), np.empty(cap, np.int64), \
        np.empty(cap, np.int64)
    no = 0
    lmax = 0.0
    for i in range(n):
        for a in range(m):
            c = ctl[a]
            tt, cc, L = turns[c], climbs[c], lengths[c]
            cr = F[i, 3] + tt
            z0 = F[i, 2]
            glide = min(max(goal[2] - z0, -L * tan_glide), L * tan_glide)
            z1 = z0 + glide + cc
            z1c = min(max(z1, lo[2]), hi[2])
            if cc != 0.0 and abs(z1c - (z0 + glide)) < 1e-9:
                continue  # a climb the band cancels: another control's duplicate
            dz = z1c - z0
            qx = F[i, 0] + L * math.cos(cr)
            qy = F[i, 1] + L * math.sin(cr)
            if not (qx >= lo[0] - tol and qy >= lo[1] - tol and z1c >= lo[2] - tol
                    and qx <= hi[0] + tol and qy <= hi[1] + tol and z1c <= hi[2] + tol):
                continue
            if not _turn_ok(tt, cr - F[i, 4], F[i, 5], L, r_min, phi_max):
                continue
            if not abs(dz) <= tan_beta * L + 1e-9:
                continue
            Qb[no, 0], Qb[no, 1], Qb[no, 2] = qx, qy, z1c
            crb[no], llb[no], pab[no], cib[no] = cr, L, i, c
            lmax = max(lmax, L)
            no += 1
    none = (np.empty((0, 9)), np.empty(0, np.int64))
    if no == 0:
        return False, none[0], none[1]
    Q, crs, ll, par, cid = Qb[:no], crb[:no], llb[:no], pab[:no], cib[:no]
    e0, ci = np.empty((no, 3)), np.empty(no)
    for a in range(no):
        i = par[a]
        for j in range(3):
            e0[a, j] = F[i, j]
        ci[a] = F[i, 4] if price_flown else F[i, 3]
    k = max(3, int(np.ceil(lmax * spk)))  # CostModel.samples_for
    ec, ep = np.empty(no), np.empty(no)
    _price(e0, Q, ci, k, k, tk, tv, tcount, r_min, bank, n_turn, wts, goal, rx, ry, rz,
           c1, n1, log_c2, c2k, act, k0s, margin, kind, rc, scans, ec, ep, stats)
    acci[2] += no
    Jc, Pc, Jf, fc = np.empty(no), np.empty(no), np.empty(no), np.empty(no, np.int64)
    for a in range(no):
        i = par[a]
        Jc[a] = F[i, 6] + ec[a]
        Pc[a] = max(F[i, 7], ep[a])
        Jf[a] = Jc[a] + kappa * max(Pc[a] - thr, 0.0) + rate * Pc[a]
        if depth == 1:
            c = cid[a]
            fc[a] = c
            root_ok[c] = True
            R[c, 0], R[c, 1], R[c, 2] = Q[a, 0], Q[a, 1], Q[a, 2]
            R[c, 3], R[c, 4], R[c, 5], R[c, 6] = crs[a], crs[a], ll[a], ec[a]
        else:
            fc[a] = first[i]
    hc = np.empty(no)
    _cost_kernel.state_h(Q, crs, goal, hp[0], hp[1], hp[2], hp[3], hp[4], hp[5], lv, hp[6],
                         hp[7], hp[8], hp[9], hp[10], hp[11], hv, hlo, hp[12], hp[13], hn[0],
                         hn[1], hn[2], hp[14], hp[15], hp[16], hc)
    nl = 0
    for a in range(no):
        if np.isfinite(hc[a]):
            nl += 1
    if depth == horizon or nl == 0:
        for a in range(no):
            if np.isfinite(hc[a]):
                tot = Jc[a] + hc[a]
                f = w * hc[a] + (1.0 - w) * Jf[a]
                if f < accf[0]:
                    accf[0], accf[1] = f, Pc[a]
                    acci[0], acci[1] = fc[a], 1
                accf[2] = min(accf[2], tot)
                backed[fc[a]] = min(backed[fc[a]], tot)
        return False, none[0], none[1]
    G, gf = np.empty((nl, 9)), np.empty(nl, np.int64)
    d = 0
    for a in range(no):
        if np.isfinite(hc[a]):
            G[d, 0], G[d, 1], G[d, 2] = Q[a, 0], Q[a, 1], Q[a, 2]
            G[d, 3], G[d, 4], G[d, 5], G[d, 6], G[d, 7] = crs[a], crs[a], ll[a], Jc[a], Pc[a]
            G[d, 8] = w * hc[a] + (1.0 - w) * Jf[a]
            gf[d] = fc[a]
            d += 1
    return True, G, gf


# --------------------------------------------------------------------------- the Python side
class _Context:
    """What every depth call of one picture passes: constants packed into arrays, the
    active radars as the detection kernel takes them, the edge table."""

    __slots__ = ("act", "c2k", "controls", "gp", "h_of", "hlo", "hn", "hp", "k0s", "k_goal",
                 "kind", "lv", "margin", "n_sites", "rc", "scans", "sites", "spk", "table", "wts")

    def __init__(self, planner):
        prob, model = planner._problem, planner._model
        lim, region, w = prob.limits, prob.region, prob.weights
        net = prob.net
        self.gp = np.concatenate([
            [planner.goal_leg_max_km, lim.min_turn_radius_km,
             math.radians(lim.max_heading_change_deg) + 1e-9,
             math.tan(math.radians(lim.max_pitch_deg)), math.tan(planner.glide),
             planner.omega, planner._peak_w, w.p_limit - planner.peak_margin, planner._peak_r,
             float(model.bank)], np.asarray(prob.goal_km, dtype=float), region.lo, region.hi,
            [1.0 if planner.start_turn == "flown" else 0.0, float(_cost.TURN_SAMPLES)]])
        self.wts = np.array([w.length, w.goal_distance, w.threat, w.peak, w.p_limit, w.control,
                             w.l_ref_km, model.speed], dtype=float)
        self.k_goal = int(model.samples_for(w.l_ref_km))
        self.spk = float(w.samples_per_km)
        sites, rcs = net._ksites, net._krcs
        act = np.asarray(prob.active, dtype=bool)
        if len(sites) and not act.all():
            sites = sites.active(act)
        self.sites = sites
        self.c2k = sites.c2k(rcs.scale)
        self.act = kernel._ALL_ON
        self.k0s = np.require(net._k0s, np.int64, ("C", "W"))
        self.margin = kernel._margin(w.popup_margin, w.popup_margin_cap)
        self.kind, self.rc, self.scans = rcs.kind, rcs.rc, int(net.scans)
        self.n_sites = len(net.sites)
        # the last picture's table, emptied (its megabyte is not allocated again per picture)
        table = getattr(planner, "_edge_table", None)
        if table is None:
            table = planner._edge_table = EdgeTable()
        table.clear()
        self.table = table
        self.controls: dict = {}  # step lengths -> planner._controls' arrays
        self.hp = self.hn = self.lv = self.hlo = self.h_of = None  # _h_arrays, of (field, table)


ENABLED = True
"""False: the look-ahead and edge cache in numpy (the reference; tests compare the two)."""


def usable(planner) -> bool:
    """Can the compiled look-ahead price this planner's problem? (The cost model compiled,
    the net's RCS one the detection kernel computes.)"""
    model = planner._model
    return (ENABLED and model is not None and model.compiled
            and getattr(planner._problem.net, "_krcs", None) is not None)


def _context(planner) -> _Context:
    """The picture's context, kept in the planner's edge cache (reset with it per problem)."""
    ctx = planner._edge_cache.get("compiled")
    if ctx is None:
        ctx = planner._edge_cache["compiled"] = _Context(planner)
    return ctx


def _account(planner, ctx, stats) -> None:
    """The counts ``NettedRadar.p_net`` and ``CostModel.edges`` keep, for the edges priced."""
    if stats[0]:
        planner._model.evaluated += int(stats[0])
        if ctx.n_sites:
            work.add(int(stats[1]) * ctx.n_sites)
        stats[:] = 0


def edges(planner, p0, p1, course_in, n_samples):
    """``ImprovedAStar._edges`` on the compiled table: (cost, p_max) arrays."""
    ctx = _context(planner)
    p0 = np.ascontiguousarray(p0, dtype=float).reshape(-1, 3)
    p1 = np.ascontiguousarray(p1, dtype=float).reshape(-1, 3)
    e = len(p0)
    c_in = np.array(np.broadcast_to(np.asarray(course_in, dtype=float).reshape(-1), (e,)))
    cost, pmax = np.empty(e), np.empty(e)
    ctx.table.reserve(e)
    k = ctx.k_goal if not n_samples else int(n_samples)
    group = _NONE_GROUP if n_samples is None else int(n_samples)
    stats = np.zeros(2, dtype=np.int64)
    s = ctx.sites
    _price(p0, p1, c_in, group, k, ctx.table.keys, ctx.table.values, ctx.table.count,
           float(ctx.gp[1]), float(ctx.gp[9]), int(ctx.gp[20]), ctx.wts, ctx.gp[10:13], s.rx,
           s.ry, s.rz, s.c1, s.n1, s.log_c2, ctx.c2k, ctx.act, ctx.k0s, ctx.margin, ctx.kind,
           ctx.rc, ctx.scans, cost, pmax, stats)
    _account(planner, ctx, stats)
    return cost, pmax


def _h_arrays(planner, bin_bias):
    """``ImprovedAStar._h_compiled``'s arguments but the learned values: scalars packed."""
    f, t, w, prob = planner._h_grid, planner.table, planner._problem.weights, planner._problem
    hp = np.array([prob.goal_radius_km, w.length, w.goal_distance, w.l_ref_km, w.l_ref_km,
                   planner.h_grid_weight, f.lo[0], f.lo[1], f.dx, f.dy, f.ref, f.bin, t.cell,
                   t.cell_z, t.bin, t.ref, bin_bias], dtype=float)
    hn = np.array([t.n[0], t.n[1], t.n[2]], dtype=np.int64)
    return hp, hn, f.values, np.ascontiguousarray(t.lo, dtype=float)


def _controls(planner, ctx, root, extra_km):
    """``planner._controls`` (kept per picture and step lengths), the level controls' indices,
    all controls' indices."""
    d = float(np.hypot(*(planner._problem.goal_km[:2] - root.pos[:2])))
    lengths = (planner.step_km, *extra_km)
    if planner.short_step_km is not None and d <= planner.short_step_within_km:
        lengths = (*lengths, float(planner.short_step_km))
    hit = ctx.controls.get(lengths)
    if hit is None:
        t, c, L = planner._controls(d, extra_km)
        t, c, L = (np.ascontiguousarray(x, dtype=float) for x in (t, c, L))
        hit = ctx.controls[lengths] = (t, c, L, np.flatnonzero(c == 0.0), np.arange(len(t)))
    return hit


def _start_depth(planner, root, horizon, turns, climbs, lengths, ctl, accf, acci, backed,
                 root_ok, R):
    """Depth 1 of ``ImprovedAStar._lookahead_once`` from the start state, in numpy as there
    (the vehicle turns from its course where it is: ``start_arc``, and with ``start_turn``
    "flown" the edges are ``CostModel.start_edges``); returns what :func:`_depth` does."""

    prob = planner._problem
    lim, region, goal = prob.limits, prob.region, prob.goal_km
    phi_max = math.radians(lim.max_heading_change_deg) + 1e-9
    tan_beta = math.tan(math.radians(lim.max_pitch_deg))
    r_min = lim.min_turn_radius_km
    w, kappa, rate = planner.omega, planner._peak_w, planner._peak_r
    thr = prob.weights.p_limit - planner.peak_margin
    b = len(turns)
    stop = (False, None, None)
    P = root.pos[None, :].astype(float)
    C = np.array([root.course])
    Cf = np.array([root.course if root.flown_course is None else root.flown_course])
    Lp = np.array([root.leg_km])
    flown_turn = planner.start_turn == "flown"
    # --- closure: the straight leg onto the goal, after the start turn
    g = goal[None, :] - P
    dh = np.hypot(g[:, 0], g[:, 1])
    gc = np.arctan2(g[:, 1], g[:, 0])
    gok = ((dh > 1e-9) & (dh <= planner.goal_leg_max_km)
           & turn_ok_np(gc - C, gc - Cf, Lp, dh, r_min, phi_max)
           & (np.abs(g[:, 2]) <= tan_beta * dh + 1e-9))
    if gok[0]:
        s_leg, _ = start_arc(P[0], C[0], gc[:1], dh[:1], r_min)
        gok[0] = s_leg[0] > 0 and abs(g[0, 2]) <= tan_beta * s_leg[0] + 1e-9
    if gok[0]:
        if flown_turn:
            e = planner._start_edges(P[0], float(C[0]), goal[None, :], gc[:1])
        else:
            e = planner._edges(P[:1], np.broadcast_to(goal, (1, 3)), C[:1], None)
        acci[2] += 1
        tot = 0.0 + e.cost
        pk = np.maximum(0.0, e.p_max)
        f = (1.0 - w) * (tot + kappa * np.maximum(pk - thr, 0.0) + rate * pk)
        if f[0] < accf[0]:
            accf[0], accf[1] = float(f[0]), float(pk[0])
            acci[0], acci[1] = _GOAL, 1
        accf[2] = min(accf[2], float(tot[0]))
        backed[b] = min(backed[b], tot[0])
    # --- every control from the start state
    tt, cc, ll = turns[ctl], climbs[ctl], lengths[ctl]
    crs = C[0] + tt
    z0 = P[0, 2]
    glide = np.clip(goal[2] - z0, -ll * math.tan(planner.glide), ll * math.tan(planner.glide))
    z1c = np.clip(z0 + glide + cc, region.lo[2], region.hi[2])
    dup = (cc != 0.0) & (np.abs(z1c - (z0 + glide)) < 1e-9)
    dz = z1c - z0
    Q = np.column_stack([P[0, 0] + ll * np.cos(crs), P[0, 1] + ll * np.sin(crs), z1c])
    ok = (region.contains(Q) & ~dup & turn_ok_np(tt, crs - Cf[0], Lp[0], ll, r_min, phi_max)
          & (np.abs(dz) <= tan_beta * ll + 1e-9))
    s_leg, c_t = start_arc(P[0], C[0], crs, ll, r_min)
    ok &= (s_leg > 0) & (np.abs(dz) <= tan_beta * np.maximum(s_leg, 0) + 1e-9)
    if not ok.any():
        return stop
    idx = np.flatnonzero(ok)
    Q, crs, ll, cid = Q[idx], crs[idx], ll[idx], ctl[idx]
    flown, room = c_t[idx], np.maximum(s_leg, 0.0)[idx]
    if flown_turn:
        e = planner._start_edges(P[0], float(C[0]), Q, crs)
    else:
        e = planner._edges(P[np.zeros(len(idx), dtype=np.int64)], Q, np.repeat(C, len(idx)),
                           planner._model.samples_for(float(ll.max())))
    ec = e.cost
    acci[2] += len(idx)
    Jc = 0.0 + ec
    Pc = np.maximum(0.0, e.p_max)
    Jf = Jc + kappa * np.maximum(Pc - thr, 0.0) + rate * Pc
    root_ok[cid] = True
    R[cid, :3], R[cid, 3], R[cid, 4], R[cid, 5], R[cid, 6] = Q, crs, flown, room, ec
    hc = planner._h(Q, crs)
    live = np.isfinite(hc)
    if horizon == 1 or not live.any():
        if live.any():
            tot = Jc[live] + hc[live]
            f = w * hc[live] + (1.0 - w) * Jf[live]
            k = int(np.argmin(f))
            if f[k] < accf[0]:
                accf[0], accf[1] = float(f[k]), float(Pc[live][k])
                acci[0], acci[1] = int(cid[live][k]), 1
            accf[2] = min(accf[2], float(tot.min()))
            np.minimum.at(backed, cid[live], tot)
        return stop
    G = np.column_stack([Q, crs, flown, room, Jc, Pc, w * hc + (1.0 - w) * Jf])[live]
    return True, G, cid[live].astype(np.int64)


def lookahead_once(planner, root, beam, horizon, extra_km, bin_bias):
    """``ImprovedAStar._lookahead_once``: the same (first move, min J + h, the root's children
    and their backed-up values, edges, peak, f), one compiled call per depth (the start
    state's first depth in numpy: :func:`_start_depth`). ``bin_bias``:
    ``improved_astar._BIN_BIAS``."""

    ctx = _context(planner)
    turns, climbs, lengths, level, every = _controls(planner, ctx, root, extra_km)
    b = len(turns)
    if ctx.h_of is None or ctx.h_of[0] is not planner._h_grid or ctx.h_of[1] is not planner.table:
        ctx.hp, ctx.hn, ctx.lv, ctx.hlo = _h_arrays(planner, bin_bias)
        ctx.h_of = (planner._h_grid, planner.table)
    accf = np.array([math.inf, 0.0, math.inf])  # best f, its peak, min J + h
    # best first move, whether there is one, edges, edges priced, P_Net points
    acci = np.zeros(5, dtype=np.int64)
    backed = np.full(b + 1, math.inf)
    root_ok = np.zeros(b, dtype=bool)
    R = np.zeros((b, 7))  # the root's children: position, course, flown course, leg, edge cost
    s, tab = ctx.sites, ctx.table
    d0, go = 1, True
    if math.isfinite(root.leg_km):
        F = np.empty((1, 9))
        F[0, :3] = root.pos
        F[0, 3] = root.course
        F[0, 4] = root.course if root.flown_course is None else root.flown_course
        F[0, 5], F[0, 6], F[0, 7], F[0, 8] = root.leg_km, 0.0, 0.0, 0.0
        first = np.full(1, -1, dtype=np.int64)
    else:  # the start state: its first depth in numpy
        go, F, first = _start_depth(planner, root, horizon, turns, climbs, lengths,
                                    every if planner.climb_depth >= 1 else level, accf, acci,
                                    backed, root_ok, R)
        d0 = 2
        if go and beam is not None and len(F) > beam:
            sel = np.argpartition(F[:, 8], beam - 1)[:beam]
            F, first = F[sel], first[sel]
    for depth in range(d0, horizon + 1 if go else d0):
        ctl = every if depth <= planner.climb_depth else level
        tab.reserve(len(F) * (len(ctl) + 1))
        go, F, first = _depth(
            depth, horizon, F, first, turns, climbs, lengths, ctl, ctx.gp, ctx.wts, ctx.k_goal,
            ctx.spk, ctx.hp, ctx.hn, ctx.lv, planner.table.values, ctx.hlo, tab.keys,
            tab.values, tab.count, s.rx, s.ry, s.rz, s.c1, s.n1, s.log_c2, ctx.c2k, ctx.act,
            ctx.k0s, ctx.margin, ctx.kind, ctx.rc, ctx.scans, accf, acci, backed, root_ok, R)
        if not go:
            break
        if beam is not None and len(F) > beam:
            sel = np.argpartition(F[:, 8], beam - 1)[:beam]
            F, first = F[sel], first[sel]
    _account(planner, ctx, acci[3:])
    ok_first = root_ok & np.isfinite(backed[:b])
    child_backed = np.where(ok_first, backed[:b] - R[:, 6], math.inf)
    best_first = int(acci[0]) if acci[1] else None
    return Lookahead(best_first, float(accf[2]), R[:, :3], R[:, 3], R[:, 5], R[:, 4],
                      ok_first, child_backed, int(acci[2]), float(accf[1]), float(accf[0]))


def warm_up() -> None:
    """Compile (or load from numba's cache) these kernels on tiny inputs of the types the
    look-ahead passes; registered with :func:`..physics.kernel.warm_up`."""
    sites = kernel.Sites([[0.0, 0.0, 0.0]], [2.0], [1e-17])
    rcs = kernel.ellipsoid(0.3, 0.2, 1.0)
    tab = EdgeTable(16)
    i = np.int64
    gp = np.array([6.0, 1.0, 1.1, 0.2, 0.0, 0.5, 400.0, 0.3, 20.0, 0.7, 5.0, 0.0, 1.0, -1.0,
                   -1.0, 0.0, 9.0, 9.0, 9.0, 1.0, 4.0])
    wts = np.array([1.0, 0.0, 20.0, 400.0, 0.4, 0.002, 3.0, 139.0])
    hp = np.array([0.5, 1.0, 0.0, 3.0, 3.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 6.3, 1.0, 1.0, 6.3,
                   0.0, 1e-7])
    acc = np.array([math.inf, 0.0, math.inf])
    for depth in (1, 2):
        _depth(depth, 2, np.ones((1, 9)), np.zeros(1, i), np.zeros(1), np.zeros(1),
               np.ones(1) * 3.0, np.zeros(1, i), gp, wts, 3, 3.0, hp, np.array([2, 2, 2]),
               np.zeros((2, 2, 1)), np.zeros(8), np.zeros(3), tab.keys, tab.values, tab.count,
               sites.rx, sites.ry, sites.rz, sites.c1, sites.n1, sites.log_c2,
               sites.c2k(rcs.scale), kernel._ALL_ON, np.array([0, 1], dtype=i),
               (0.0, 1.0), rcs.kind, rcs.rc, 3, acc.copy(), np.zeros(5, i), np.full(2, math.inf),
               np.zeros(1, bool), np.zeros((1, 7)))
    # the edge cache's own call (``edges``)
    _price(np.zeros((1, 3)), np.ones((1, 3)), np.zeros(1), -1, 3, tab.keys, tab.values,
           tab.count, 1.0, 0.7, 4, wts, gp[10:13], sites.rx, sites.ry, sites.rz,
           sites.c1, sites.n1, sites.log_c2, sites.c2k(rcs.scale), kernel._ALL_ON,
           np.array([0, 1], dtype=i), (0.0, 1.0), rcs.kind, rcs.rc, 3, np.empty(1), np.empty(1),
           np.zeros(2, i))
    _rehash(tab.keys, tab.values, 32)


kernel.on_warm_up(warm_up)
