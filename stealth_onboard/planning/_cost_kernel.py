"""The edge geometry and eq. 18 reduction of :meth:`.cost.CostModel.edges`, compiled (numba).

:meth:`CostModel.edges` in numpy makes some sixty small arrays per call (a look-ahead depth
of a few hundred edges): on scenario 3 that bookkeeping, not P_Net, was a third of a plan's
time. Here the same formulas run in two compiled loops over the edges: :func:`edge_samples`
writes every edge's sample points, courses and rolls (the turn at p0 on its arc, then the
straight part), the caller prices them with ``problem.p_net`` (the compiled detection
kernel, physics/kernel.py), and :func:`edge_reduce` folds each edge's samples into its mean
and peak P_Net and its eq. 18 cost. The numpy method stays the reference:
tests/planning/test_cost_kernel.py holds the two equal to 1e-12 relative.
"""

from __future__ import annotations

import math

import numpy as np

from ..physics import kernel
from ..physics.kernel import _njit, _njit_inline
from ..physics.turns import STRAIGHT_ON_RAD
from ..physics.turns import lead as _lead_py

_lead = _njit_inline(_lead_py)  # the turn lead of physics/turns.py, compiled in

_TWO_PI = 2.0 * math.pi


@_njit
def _wrap_pi(a):
    """As ``kinematics.wrap_pi``: a float modulo with the sign of the divisor (numpy's and
    Python's), then - pi. (A reversal, turn +-pi, may come out of either sign here and in
    numpy: atan2 may differ by an ulp; no planner flies one.)"""
    return (a + math.pi) % _TWO_PI - math.pi


@_njit
def edge_samples(p0, p1, c_in, r_min, bank, k, n_turn, pts, crs, rll, geo):
    """Sample points of E edges into ``pts`` (E * (n_turn + k), 3) km, ``crs`` and ``rll``
    (E * (n_turn + k),) rad, edge by edge: ``n_turn`` points on the turn's arc at p0, then
    ``k`` on the straight part. ``geo`` (E, 5) gets per edge: 3D length, horizontal length,
    signed turn, lead, arc length."""
    e = p0.shape[0]
    s = n_turn + k
    for i in range(e):
        dx = p1[i, 0] - p0[i, 0]
        dy = p1[i, 1] - p0[i, 1]
        dz = p1[i, 2] - p0[i, 2]
        horiz = math.hypot(dx, dy)
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        leg = math.atan2(dy, dx)
        ci = c_in[i]
        turn = _wrap_pi(leg - ci) if horiz > 1e-9 else 0.0
        if abs(turn) < STRAIGHT_ON_RAD:
            turn = 0.0
        half = abs(turn) / 2.0
        lead = min(_lead(r_min, turn), horiz)
        if horiz > 1e-9:
            ux, uy, uz = dx / horiz, dy / horiz, dz / horiz
        else:
            ux = uy = uz = 0.0
        base = i * s
        # the straight part, after the turn
        for j in range(k):
            f = (j + 0.5) / k
            along = lead + (horiz - lead) * f
            r = base + n_turn + j
            pts[r, 0] = p0[i, 0] + ux * along
            pts[r, 1] = p0[i, 1] + uy * along
            pts[r, 2] = p0[i, 2] + uz * along
            crs[r] = leg
            rll[r] = 0.0
        # the turn at p0, both halves, on its arc (as CostModel.edges)
        sg = 1.0 if turn > 0 else (-1.0 if turn < 0 else 0.0)
        radius = lead / math.tan(half) if half > 0 else 0.0
        cu, su = math.cos(ci), math.sin(ci)
        lx, ly = -su, cu
        cx = p0[i, 0] - cu * lead + lx * (sg * radius)
        cy = p0[i, 1] - su * lead + ly * (sg * radius)
        a0 = math.atan2(-ly * sg, -lx * sg)
        climb = dz / horiz if horiz > 1e-9 else 0.0
        for j in range(n_turn):
            g = (j + 1) / n_turn
            r = base + j
            if half <= 0:
                pts[r, 0] = p0[i, 0]
                pts[r, 1] = p0[i, 1]
                pts[r, 2] = p0[i, 2]
            else:
                ang = a0 + turn * g
                pts[r, 0] = cx + radius * math.cos(ang)
                pts[r, 1] = cy + radius * math.sin(ang)
                pts[r, 2] = p0[i, 2] + (climb * lead) * max(2.0 * g - 1.0, 0.0)
            crs[r] = ci + turn * g
            rll[r] = -sg * bank
        geo[i, 0] = length
        geo[i, 1] = horiz
        geo[i, 2] = turn
        geo[i, 3] = lead
        geo[i, 4] = r_min * abs(turn)


