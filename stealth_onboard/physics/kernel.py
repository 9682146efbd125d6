"""The detection chain compiled: eq. 1-2 -> 6 -> 7 -> 8 -> 12 fused per point, in numba.

:func:`p_net` computes, for each point, every active radar's P_D (range and aspect of eq. 1-2,
the RCS of eq. 6, P_t of eq. 7, P_D of eq. 8) and folds it at once into the rank-K tail of
eq. 12, so no (P, M) array is ever made. :func:`p_d_matrix` and :func:`fuse` are the two
halves, for callers that keep P_D columns between threat pictures (planning/pd_cache.py).

What the equations allow:

- eq. 7 with an integer c1 (the paper's radars: c1 = 2) is
  ``(c2 R^4 / sigma)^c1``, a few products: no log, no exp, no pow. A non-integer c1 (per radar)
  takes the log form of the numpy path.
- eq. 12's P(S >= K0) needs only the "at least k" probabilities for k <= K0: adding a radar
  of probability p (q = 1 - p) maps T[k] = P(S >= k) to q T[k] + p T[k - 1], a sum of two
  non-negative terms, so the tail keeps its relative precision when P_Net is tiny. O(M K0)
  per point, against the O(M^2) pmf of :func:`~.fusion.rank_k_probability`.
- eq. 8 as P_D = P_t (1 + m + ... + m^(s-1)) with m = 1 - P_t per scan, q = m^s: neither
  loses precision far from the radars (1 - m^s would).

RCS models: :class:`~.rcs.EllipsoidRcs` and :class:`~.rcs.ConstantRcs` are compiled in (their
parameters are passed); any other model (:class:`~.rcs.TableRcs`) has its P_D computed by the
numpy chain and only the fusion compiled (:meth:`NettedRadar.p_net` does that).

Everything is ``@njit(cache=True, nogil=True)`` without fastmath: results match the numpy
reference to ~1e-13 relative (tests/physics/test_kernel.py). Compilation (or loading the
compiled code from numba's cache) is done by :func:`warm_up`, called where the daemon and
the CLI start, never inside a cycle. Without numba the numpy path is used (one warning).
"""

from __future__ import annotations

import logging
import math
import os
import time

import numpy as np

log = logging.getLogger(__name__)

try:  # numba is a dependency, but a companion computer without a wheel still plans (slower)
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

if numba is not None:  # before any kernel loads from the cache: one stale after an edit
    from ._kernel_cache import drop_stale

    drop_stale()

BACKENDS = ("numba", "numpy")
ENV_VAR = "STEALTH_ONBOARD_KERNEL"
"""Environment variable read at the first P_Net call: ``numpy`` selects the reference path."""

RCS_ELLIPSOID, RCS_CONSTANT = 0, 1
MAX_INT_C1 = 32  # an integer c1 up to this is raised by products; larger ones use the log form
_Z_MAX = 700.0  # eq. 7's exponent is clipped here, as in the numpy path (e^700 < DBL_MAX)
_EZ_MAX = math.exp(_Z_MAX)

_backend: str | None = None
_warned = False
_warm_s: float | None = None
_warm_hooks: list = []


def _njit(fn):
    if numba is None:
        return fn
    # error_model="numpy": a division by zero gives inf/nan as in numpy, without the per-division
    # check Python semantics would add (every division here is guarded or cannot be by zero)
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def _njit_inline(fn):
    """A helper of the kernels, inlined into them (numba IR level): a call per radar and block
    kept the compiler from vectorising across the call and cost half the speed."""
    if numba is None:
        return fn
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)


def available() -> bool:
    """Is the compiled kernel usable (numba importable)?"""
    return numba is not None


def set_backend(name: str | None) -> None:
    """Select the default backend of :meth:`NettedRadar.p_net`: "numba", "numpy", or None to
    read :data:`ENV_VAR` again at the next call (default "numba")."""
    global _backend
    if name is not None and name not in BACKENDS:
        raise ValueError(f"unknown P_Net backend {name!r}: expected one of {BACKENDS}")
    _backend = name


