"""P_D per radar at fixed sample sets, kept across threat pictures: a pop-up prices one column.

A pop-up adds a radar; the P_D (eq. 8) of the others at the same samples do not change. A
:class:`PdCache` holds, per sample set (a key the caller gives: the same key must mean the
same points, courses and rolls), one P_D column per radar, and makes P_Net (eq. 12) of a
picture by fusing the columns of its active radars (:func:`..physics.kernel.fuse`). A picture
that adds radars computes only their columns; a radar that moved or changed its constants is
a new column (columns are keyed by the radar's id, position and c1, c2); a withdrawn or
inactive radar's column is left out of the fusion (and kept: it may come back).

Memory is bounded: the entries (one (P, columns) float64 array per sample set) are kept in
least-recently-used order and the oldest are dropped while the total exceeds ``max_mib``; a
sample set larger than the bound by itself is priced without caching.

Used by the lattice initial h (:class:`._cost_to_go.LatticeCostToGo`), whose P_Net tables
are at grid nodes that do not depend on the vehicle's state. The improved A*'s edge cache is
not backed by it: a replan starts from the vehicle's new state, so its look-ahead tree's edges
are new ones (scenarios 2 and 3: none of the replan's edges had been priced by the plan before
it). Only RCS models the kernel computes itself (ellipsoid, constant) and the compiled backend
are cached; otherwise :meth:`PdCache.p_net` is the net's own ``p_net``.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ..physics import kernel


@dataclass
class _Entry:
    pd: np.ndarray  # (P, capacity), Fortran order: a column per radar slot
    slots: dict = field(default_factory=dict)  # radar key -> column


@dataclass
class PdCacheStats:
    columns_reused: int = 0  # radar columns taken from the cache
    columns_computed: int = 0  # radar columns computed (new sample set, radar or constants)
    evicted: int = 0  # entries dropped to stay within the memory bound
    uncached: int = 0  # calls priced directly (too large, or not a kernel RCS/backend)


def _radar_key(site) -> tuple:
    return (site.id, site.x_km, site.y_km, site.z_km, site.c1, site.c2)


class PdCache:
    """P_D columns by radar per sample set (see the module docstring); ``max_mib`` bounds the
    memory of the arrays held (64 MiB: a 40-radar lattice table of a 40 km region is ~58 MiB
    over its 9 altitude x roll sets)."""

    def __init__(self, max_mib: float = 64.0):
        self.max_bytes = int(max_mib * 2**20)
        self._entries: OrderedDict = OrderedDict()
        self.nbytes = 0
        self.stats = PdCacheStats()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()
        self.nbytes = 0

    def p_net(self, key, net, active, points_km, course_rad, roll_rad) -> np.ndarray:
        """P_Net (eq. 12) of ``net`` with its (M,) ``active`` mask at the sample set ``key``:
        ``points_km`` (P, 3), ``course_rad`` and ``roll_rad`` (P,) or scalars, the same for
        the same key (the caller's promise; P is checked)."""
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
        n = len(pts)
        act = np.asarray(active, dtype=bool).reshape(-1)
        rcs = net._krcs
        if rcs is None or kernel.backend() != "numba" or n * 8 > self.max_bytes:
            self.stats.uncached += 1
            return net.p_net(pts, course_rad, roll_rad, act)
        on = [s for s, a in zip(net.sites, act, strict=True) if a]
        if not on:
            return np.zeros(n)
        ekey = (key, n, rcs.kind, tuple(rcs.rc.tolist()), net.scans)
        entry = self._entries.get(ekey)
        if entry is None:
            entry = _Entry(np.empty((n, 0), order="F"))
            self._entries[ekey] = entry
        self._entries.move_to_end(ekey)
        keys = [_radar_key(s) for s in on]
        new = [i for i, k in enumerate(keys) if k not in entry.slots]
        self.stats.columns_reused += len(keys) - len(new)
        if new:
            self._add_columns(entry, [keys[i] for i in new], [on[i] for i in new], net, pts,
                              course_rad, roll_rad)
            self.stats.columns_computed += len(new)
        cap = entry.pd.shape[1]
        mask = np.zeros((1, cap), dtype=bool)
        mask[0, [entry.slots[k] for k in keys]] = True
        out = kernel.fuse(entry.pd, mask, kernel.k0_table(net.fusion, cap))
        self._bound(keep=ekey)
        return out

    def _add_columns(self, entry, keys, sites, net, pts, course_rad, roll_rad) -> None:
        from ..physics.detection import NettedRadar

        sub = NettedRadar(tuple(sites), net.rcs, net.scans, net.fusion)
        cols = kernel.p_d_matrix(sub._ksites, sub._krcs, net.scans, pts, course_rad, roll_rad)
        old = entry.pd
        n, cap = old.shape
        grown = np.empty((n, cap + len(keys)), order="F")
        grown[:, :cap] = old
        grown[:, cap:] = cols
        self.nbytes += grown.nbytes - old.nbytes
        entry.pd = grown
        for i, k in enumerate(keys):
            entry.slots[k] = cap + i

    def _bound(self, keep) -> None:
        """Drop least recently used entries (never ``keep``) while over the bound."""
        while self.nbytes > self.max_bytes and len(self._entries) > 1:
            k = next(iter(self._entries))
            if k == keep:
                self._entries.move_to_end(k)
                continue
            self.nbytes -= self._entries.pop(k).pd.nbytes
            self.stats.evicted += 1
        if self.nbytes > self.max_bytes:  # ``keep`` alone is over: forget it too
            self.nbytes -= self._entries.pop(keep).pd.nbytes
            self.stats.evicted += 1
