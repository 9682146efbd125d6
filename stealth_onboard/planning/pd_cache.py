"""P_D per radar at fixed sample sets, kept across threat pictures: a pop-up prices one radar.

A pop-up adds a radar; the P_D (eq. 8) of the others at the same samples do not change. A
:class:`PdCache` holds, per sample set (a key the caller gives: the same key must mean the
same points, courses and rolls), one P_D column per radar and the "at least k" probabilities
T[k] = P(S >= k) of eq. 12 over the radars folded so far (k up to the K0 of a few more
radars than now). A picture that adds radars computes only their columns and folds them into
T, O(K) per point and new radar (:func:`..physics.kernel.tails_add`); P_Net is T[K0]. A radar
that moved or changed its constants is a new column (columns are keyed by the radar's id,
position, c1 and c2); a picture without a radar that T holds (withdrawn, inactive, moved)
rebuilds T from the kept columns, O(M K) per point, no P_D recomputed.

Memory is bounded: entries (the (P, columns) P_D array and the (K + 1, P) tails of one sample
set) are kept in least-recently-used order and the oldest are dropped while the total
exceeds ``max_mib``; a sample set larger than the bound by itself is priced without caching.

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

from ..physics import kernel, work
from ..physics.fusion import with_margin


@dataclass
class _Entry:
    pd: np.ndarray  # (P, capacity), Fortran order: a P_D column per radar slot
    slots: dict = field(default_factory=dict)  # radar key -> column
    tail: np.ndarray | None = None  # (K + 1, P): P(at least k of ``folded`` detect)
    folded: frozenset = frozenset()  # radar keys in ``tail``

    @property
    def nbytes(self) -> int:
        return self.pd.nbytes + (0 if self.tail is None else self.tail.nbytes)


_HEADROOM = 8  # radars more than now that an entry has room for (columns and tails' K)


@dataclass
class PdCacheStats:
    columns_reused: int = 0  # radar columns taken from the cache
    columns_computed: int = 0  # radar columns computed (new sample set, radar or constants)
    tails_rebuilt: int = 0  # eq. 12 tails folded again from the kept columns
    evicted: int = 0  # entries dropped to stay within the memory bound
    uncached: int = 0  # calls priced directly (too large, or not a kernel RCS/backend)


def _radar_key(site) -> tuple:
    return (site.id, site.x_km, site.y_km, site.z_km, site.c1, site.c2)


class PdCache:
    """P_D columns by radar and eq. 12 tails per sample set (see the module docstring);
    ``max_mib`` bounds the memory of the arrays held (128 MiB: the lattice h of 40 radars over
    a 40 km region holds ~85 MiB over its 9 altitude x roll sets; scenario 3's, ~6 MiB)."""

    def __init__(self, max_mib: float = 128.0):
        self.max_bytes = int(max_mib * 2**20)
        self._entries: OrderedDict = OrderedDict()
        self.nbytes = 0
        self.stats = PdCacheStats()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()
        self.nbytes = 0

    def p_net(self, key, net, active, points_km, course_rad, roll_rad, margin: float = 0.0,
              margin_cap: float = 1.0) -> np.ndarray:
        """P_Net (eq. 12) of ``net`` with its (M,) ``active`` mask at the sample set ``key``:
        ``points_km`` (P, 3), ``course_rad`` and ``roll_rad`` (P,) or scalars, the same for
        the same key (the caller's promise; P is checked). ``margin``, ``margin_cap``: the
        pop-up margin of :func:`..physics.fusion.rank_k_probability`, from the same tails."""
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
        n = len(pts)
        act = np.asarray(active, dtype=bool).reshape(-1)
        rcs = net._krcs
        if rcs is None or kernel.backend() != "numba" or n * 8 > self.max_bytes:
            self.stats.uncached += 1
            return net.p_net(pts, course_rad, roll_rad, act, margin=margin,
                             margin_cap=margin_cap)
        on = [s for s, a in zip(net.sites, act, strict=True) if a]
        k0 = int(net.fusion.threshold(len(on)))
        if k0 <= 0:
            return np.zeros(n)
        ekey = (key, n, rcs.kind, tuple(rcs.rc.tolist()), net.scans)
        entry = self._entries.get(ekey)
        if entry is None:
            entry = self._entries[ekey] = _Entry(np.empty((n, 0), order="F"))
        self._entries.move_to_end(ekey)
        keys = [_radar_key(s) for s in on]
        new = [i for i, k in enumerate(keys) if k not in entry.slots]
        self.stats.columns_reused += len(keys) - len(new)
        if not entry.slots:  # a new sample set: the columns and the tails in one pass
            self._first(entry, keys, on, net, k0, pts, course_rad, roll_rad)
            self.stats.columns_computed += len(keys)
            new = []
        if new:
            self._add_columns(entry, [keys[i] for i in new], [on[i] for i in new], net, pts,
                              course_rad, roll_rad)
            self.stats.columns_computed += len(new)
        want = frozenset(keys)
        if entry.tail is None or not entry.folded <= want or entry.tail.shape[0] <= k0:
            # withdrawn / moved / inactive radars in the tails, or K0 above their rows: rebuild
            k_max = max(k0, int(net.fusion.threshold(len(on) + _HEADROOM)))
            self.nbytes -= 0 if entry.tail is None else entry.tail.nbytes
            entry.tail, entry.folded = kernel.new_tails(k_max, n), frozenset()
            self.nbytes += entry.tail.nbytes
            self.stats.tails_rebuilt += 1
        add = sorted(entry.slots[k] for k in want - entry.folded)
        if add:
            kernel.tails_add(entry.tail, _columns(entry.pd, add))
            entry.folded = want
        out = np.clip(entry.tail[k0], 0.0, 1.0)
        if margin > 0.0 and k0 >= 2:
            out = with_margin(out, entry.tail[k0 - 1] - out, margin, margin_cap)
        self._bound(keep=ekey)
        return out

    def _first(self, entry, keys, sites, net, k0, pts, course_rad, roll_rad) -> None:
        from ..physics.detection import NettedRadar

        n = len(pts)
        k_max = max(k0, int(net.fusion.threshold(len(sites) + _HEADROOM)))
        self.nbytes -= entry.nbytes
        entry.pd = np.empty((n, len(sites) + _HEADROOM), order="F")
        entry.tail = kernel.new_tails(k_max, n)
        sub = NettedRadar(tuple(sites), net.rcs, net.scans, net.fusion)
        work.add(n * len(sites))  # point-radar pairs priced, as NettedRadar.p_net counts them
        kernel.p_d_and_tails(sub._ksites, sub._krcs, net.scans, pts, course_rad, roll_rad,
                             entry.pd[:, :len(sites)], entry.tail)
        entry.slots = {k: i for i, k in enumerate(keys)}
        entry.folded = frozenset(keys)
        self.nbytes += entry.nbytes

    def _add_columns(self, entry, keys, sites, net, pts, course_rad, roll_rad) -> None:
        from ..physics.detection import NettedRadar

        n, used = entry.pd.shape[0], len(entry.slots)
        if used + len(keys) > entry.pd.shape[1]:  # grow, with room for a few pop-ups
            grown = np.empty((n, used + len(keys) + _HEADROOM), order="F")
            grown[:, :used] = entry.pd[:, :used]
            self.nbytes += grown.nbytes - entry.pd.nbytes
            entry.pd = grown
        sub = NettedRadar(tuple(sites), net.rcs, net.scans, net.fusion)
        work.add(n * len(keys))  # point-radar pairs priced, as NettedRadar.p_net counts them
        kernel.p_d_matrix(sub._ksites, sub._krcs, net.scans, pts, course_rad, roll_rad,
                          out=entry.pd[:, used:used + len(keys)])
        for i, k in enumerate(keys):
            entry.slots[k] = used + i

    def _bound(self, keep) -> None:
        """Drop least recently used entries (never ``keep``) while over the bound."""
        while self.nbytes > self.max_bytes and len(self._entries) > 1:
            k = next(iter(self._entries))
            if k == keep:
                self._entries.move_to_end(k)
                continue
            self.nbytes -= self._entries.pop(k).nbytes
            self.stats.evicted += 1
        if self.nbytes > self.max_bytes:  # ``keep`` alone is over: forget it too
            self.nbytes -= self._entries.pop(keep).nbytes
            self.stats.evicted += 1


def _columns(pd: np.ndarray, slots: list) -> np.ndarray:
    """The columns ``slots`` of ``pd``: a view when they are consecutive, else a copy."""
    if slots == list(range(slots[0], slots[0] + len(slots))):
        return pd[:, slots[0]:slots[0] + len(slots)]
    return np.asfortranarray(pd[:, slots])
