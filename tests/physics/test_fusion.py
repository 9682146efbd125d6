"""Rank-K fusion (eq. 9-12) against brute-force enumeration of eq. 12."""

import numpy as np
import pytest

from stealth_onboard.physics.fusion import (
    FusionRule,
    k0_paper,
    poisson_binomial_pmf,
    rank_k_bruteforce,
    rank_k_probability,
)


@pytest.mark.parametrize("m", range(1, 13))
def test_rank_k_matches_enumeration_of_eq12(m):
    rng = np.random.default_rng(m)
    for _ in range(3):
        p = rng.random(m)
        for k in range(1, m + 1):
            assert rank_k_probability(p, k) == pytest.approx(rank_k_bruteforce(p, k), abs=1e-12)


def test_rank_k_vectorised_over_points_with_per_point_k():
    rng = np.random.default_rng(0)
    p = rng.random((50, 7))
    k = rng.integers(1, 8, 50)
    out = rank_k_probability(p, k)
    for i in range(50):
        assert out[i] == pytest.approx(rank_k_bruteforce(p[i], int(k[i])), abs=1e-12)


def test_pmf_sums_to_one_and_edges():
    p = np.array([0.0, 1.0, 0.5])
    pmf = poisson_binomial_pmf(p)
    assert pmf.sum() == pytest.approx(1.0)
    assert pmf.tolist() == pytest.approx([0.0, 0.5, 0.5, 0.0])
    assert rank_k_probability(p, 0) == 0.0  # no threshold: nothing to fuse
    assert rank_k_probability(p, 4) == 0.0  # K0 > M


def test_k0_eq9():
    # K0 = ceil(1.5 sqrt(M)) clipped to [1, M]
    assert k0_paper(np.array([0, 1, 2, 3, 4, 8, 13])).tolist() == [0, 1, 2, 3, 3, 5, 6]
    assert k0_paper(4, rounding="round").item() == 3
    assert k0_paper(8, rounding="floor").item() == 4


def test_fusion_rule_counts_active_radars_only():
    rule = FusionRule()
    assert rule.threshold(np.array([4, 5])).tolist() == [3, 4]  # a pop-up raises K0
    assert FusionRule(k0=2).threshold(np.array([1, 6])).tolist() == [1, 2]