@_njit
def edge_reduce(p, geo, p1, goal, n_turn, w_len, w_goal, w_threat, w_peak, p_limit, w_ctl,
                l_ref, speed, cost, p_mean, p_max):
    """Per edge, from its samples' P_Net ``p`` (E, n_turn + k) and ``geo``: the mean P_Net
    weighted by the arc and straight lengths, the peak, and eq. 18's cost."""
    e, s = p.shape[0], p.shape[1]
    k = s - n_turn
    for i in range(e):
        st = 0.0
        sm = p[i, n_turn]
        for j in range(n_turn, s):
            st += p[i, j]
            sm = max(sm, p[i, j])
        st /= k
        tt = 0.0
        tm = p[i, 0] if n_turn > 0 else 0.0
        for j in range(n_turn):
            tt += p[i, j]
            tm = max(tm, p[i, j])
        if n_turn > 0:
            tt /= n_turn
        length, horiz, turn, lead, arc = geo[i, 0], geo[i, 1], geo[i, 2], geo[i, 3], geo[i, 4]
        straight = horiz - lead
        total = arc + straight
        pm = (tt * arc + st * straight) / total if total > 1e-12 else st
        px = max(tm, sm) if abs(turn) > 1e-9 else sm
        b1 = 0.0
        for c in range(3):
            dg = p1[i, c] - goal[c]
            b1 += dg * dg
        u = speed * speed * abs(turn) / (horiz * 1000.0) if horiz > 1e-9 else 0.0
        steps = length / l_ref
        cost[i] = (w_len * length
                   + steps * (w_goal * b1 + w_threat * pm + w_peak * max(px - p_limit, 0.0))
                   + w_ctl * u * u)
        p_mean[i] = pm
        p_max[i] = px


# --------------------------------------------------------------------------- the lattice h
@_njit
def lattice_moves(node_x, node_y, lo0, lo1, hi0, hi1, dx, dy, nx, ny, nb, mk, mk2, ex_off,
                  ey_off, sx_off, sy_off):
    """The moves of :class:`.._cost_to_go.LatticeCostToGo` from every node, as its numpy
    reference snaps them: per move ``m`` (from course bin ``mk[m]`` to ``mk2[m]``, end
    offset ``ex_off[m], ey_off[m]`` km, sample offsets ``sx_off[m], sy_off[m]`` (3,)) and
    node u, the target state (node * nb + bin, -1 off the region) and the three sample
    nodes. Returns (target (M, n), samples (M, n, 3))."""
    n = node_x.shape[0]
    n_moves = mk.shape[0]
    tgt = np.full((n_moves, n), -1, dtype=np.int64)
    smp = np.zeros((n_moves, n, 3), dtype=np.int64)
    for m in range(n_moves):
        for u in range(n):
            ex = node_x[u] + ex_off[m]
            ey = node_y[u] + ey_off[m]
            if not (ex >= lo0 - 1e-9 and ex <= hi0 + 1e-9 and ey >= lo1 - 1e-9
                    and ey <= hi1 + 1e-9):
                continue
            jx = int(np.rint((ex - lo0) / dx))
            jy = int(np.rint((ey - lo1) / dy))
            tgt[m, u] = (jx * ny + jy) * nb + mk2[m]
            for s in range(3):
                sx = node_x[u] + sx_off[m, s]
                sy = node_y[u] + sy_off[m, s]
                ix = min(max(np.rint((sx - lo0) / dx), 0.0), nx - 1.0)
                iy = min(max(np.rint((sy - lo1) / dy), 0.0), ny - 1.0)
                smp[m, u, s] = int(ix) * ny + int(iy)
    return tgt, smp


@_njit
def reverse_csr(tgt, mk, nb, n_states):
    """The moves grouped by target state (the backward search walks them from the goal):
    (indptr (n_states + 1,), move (E,), node (E,), src (E,) the state each leaves); within a
    target, in (move, node) order."""
    n_moves, n = tgt.shape
    count = np.zeros(n_states + 1, dtype=np.int64)
    for m in range(n_moves):
        for u in range(n):
            if tgt[m, u] >= 0:
                count[tgt[m, u] + 1] += 1
    indptr = np.cumsum(count)
    fill = indptr[:-1].copy()
    e = indptr[-1]
    move, node = np.empty(e, dtype=np.int64), np.empty(e, dtype=np.int64)
    src = np.empty(e, dtype=np.int64)
    for m in range(n_moves):
        for u in range(n):
            v = tgt[m, u]
            if v >= 0:
                move[fill[v]] = m
                node[fill[v]] = u
                src[fill[v]] = u * nb + mk[m]
                fill[v] += 1
    return indptr, move, node, src