def backend(requested: str | None = None) -> str:
    """The backend to use: ``requested`` if given, else the default (see :func:`set_backend`).
    "numba" without numba importable gives "numpy", with a warning logged once."""
    global _backend, _warned
    name = requested
    if name is None:
        if _backend is None:
            env = os.environ.get(ENV_VAR, "numba").strip().lower() or "numba"
            if env not in BACKENDS:
                raise ValueError(f"{ENV_VAR}={env!r}: expected one of {BACKENDS}")
            _backend = env
        name = _backend
    elif name not in BACKENDS:
        raise ValueError(f"unknown P_Net backend {name!r}: expected one of {BACKENDS}")
    if name == "numba" and numba is None:
        if not _warned:
            log.warning("numba is not importable: P_Net uses the numpy path (slower)")
            _warned = True
        return "numpy"
    return name


class Rcs:
    """An RCS model as the kernel takes it: ``kind`` and constants ``rc`` (see below), and
    ``scale``, which eq. 7's c2 is divided by (pi a^2 b^2 c^2, or sigma)."""

    __slots__ = ("kind", "rc", "scale")

    def __init__(self, kind: int, rc, scale: float):
        self.kind, self.rc, self.scale = int(kind), _c(np.asarray(rc, dtype=float)), float(scale)


def rcs_parameters(rcs) -> Rcs | None:
    """The kernel's form of an RCS model it computes itself, or None (numpy RCS)."""
    from .rcs import ConstantRcs, EllipsoidRcs  # local: rcs.py imports scipy

    if type(rcs) is EllipsoidRcs:
        return ellipsoid(rcs.a_m, rcs.b_m, rcs.c_m)
    if type(rcs) is ConstantRcs:
        return constant(rcs.sigma_m2)
    return None


def ellipsoid(a_m: float, b_m: float, c_m: float) -> Rcs:
    """eq. 6 with semi-axes in metres (as :class:`~.rcs.EllipsoidRcs`)."""
    a2, b2, cz = a_m**2, b_m**2, c_m**2
    k = math.pi * a2 * b2 * cz
    return Rcs(RCS_ELLIPSOID, [a2, b2, cz, math.log(k)], k)


def constant(sigma_m2: float) -> Rcs:
    """A constant RCS, m^2 (as :class:`~.rcs.ConstantRcs`)."""
    return Rcs(RCS_CONSTANT, [math.log(sigma_m2)], sigma_m2)


def integer_c1(c1) -> np.ndarray:
    """Per radar: c1 as an int where it is a whole number in [1, MAX_INT_C1], else -1."""
    c1 = np.asarray(c1, dtype=float).reshape(-1)
    whole = (c1 == np.rint(c1)) & (c1 >= 1) & (c1 <= MAX_INT_C1)
    return np.where(whole, np.rint(c1), -1).astype(np.int64)


# --------------------------------------------------------------------------- compiled parts
# ``rc``: the RCS model's constants, [a^2, b^2, c^2, ln(pi a^2 b^2 c^2)] for the ellipsoid,
# [ln sigma] for a constant; ``c2k`` per radar: c2 / (pi a^2 b^2 c^2), or c2 / sigma, so that
# eq. 7's ratio c2 R^4 / sigma is c2k R^4 den^2 (ellipsoid) or c2k R^4 (constant).


_B = 16  # points per block: the inner loops run over a block's points, which vectorises


@_njit_inline
def _block_start(act, lo, nb, per_point, k0_table, margin, k0b, tail):
    """K0 of each point of the block (0 where P_Net = 0) and the tails reset; the largest and
    the smallest non-zero K0 (0, 0 when every K0 is 0), the smallest less one with a pop-up
    ``margin`` (a, cap) (its row K0 - 1 is read too). ``per_point``: ``act`` has a row per
    point, else its one row holds for all."""
    m = act.shape[1]
    count = 0
    if not per_point:
        for j in range(m):
            if act[0, j]:
                count += 1
    kmax, kmin = 0, m + 1
    for b in range(nb):
        if per_point:
            count = 0
            for j in range(m):
                if act[lo + b, j]:
                    count += 1
        k0 = k0_table[count]
        k0b[b] = k0 if 0 < k0 <= count else 0
        kmax = max(kmax, k0b[b])
        if k0b[b] > 0:
            kmin = min(kmin, k0b[b])
    for b in range(nb):
        tail[0, b] = 1.0
    for k in range(1, kmax + 1):
        for b in range(nb):
            tail[k, b] = 0.0
    if margin[0] > 0.0 and kmin > 1:
        kmin -= 1
    return kmax, (kmin if kmax > 0 else 0)


