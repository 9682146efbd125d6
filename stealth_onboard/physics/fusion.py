"""Netted-radar rank-K fusion, eq. 9-12.

Each of M radars decides d_j in {0, 1} with probability P_dj of a 1 (eq. 10); the fusion centre
declares a detection when sum d_j >= K0 (eq. 11). Eq. 12 sums over all 2^M decision vectors;
with independent radars that sum is exactly the upper tail of a Poisson-binomial distribution,
P(sum d_j >= K0), which :func:`rank_k_probability` computes by the O(M^2) recursion over radars
instead of enumerating the vectors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


def k0_paper(m, factor: float = 1.5, rounding: Literal["ceil", "round", "floor"] = "ceil"):
    """Detection threshold K0 ~= factor * sqrt(M) (eq. 9), rounded and clipped to [1, M].

    Eq. 9 gives a real number; a count of radars is compared against it in eq. 11, so
    ``sum d_j >= 1.5 sqrt(M)`` is the same as ``sum d_j >= ceil(1.5 sqrt(M))``: ceil is the
    literal reading and the default. M = 0 gives 0 (nothing to fuse).
    """
    m = np.asarray(m)
    raw = factor * np.sqrt(m.astype(float))
    if rounding == "ceil":
        k = np.ceil(raw - 1e-9)  # 1.5 * sqrt(4) = 3 exactly must stay 3
    elif rounding == "round":
        k = np.floor(raw + 0.5)
    else:
        k = np.floor(raw + 1e-9)
    return np.where(m > 0, np.clip(k, 1, np.maximum(m, 1)), 0).astype(int)


def poisson_binomial_pmf(p, axis: int = -1):
    """Distribution of the number of detections: pmf over 0..M of independent Bernoulli(p_j).

    ``p`` has the M radars along ``axis``; the result has M + 1 counts along the last axis.
    """
    p = np.moveaxis(np.asarray(p, dtype=float), axis, 0)  # radars first: contiguous rows
    m = p.shape[0]
    pmf = np.zeros((m + 1, *p.shape[1:]))
    pmf[0] = 1.0
    for j in range(m):
        # counts 0..j+1 are reachable after radar j: shift the detected share up by one
        moved = pmf[: j + 1] * p[j]
        pmf[: j + 1] -= moved
        pmf[1 : j + 2] += moved
    return np.moveaxis(pmf, 0, -1)


def with_margin(p_net, p_below, margin: float, margin_cap: float):
    """``p_net`` (eq. 12, in [0, 1]) plus the pop-up margin: ``margin`` x ``p_below`` (P(exactly
    K0 - 1 detect)), lifting no value above ``margin_cap``. The numpy form of the compiled
    kernel's ``_tail_out``; callers apply it where K0 >= 2."""
    lift = np.minimum(margin * np.maximum(p_below, 0.0), np.maximum(margin_cap - p_net, 0.0))
    return p_net + lift


def rank_k_probability(p_d, k0, margin: float = 0.0, margin_cap: float = 1.0):
    """P_Net of eq. 12: probability that at least K0 of the radars detect.

    ``p_d`` is (..., M); ``k0`` an int or an integer array broadcastable to ``p_d.shape[:-1]``.
    K0 = 0 is what :func:`k0_paper` gives when no radar is active: nothing can detect, so 0.
    K0 > M also gives 0. ``margin`` (the planners' pop-up margin, planning/weights.py) adds
    ``margin`` x P(exactly K0 - 1 detect) where K0 >= 2 (eq. 12 with one more radar that
    detects with probability ``margin``, K0 held), but lifts no value above ``margin_cap``.
    """
    p_d = np.asarray(p_d, dtype=float)
    m = p_d.shape[-1]
    k = np.broadcast_to(np.asarray(k0), p_d.shape[:-1])
    pmf = np.moveaxis(poisson_binomial_pmf(p_d), -1, 0)  # (M + 1, ...)
    # P(S >= k) summed over the upper counts (not 1 - P(S < k), which loses all relative
    # precision when P_Net is small), one contiguous row at a time
    k_values = np.unique(k)
    if k_values.size == 1:  # the usual case: one threshold for every point
        tail = pmf[max(int(k_values[0]), 0):].sum(axis=0)
    else:
        tail = np.zeros(p_d.shape[:-1])
        for count in range(1, m + 1):
            tail += np.where(count >= k, pmf[count], 0.0)
    out = np.clip(tail, 0.0, 1.0)
    if margin > 0.0:
        below = np.take_along_axis(pmf, np.clip(k - 1, 0, m)[None], axis=0)[0]
        out = np.where(k >= 2, with_margin(out, below, margin, margin_cap), out)
    return np.where((k <= 0) | (k > m), 0.0, out)


def rank_k_bruteforce(p_d, k0: int) -> float:
    """Eq. 12 literally: sum over all 2^M decision vectors D_c with R(D_c) = 1. For tests."""
    p = [float(x) for x in p_d]
    total = 0.0
    for mask in range(1 << len(p)):
        n = mask.bit_count()
        if n < k0:
            continue
        prob = 1.0
        for j, pj in enumerate(p):
            prob *= pj if (mask >> j) & 1 else 1.0 - pj
        total += prob
    return total


@dataclass(frozen=True, slots=True)
class FusionRule:
    """How the fusion centre turns local decisions into a net decision (eq. 9-11).

    ``k0=None`` uses eq. 9 on the number of radars *active at that moment*
    (``ceil(factor * sqrt(M))`` clipped to [1, M]), so K0 changes when a pop-up appears; an
    integer fixes K0 (clipped to M): ``k0=1`` is the OR rule, ``k0=M`` the AND rule.
    """

    k0: int | None = None
    factor: float = 1.5
    rounding: Literal["ceil", "round", "floor"] = "ceil"

    def threshold(self, m_active):
        m = np.asarray(m_active)
        if self.k0 is None:
            return k0_paper(m, self.factor, self.rounding)
        return np.where(m > 0, np.minimum(self.k0, np.maximum(m, 1)), 0).astype(int)

    def describe(self) -> dict:
        return {"rule": "rank_k", "k0": "auto" if self.k0 is None else self.k0,
                "factor": self.factor, "rounding": self.rounding}