@_njit
def lattice_weights(move, node, smp, mk2, mkt, m_left, m_in_turn, level, left, right, b1,
                    tgt, base, steps, w_goal, w_threat, w_peak, p_limit):
    """eq. 18 of each move (arrays of :func:`reverse_csr`), priced as the numpy reference:
    three samples, the first ``m_in_turn`` of them banked (left or right table at the
    half-turn course bin ``mkt``), the rest level on the new course; ``b1`` per node. Priced
    per (move, node) in memory order, then gathered into the moves' (target-grouped) order:
    the samples and tables are read in sequence, not at random."""
    n_moves, n = tgt.shape
    nb = level.shape[0]
    w_mu = np.empty((n_moves, n))
    for m in range(n_moves):
        k2, kt = mk2[m], mkt[m]
        banked = left if m_left[m] else right
        t0, t1, t2 = m_in_turn[m, 0], m_in_turn[m, 1], m_in_turn[m, 2]
        for u in range(n):
            v = tgt[m, u]
            if v < 0:
                continue
            s0, s1, s2 = smp[m, u, 0], smp[m, u, 1], smp[m, u, 2]
            p0 = banked[kt, s0] if t0 else level[k2, s0]
            p1 = banked[kt, s1] if t1 else level[k2, s1]
            p2 = banked[kt, s2] if t2 else level[k2, s2]
            mean = (p0 + p1 + p2) / 3.0
            pm = max(max(p0, p1), p2)
            w_mu[m, u] = base + steps * (w_goal * b1[v // nb] + w_threat * mean
                                         + w_peak * max(pm - p_limit, 0.0))
    e = move.shape[0]
    out = np.empty(e)
    for i in range(e):
        out[i] = w_mu[move[i], node[i]]
    return out


@_njit
def _heap_push(hk, hv, size, key, value):
    """Push (key, value) on the binary min-heap held in hk[:size], hv[:size]; the new size."""
    i = size
    while i > 0:
        par = (i - 1) >> 1
        if hk[par] <= key:
            break
        hk[i], hv[i] = hk[par], hv[par]
        i = par
    hk[i], hv[i] = key, value
    return size + 1


@_njit
def backward_dijkstra(indptr, src, nb, weights, near, near_w, n_states):
    """Cost-to-go of every state to the goal sink: the goal is reached from the states of
    the nodes ``near`` (every bin) at ``near_w``; then each state's reversed moves (the
    arrays of :func:`reverse_csr`: ``src`` the state each move leaves, ``weights`` per
    move). A binary heap with lazy
    deletion; the result is each state's min over its successors of (their cost-to-go +
    the move), which does not depend on the order ties are popped in."""
    dist = np.full(n_states, np.inf)
    done = np.zeros(n_states, dtype=np.bool_)
    cap = indptr[-1] + near.shape[0] * nb + 1
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    size = 0
    for j in range(near.shape[0]):
        for k in range(nb):
            s = near[j] * nb + k
            d = 0.0 + near_w[j]
            if d < dist[s]:
                dist[s] = d
                size = _heap_push(hk, hv, size, d, s)
    while size > 0:
        d, v = hk[0], hv[0]
        # pop
        size -= 1
        lk, lv = hk[size], hv[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and hk[c + 1] < hk[c]:
                c += 1
            if hk[c] >= lk:
                break
            hk[i], hv[i] = hk[c], hv[c]
            i = c
        if size > 0:
            hk[i], hv[i] = lk, lv
        if done[v]:
            continue
        done[v] = True
        for e in range(indptr[v], indptr[v + 1]):
            u = src[e]
            nd = d + weights[e]
            if nd < dist[u]:
                dist[u] = nd
                size = _heap_push(hk, hv, size, nd, u)
    return dist


# --------------------------------------------------------------------------- the search's h
@_njit
def state_h(pos, course, goal, goal_r, w_len, w_goal, step, l_ref, weight, lv, llo0, llo1,
            ldx, ldy, lref, lbin, tv, tlo, tcell, tcell_z, tn0, tn1, tn2, tbin, tref, bias,
            out):
    """The improved A*'s h at states ``pos`` (P, 3), ``course`` (P,) into ``out``: the cost
    model's admissible bound (:meth:`.cost.CostModel.heuristic`) + ``weight`` x the lattice
    field's value (:meth:`.._cost_to_go.LatticeCostToGo.__call__`, values ``lv``), then the
    max with the learned h table ``tv`` at the state's key (``_HTable.keys``), each as its
    numpy form computes it."""
    nx, ny, nb = lv.shape[0], lv.shape[1], lv.shape[2]
    tnb = tv.shape[0] // (tn0 * tn1 * tn2)
    for i in range(pos.shape[0]):
        x, y, z, c = pos[i, 0], pos[i, 1], pos[i, 2], course[i]
        gx, gy, gz = x - goal[0], y - goal[1], z - goal[2]
        dist = max(math.sqrt(gx * gx + gy * gy + gz * gz) - goal_r, 0.0)
        h = w_len * dist
        if w_goal > 0:
            h = h + w_goal * max(dist - step, 0.0) ** 3 / (3 * l_ref)
        rel = (c - lref + 0.5 * lbin + 1e-7) % _TWO_PI
        kb = min(int(rel / lbin), nb - 1)
        fx = min(max((x - llo0) / ldx, 0.0), nx - 1.0)
        fy = min(max((y - llo1) / ldy, 0.0), ny - 1.0)
        x0 = min(int(fx), max(nx - 2, 0))
        y0 = min(int(fy), max(ny - 2, 0))
        tx, ty = fx - x0, fy - y0
        x1, y1 = min(x0 + 1, nx - 1), min(y0 + 1, ny - 1)
        lat = ((1 - tx) * (1 - ty) * lv[x0, y0, kb] + tx * (1 - ty) * lv[x1, y0, kb]
               + (1 - tx) * ty * lv[x0, y1, kb] + tx * ty * lv[x1, y1, kb])
        h = h + weight * lat
        ix = min(max(int((x - tlo[0]) / tcell), 0), tn0 - 1)
        iy = min(max(int((y - tlo[1]) / tcell), 0), tn1 - 1)
        iz = min(max(int((z - tlo[2]) / tcell_z), 0), tn2 - 1)
        rel = (c - tref + 0.5 * tbin + bias) % _TWO_PI
        ib = min(int(rel / tbin), tnb - 1)
        learned = tv[((ix * tn1 + iy) * tn2 + iz) * tnb + ib]
        out[i] = max(h, learned)


def warm_up() -> None:
    """Compile (or load from numba's cache) these kernels on tiny inputs of the types the
    cost model and the lattice pass; registered with :func:`..physics.kernel.warm_up`."""
    f, i, b = np.float64, np.int64, np.bool_
    p0, p1 = np.zeros((2, 3)), np.ones((2, 3))
    # the callers' courses come from np.broadcast_to: read-only, another specialisation
    ro = np.zeros(2)
    ro.flags.writeable = False
    pts, crs, rll, geo = np.empty((10, 3)), np.empty(10), np.empty(10), np.empty((2, 5))
    for c_in in (np.zeros(2), ro):
        edge_samples(p0, p1, c_in, 2.0, 0.7, 1, 4, pts, crs, rll, geo)
    out = np.empty(2)
    edge_reduce(np.zeros((2, 5)), geo, p1, np.zeros(3), 4, 1.0, 0.0, 20.0, 400.0, 0.4, 0.002,
                3.0, 139.0, out, out.copy(), out.copy())
    xy = np.array([0.0, 0.0, 1.0, 1.0])
    xy2 = np.array([0.0, 1.0, 0.0, 1.0])
    one = np.ones(1, dtype=i)
    tgt, smp = lattice_moves(xy, xy2, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 2, 2, 1, np.zeros(1, i),
                             np.zeros(1, i), np.ones(1), np.zeros(1), np.ones((1, 3)),
                             np.zeros((1, 3)))
    indptr, move, node, src = reverse_csr(tgt, np.zeros(1, i), 1, 4)
    tab = np.zeros((1, 4), dtype=f)
    w = lattice_weights(move, node, smp, np.zeros(1, i), np.zeros(1, i), np.zeros(1, b),
                        np.zeros((1, 3), b), tab, tab, tab, np.zeros(4), tgt, 1.0, 1.0, 0.0,
                        20.0, 400.0, 0.4)
    backward_dijkstra(indptr, src, 1, w, one, np.ones(1), 4)
    for course in (np.zeros(2), ro):
        state_h(p0, course, np.zeros(3), 0.5, 1.0, 0.0, 3.0, 3.0, 1.0, np.zeros((2, 2, 1)),
                0.0, 0.0, 1.0, 1.0, 0.0, 6.3, np.zeros(8), np.zeros(3), 1.0, 1.0, 2, 2, 2, 6.3,
                0.0, 1e-7, np.empty(2))


kernel.on_warm_up(warm_up)