@_njit_inline
def _tail_out(tail, k0, b, margin):
    """P(S >= K0) of point ``b`` in [0, 1]; with the pop-up ``margin`` (a, cap) and K0 >= 2
    plus a x P(S = K0 - 1) (eq. 12 with one more radar that detects with probability a, K0
    held), but never lifted above ``cap`` by it (:func:`~.fusion.rank_k_probability`)."""
    if k0 <= 0:
        return 0.0
    v = min(max(tail[k0, b], 0.0), 1.0)
    if margin[0] > 0.0 and k0 >= 2 and v < margin[1]:
        v += min(margin[0] * max(tail[k0 - 1, b] - v, 0.0), margin[1] - v)
    return v


@_njit_inline
def _block_out(tail, k0b, lo, nb, margin, out):
    if margin[0] > 0.0:
        for b in range(nb):
            out[lo + b] = _tail_out(tail, k0b[b], b, margin)
    else:  # eq. 12 itself, in a loop of its own (a helper called here slows it by a third)
        for b in range(nb):
            k0 = k0b[b]
            out[lo + b] = min(max(tail[k0, b], 0.0), 1.0) if k0 > 0 else 0.0


@_njit
def _chain_kernel(pts_m, course, roll, rx, ry, rz, c1, n1, log_c2, c2k, act, k0_table, margin,
                  kind, rc, scans, out, out_pd, out_tail):
    """P_Net (eq. 12, with the pop-up ``margin`` (a, cap) of :func:`_tail_out`) into ``out``
    (P,) or, when ``out_pd`` has P rows, P_D (eq. 8) into it (P, M) and no fusion; when
    ``out_tail`` has P columns also every "at least k" probability into it (K + 1, P), no K0
    (``act`` must then have one row). Per block of _B points and per radar, each stage is a
    loop over the block's points without branches (the small integer c1 and scan counts each
    get their own loop: a branch inside one, or a helper called here, halved the speed)."""
    n, m = pts_m.shape[0], rx.shape[0]
    want_pd = out_pd.shape[0] == n and n > 0
    want_tail = out_tail.shape[1] == n and n > 0
    per_point = act.shape[0] > 1  # else its one row holds for every point
    xb, yb, zb, cb, sb, sideb = (np.empty(_B), np.empty(_B), np.empty(_B), np.empty(_B),
                                 np.empty(_B), np.empty(_B))
    p, q, w = np.empty(_B), np.empty(_B), np.empty(_B)
    tail = np.empty((max(m, out_tail.shape[0] - 1) + 1, _B))
    k0b = np.empty(_B, dtype=np.int64)
    cz = rc[2] if kind == RCS_ELLIPSOID else 0.0
    kmax = kmin = 0
    for lo in range(0, n, _B):
        nb = min(_B, n - lo)
        if want_tail:  # every row of the tails, none skipped
            kmax, kmin = out_tail.shape[0] - 1, 0
            for b in range(nb):
                tail[0, b] = 1.0
            for k in range(1, kmax + 1):
                for b in range(nb):
                    tail[k, b] = 0.0
        elif not want_pd:  # K0 of each point (0: P_Net = 0); the block's largest and smallest
            kmax, kmin = 0, m + 1
            for b in range(nb):
                count = m
                if per_point:
                    count = 0
                    for j in range(m):
                        if act[lo + b, j]:
                            count += 1
                k0 = k0_table[count]
                k0b[b] = k0 if 0 < k0 <= count else 0
                kmax = max(kmax, k0b[b])
                if k0b[b] > 0:
                    kmin = min(kmin, k0b[b])
            if kmax == 0:
                for b in range(nb):
                    out[lo + b] = 0.0
                continue
            if margin[0] > 0.0 and kmin > 1:  # row K0 - 1 is read too
                kmin -= 1
            for b in range(nb):
                tail[0, b] = 1.0
            for k in range(1, kmax + 1):
                for b in range(nb):
                    tail[k, b] = 0.0
        for b in range(nb):  # per point: position, course, eq. 6's roll term
            i = lo + b
            xb[b], yb[b], zb[b] = pts_m[i, 0], pts_m[i, 1], pts_m[i, 2]
            cb[b], sb[b] = math.cos(course[i]), math.sin(course[i])
            if kind == RCS_ELLIPSOID:
                st = math.sin(roll[i])
                sideb[b] = rc[0] * (1.0 - st * st) + rc[1] * st * st
            else:
                sideb[b] = 0.0
        for j in range(m):
            x0, y0, z0, ck = rx[j], ry[j], rz[j], c2k[j]
            nj = n1[j]
            if nj > 0:  # eq. 7's (c2 R^4 / sigma)^c1 into q, by products for an integer c1
                for b in range(nb):
                    dx = xb[b] - x0
                    dy = yb[b] - y0
                    dz = zb[b] - z0
                    rho2 = dx * dx + dy * dy
                    r2 = rho2 + dz * dz
                    dot = dx * cb[b] + dy * sb[b]
                    # cos(lambda) = -cos(alpha - phi): the course against the bearing
                    cos2 = dot * dot / rho2 if rho2 > 0.0 else 1.0
                    # eq. 6: sigma = pi a^2 b^2 c^2 / den^2 (a constant RCS: den = 1)
                    den = (1.0 - cos2) * sideb[b] + cz * cos2 if kind == RCS_ELLIPSOID else 1.0
                    w[b] = ck * r2 * r2 * den * den  # c2 R^4 / sigma
                if nj == 1:
                    for b in range(nb):
                        q[b] = w[b]
                elif nj == 2:
                    for b in range(nb):
                        q[b] = w[b] * w[b]
                elif nj == 3:
                    for b in range(nb):
                        q[b] = w[b] * w[b] * w[b]
                else:
                    for b in range(nb):
                        q[b] = w[b]
                    for _ in range(nj - 1):
                        for b in range(nb):
                            q[b] *= w[b]
            else:  # the log form, as the numpy path
                for b in range(nb):
                    dx = xb[b] - x0
                    dy = yb[b] - y0
                    dz = zb[b] - z0
                    rho2 = dx * dx + dy * dy
                    r2 = rho2 + dz * dz
                    dot = dx * cb[b] + dy * sb[b]
                    cos2 = dot * dot / rho2 if rho2 > 0.0 else 1.0
                    den = (1.0 - cos2) * sideb[b] + cz * cos2 if kind == RCS_ELLIPSOID else 1.0
                    if r2 > 0.0:
                        log_sigma = (rc[3] - 2.0 * math.log(den) if kind == RCS_ELLIPSOID
                                     else rc[0])
                        z = c1[j] * (log_c2[j] + 2.0 * math.log(r2) - log_sigma)
                        q[b] = math.exp(min(z, _Z_MAX))
                    else:
                        q[b] = 0.0  # at the radar: P_t = 1
            # eq. 7: P_t = 1 / (1 + e^z); eq. 8: P_D = P_t (1 + m + ... + m^(s-1)), m = 1 - P_t
            if scans == 1:
                for b in range(nb):
                    ez = min(q[b], _EZ_MAX)
                    p_t = 1.0 / (1.0 + ez)
                    p[b] = p_t
                    q[b] = ez * p_t
            elif scans == 2:
                for b in range(nb):
                    ez = min(q[b], _EZ_MAX)
                    p_t = 1.0 / (1.0 + ez)
                    mm = ez * p_t
                    p[b] = p_t * (1.0 + mm)
                    q[b] = mm * mm
            elif scans == 3:
                for b in range(nb):
                    ez = min(q[b], _EZ_MAX)
                    p_t = 1.0 / (1.0 + ez)
                    mm = ez * p_t
                    p[b] = p_t * (1.0 + mm + mm * mm)
                    q[b] = mm * mm * mm
            else:
                for b in range(nb):
                    ez = min(q[b], _EZ_MAX)
                    p_t = 1.0 / (1.0 + ez)
                    mm = ez * p_t
                    acc = 1.0
                    mp = 1.0
                    for _ in range(scans - 1):
                        mp *= mm
                        acc += mp
                    p[b] = p_t * acc
                    q[b] = mp * mm  # m^s = 1 - P_D
            if want_pd:
                for b in range(nb):
                    out_pd[lo + b, j] = p[b]
                if not want_tail:
                    continue
            if per_point:  # an inactive radar neither detects nor counts
                for b in range(nb):
                    on = act[lo + b, j]
                    p[b] = p[b] if on else 0.0
                    q[b] = q[b] if on else 1.0
            # eq. 12: T[k] = P(at least k detect) <- q T[k] + p T[k - 1], for the k that
            # can still reach the K0 read at the end (too few radars remain below k_low)
            k_low = max(1, kmin - (m - 1 - j))
            for k in range(min(j + 1, kmax), k_low - 1, -1):
                for b in range(nb):
                    tail[k, b] = q[b] * tail[k, b] + p[b] * tail[k - 1, b]
        if want_tail:
            for k in range(kmax + 1):
                for b in range(nb):
                    out_tail[k, lo + b] = tail[k, b]
        elif not want_pd:
            _block_out(tail, k0b, lo, nb, margin, out)


@_njit
def _fuse_kernel(p_d, act, k0_table, margin, out):
    n, m = p_d.shape[0], p_d.shape[1]
    per_point = act.shape[0] > 1
    p, q = np.empty(_B), np.empty(_B)
    tail = np.empty((m + 1, _B))
    k0b = np.empty(_B, dtype=np.int64)
    for lo in range(0, n, _B):
        nb = min(_B, n - lo)
        kmax, kmin = _block_start(act, lo, nb, per_point, k0_table, margin, k0b, tail)
        if kmax == 0:
            _block_out(tail, k0b, lo, nb, margin, out)
            continue
        for j in range(m):
            for b in range(nb):
                on = act[lo + b, j] if per_point else act[0, j]
                v = min(max(p_d[lo + b, j], 0.0), 1.0)
                p[b] = v if on else 0.0
                q[b] = 1.0 - v if on else 1.0
            k_low = max(1, kmin - (m - 1 - j))
            for k in range(min(j + 1, kmax), k_low - 1, -1):
                for b in range(nb):
                    tail[k, b] = q[b] * tail[k, b] + p[b] * tail[k - 1, b]
        _block_out(tail, k0b, lo, nb, margin, out)


_TAIL_CHUNK = 256  # points per pass of :func:`_tails_add_kernel`: its rows stay in cache


@_njit
def _tails_add_kernel(tail, p_cols, k_top):
    """Fold radars into the "at least k" probabilities of every point: ``tail`` (K + 1, P),
    row k = P(S >= k) (row 0 = 1); ``p_cols`` (P, J) Fortran order, a P_D column per radar;
    rows 1..k_top updated, T[k] <- (1 - p) T[k] + p T[k - 1]."""
    n, n_cols = p_cols.shape[0], p_cols.shape[1]
    pb, qb = np.empty(_TAIL_CHUNK), np.empty(_TAIL_CHUNK)
    for lo in range(0, n, _TAIL_CHUNK):
        nc = min(_TAIL_CHUNK, n - lo)
        for j in range(n_cols):
            for i in range(nc):
                p = min(max(p_cols[lo + i, j], 0.0), 1.0)
                pb[i] = p
                qb[i] = 1.0 - p
            for k in range(k_top, 0, -1):
                for i in range(nc):
                    tail[k, lo + i] = qb[i] * tail[k, lo + i] + pb[i] * tail[k - 1, lo + i]


# --------------------------------------------------------------------------- array wrappers
class Sites:
    """The radar constants as the kernel takes them (positions in metres), for ``n`` radars.
    Subsets (:meth:`active`) and c2 / sigma scalings (:meth:`c2k`) are kept once made: a
    planner asks for the same few many times."""

    __slots__ = ("_c2k", "_subsets", "c1", "c2", "log_c2", "n1", "rx", "ry", "rz", "xyz_m")
    _KEEP = 16  # subsets kept per Sites

    def __init__(self, xyz_m, c1, c2):
        self.xyz_m = np.asarray(xyz_m, dtype=float).reshape(-1, 3)
        self.rx, self.ry, self.rz = (_c(self.xyz_m[:, k]) for k in range(3))
        self.c1 = _c(np.asarray(c1, dtype=float).reshape(-1))
        self.c2 = _c(np.asarray(c2, dtype=float).reshape(-1))
        self.n1 = integer_c1(self.c1)
        with np.errstate(divide="ignore"):
            self.log_c2 = np.log(self.c2)
        self._subsets: dict = {}
        self._c2k: dict = {}

    def take(self, idx) -> Sites:
        """The radars at ``idx`` (indices or a boolean mask)."""
        return Sites(self.xyz_m[idx], self.c1[idx], self.c2[idx])

    def active(self, mask) -> Sites:
        """The radars where the boolean (M,) ``mask`` is true (kept for the next call)."""
        key = mask.tobytes()
        hit = self._subsets.get(key)
        if hit is None:
            if len(self._subsets) >= self._KEEP:
                self._subsets.pop(next(iter(self._subsets)))
            hit = self._subsets[key] = self.take(mask)
        return hit

    def c2k(self, scale: float) -> np.ndarray:
        """c2 / scale per radar (eq. 7's c2 over the RCS model's :attr:`Rcs.scale`)."""
        hit = self._c2k.get(scale)
        if hit is None:
            hit = self._c2k[scale] = _c(self.c2 / scale)
        return hit

    def __len__(self) -> int:
        return len(self.c1)


def _c(x, dtype=np.float64) -> np.ndarray:
    """C-contiguous and writable (a read-only array would be another numba specialisation)."""
    return np.require(x, dtype=dtype, requirements=("C", "W"))


def _points(points_km, course_rad, roll_rad):
    pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
    n = pts.shape[0]
    pts_m = _c(pts * 1000.0)
    course = _c(np.broadcast_to(np.asarray(course_rad, dtype=float).reshape(-1), (n,)))
    roll = _c(np.broadcast_to(np.asarray(roll_rad, dtype=float).reshape(-1), (n,)))
    return pts_m, course, roll


def _mask(active, n: int, m: int) -> np.ndarray:
    """The active mask as (1, M) or (P, M) C-contiguous booleans."""
    if active is None:
        return np.ones((1, m), dtype=np.bool_)
    a = np.asarray(active, dtype=np.bool_)
    if a.ndim == 1:
        if a.shape[0] != m:
            raise ValueError(f"active has {a.shape[0]} entries for {m} radars")
        return _c(a.reshape(1, m), np.bool_)
    a = np.broadcast_to(a, (n, m))
    if n == 1 or a.strides[0] == 0:
        return _c(a[:1], np.bool_)
    return _c(a, np.bool_)


def k0_table(fusion, m: int) -> np.ndarray:
    """K0 (eq. 9, or the fixed k0) for each active count 0..m, as the kernel looks it up."""
    return _c(np.asarray(fusion.threshold(np.arange(m + 1))), np.int64)


_NO_PD = np.empty((0, 0))
_ALL_ON = np.ones((1, 1), dtype=np.bool_)  # the mask of a compacted net: its one row, all on


def _margin(margin: float, cap: float) -> tuple:
    """The kernels' pop-up margin argument: (a, cap), floats."""
    return (float(margin), float(cap))


def _call(sites: Sites, rcs: Rcs, scans: int, pts_m, course, roll, act, k0s, out, out_pd,
          out_tail=_NO_PD, margin: tuple = (0.0, 1.0)):
    if scans < 1:
        raise ValueError(f"scans must be >= 1, got {scans}")
    _chain_kernel(pts_m, course, roll, sites.rx, sites.ry, sites.rz, sites.c1, sites.n1,
                  sites.log_c2, sites.c2k(rcs.scale), act, k0s, margin, rcs.kind, rcs.rc,
                  int(scans), out, out_pd, out_tail)


def p_net(sites: Sites, rcs: Rcs, scans: int, k0s, points_km, course_rad, roll_rad,
          active=None, margin: float = 0.0, margin_cap: float = 1.0) -> np.ndarray:
    """P_Net of eq. 12 at P points (km; course and roll in rad, (P,) or scalars) against the
    ``sites``, RCS model ``rcs`` (:func:`rcs_parameters`), ``scans`` of eq. 8 and K0 per
    active count ``k0s`` (:func:`k0_table`). ``active``: None (all), (M,) or (P, M) booleans.
    ``margin`` > 0 adds ``margin`` x P(exactly K0 - 1 detect) where K0 >= 2, lifting no
    value above ``margin_cap`` (:func:`~.fusion.rank_k_probability`)."""
    pts_m, course, roll = _points(points_km, course_rad, roll_rad)
    n, m = pts_m.shape[0], len(sites)
    out = np.zeros(n)
    if n == 0 or m == 0:
        return out
    act = _mask(active, n, m)
    if act.shape[0] == 1:  # one mask for every point: only the active radars are passed
        if not act.all():
            sites = sites.active(act[0])
            if len(sites) == 0:
                return out
        act = _ALL_ON  # the kernel reads only whether it has one row (m is the sites')
    _call(sites, rcs, scans, pts_m, course, roll, act, _c(k0s, np.int64), out, _NO_PD,
          margin=_margin(margin, margin_cap))
    return out


def p_d_matrix(sites: Sites, rcs: Rcs, scans: int, points_km, course_rad,
               roll_rad, out=None) -> np.ndarray:
    """P_D of eq. 8, (P, M): each of the ``sites`` at each point (arguments as :func:`p_net`);
    into ``out`` if given (a (P, M) C- or Fortran-contiguous array)."""
    pts_m, course, roll = _points(points_km, course_rad, roll_rad)
    if out is None:
        out = np.empty((pts_m.shape[0], len(sites)))
    elif out.shape != (pts_m.shape[0], len(sites)) or not (
            out.flags.c_contiguous or out.flags.f_contiguous):
        raise ValueError(f"out must be a contiguous ({pts_m.shape[0]}, {len(sites)}) array")
    if out.size:
        _call(sites, rcs, scans, pts_m, course, roll, _ALL_ON,
              np.zeros(len(sites) + 1, dtype=np.int64), np.empty(0), out)
    return out


def p_d_and_tails(sites: Sites, rcs: Rcs, scans: int, points_km, course_rad, roll_rad,
                  out_pd, out_tail) -> None:
    """P_D of each of the ``sites`` into ``out_pd`` (P, M, C or Fortran order) and, in the
    same pass, into ``out_tail`` (K + 1, P) every "at least k" probability over them (as
    :func:`tails_add` from :func:`new_tails` would give): a sample set's first picture in
    planning/pd_cache.py at about the cost of :func:`p_net`."""
    pts_m, course, roll = _points(points_km, course_rad, roll_rad)
    n = pts_m.shape[0]
    if out_pd.shape != (n, len(sites)) or out_tail.shape[1] != n:
        raise ValueError("out_pd must be (P, M) and out_tail (K + 1, P)")
    if n and len(sites):
        _call(sites, rcs, scans, pts_m, course, roll, _ALL_ON,
              np.zeros(len(sites) + 1, dtype=np.int64), np.empty(0), out_pd, out_tail)
    else:
        out_tail[:] = 0.0
        out_tail[0] = 1.0


def fuse(p_d, active, k0s, margin: float = 0.0, margin_cap: float = 1.0) -> np.ndarray:
    """Eq. 12 from P_D (P, M): the probability that at least K0 of the active radars detect,
    K0 = ``k0s[number active]`` (with ``margin``, ``margin_cap`` as in :func:`p_net`).
    ``active``: None (all), (M,) or (P, M) booleans."""
    p_d = np.asarray(p_d, dtype=np.float64)
    if not (p_d.flags.f_contiguous and p_d.flags.writeable):  # columns kept (pd_cache) or rows
        p_d = _c(p_d)
    if p_d.ndim != 2:
        raise ValueError(f"p_d must be (P, M), got shape {p_d.shape}")
    n, m = p_d.shape
    out = np.zeros(n)
    if n == 0 or m == 0:
        return out
    _fuse_kernel(p_d, _mask(active, n, m), _c(k0s, np.int64), _margin(margin, margin_cap), out)
    return out


def tails_add(tail, p_cols) -> None:
    """Fold P_D columns ``p_cols`` (P, J) into ``tail`` (K + 1, P) in place: row k is the
    probability that at least k of the radars folded so far detect (eq. 12 for K0 = k), row
    0 is 1. O(J K) per point: a pop-up added to kept tails costs one radar, not the net."""
    p_cols = np.asarray(p_cols, dtype=np.float64)
    if not (p_cols.flags.f_contiguous and p_cols.flags.writeable):
        p_cols = np.require(p_cols, requirements=("F", "W"))
    if tail.shape[0] > 1 and p_cols.size:
        _tails_add_kernel(tail, p_cols, tail.shape[0] - 1)


def new_tails(k_max: int, n: int) -> np.ndarray:
    """Tails of no radar for ``n`` points, rows 0..k_max: P(S >= 0) = 1, P(S >= k) = 0."""
    tail = np.zeros((k_max + 1, n))
    tail[0] = 1.0
    return tail


def on_warm_up(fn) -> None:
    """Have :func:`warm_up` also call ``fn()`` (the compiled kernels of the layers above this
    one, which it cannot import); called at once if the warm-up is already done."""
    _warm_hooks.append(fn)
    if _warm_s is not None and numba is not None:
        fn()


def warm_up() -> float:
    """Compile, or load from numba's cache, every specialisation the planners use, on tiny
    inputs (and the kernels registered by :func:`on_warm_up`); the seconds it took. Once done
    in this process (or without numba): 0.0 at once."""
    global _warm_s
    if numba is None:
        return 0.0
    if _warm_s is not None:
        return 0.0
    t = time.perf_counter()  # wall: reports the warm-up's cost
    sites = Sites([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0]], [2.0, 1.5], [1e-17, 1e-17])
    k0s = np.array([0, 1, 2], dtype=np.int64)
    pts = np.array([[0.5, 0.5, 1.0], [2.0, 0.0, 1.0]])
    for rcs in (ellipsoid(0.3, 0.2, 1.0), constant(1.0)):
        p_net(sites, rcs, 3, k0s, pts, 0.1, 0.2)
        p_net(sites, rcs, 3, k0s, pts, 0.1, 0.2, np.array([[True, False], [True, True]]))
        p_d_matrix(sites, rcs, 3, pts, 0.1, 0.2)
        p_d_matrix(sites, rcs, 3, pts, 0.1, 0.2, out=np.empty((2, 2), order="F"))
    for order in "CF":
        p_d_and_tails(sites, ellipsoid(0.3, 0.2, 1.0), 3, pts, 0.1, 0.2,
                      np.empty((2, 2), order=order), new_tails(3, 2))
    tails = new_tails(2, 3)
    tails_add(tails, np.full((3, 2), 0.5, order="F"))
    tails_add(tails, np.full((3, 1), 0.5))  # one column: C and F at once, typed C
    for order in "CF":
        fuse(np.full((3, 2), 0.5, order=order), None, k0s)
        fuse(np.full((3, 2), 0.5, order=order), np.array([[True, False]] * 3), k0s)
    for fn in _warm_hooks:
        fn()
    _warm_s = time.perf_counter() - t  # wall: (see above)
    return _warm_s
