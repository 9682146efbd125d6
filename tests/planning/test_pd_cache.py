"""P_D columns kept across threat pictures (planning/pd_cache.py)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.physics import kernel
from stealth_onboard.physics.detection import NettedRadar
from stealth_onboard.planning._cost_to_go import LatticeCostToGo
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.pd_cache import PdCache
from stealth_onboard.scenario import load_scenario, problem_from_scenario

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba not importable")

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _rel(a, b, rel=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    assert np.all(np.abs(a - b) <= rel * np.maximum(np.abs(a), np.abs(b)) + 1e-300)


def _samples(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-5, 30, (n, 2)), rng.uniform(0, 3, n)]
    return pts, rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.8, 0.8, n)


def test_pop_up_moved_and_withdrawn_radars_equal_a_fresh_evaluation():
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    net = sc.net
    pts, course, roll = _samples()
    cache = PdCache()
    known = ~sc.popup_mask  # the ten known radars
    p0 = cache.p_net("s", net, known, pts, course, roll)
    _rel(p0, net.p_net(pts, course, roll, known))
    assert cache.stats.columns_computed == 10
    # a pop-up: one more radar; K0 goes from ceil(1.5 sqrt 10) = 5 to 5, then 6 at 12
    popped = known.copy()
    popped[np.flatnonzero(sc.popup_mask)[0]] = True
    p1 = cache.p_net("s", net, popped, pts, course, roll)
    _rel(p1, net.p_net(pts, course, roll, popped))
    assert cache.stats.columns_computed == 11 and cache.stats.columns_reused == 10
    assert cache.stats.tails_rebuilt == 0  # the pop-up was folded into the kept tails
    two = popped.copy()
    two[np.flatnonzero(sc.popup_mask)[1]] = True
    _rel(cache.p_net("s", net, two, pts, course, roll), net.p_net(pts, course, roll, two))
    assert cache.stats.columns_computed == 12
    # a radar moved (a new net: same id, new position) and one withdrawn
    sites = list(net.sites)
    sites[3] = dataclasses.replace(sites[3], x_km=sites[3].x_km + 2.0)
    moved = NettedRadar(tuple(sites), net.rcs, net.scans, net.fusion)
    withdrawn = two.copy()
    withdrawn[5] = False
    p2 = cache.p_net("s", moved, withdrawn, pts, course, roll)
    _rel(p2, moved.p_net(pts, course, roll, withdrawn))
    assert cache.stats.columns_computed == 13  # only the moved radar's column
    assert cache.stats.tails_rebuilt == 1  # the tails held the withdrawn and the moved one
    assert not np.allclose(p2, net.p_net(pts, course, roll, withdrawn))  # it did move
    # changed constants are a new column too
    sites[0] = dataclasses.replace(sites[0], c2=sites[0].c2 * 4.0)
    louder = NettedRadar(tuple(sites), net.rcs, net.scans, net.fusion)
    _rel(cache.p_net("s", louder, withdrawn, pts, course, roll),
         louder.p_net(pts, course, roll, withdrawn))
    assert cache.stats.columns_computed == 14
    # nothing active: zeros, no fusion of stale columns
    assert np.all(cache.p_net("s", net, np.zeros(len(net), bool), pts, course, roll) == 0)


def test_memory_bound_and_sample_sets():
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    net, on = sc.net, np.ones(len(sc.net), bool)
    pts, course, roll = _samples(1000)
    one = PdCache()
    one.p_net("one", net, on, pts, course, roll)
    cache = PdCache(max_mib=2.5 * one.nbytes / 2**20)  # room for two sample sets
    for k in range(4):
        _rel(cache.p_net(k, net, on, pts + k, course, roll), net.p_net(pts + k, course, roll))
        assert cache.nbytes <= cache.max_bytes
    assert len(cache) == 2 and cache.stats.evicted == 2
    assert cache.stats.columns_reused == 0  # different keys never share columns
    cache.p_net(3, net, on, pts + 3, course, roll)  # the most recent entries are the kept ones
    assert cache.stats.columns_reused == 13 and cache.stats.evicted == 2
    tiny = PdCache(max_mib=1e-3)  # less than one column: priced directly
    _rel(tiny.p_net("x", net, on, pts, course, roll), net.p_net(pts, course, roll))
    assert tiny.stats.uncached == 1 and len(tiny) == 0


def test_lattice_h_with_the_cache_equals_without():
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    pr = problem_from_scenario(sc)
    cache = PdCache()
    turns = np.deg2rad([-60, -30, 0, 30, 60])
    args = (2.5, turns, 0.3, 12, 1.0)
    LatticeCostToGo(pr, *args, levels=2, pd_cache=cache)
    popped = pr.moved_to(pr.start_km, pr.start_course_rad,
                         active=np.ones(len(pr.net), bool), picture_id=1)
    before = cache.stats.columns_computed
    got = LatticeCostToGo(popped, *args, levels=2, pd_cache=cache)
    fresh = LatticeCostToGo(popped, *args, levels=2)
    np.testing.assert_allclose(got.values, fresh.values, rtol=1e-12, atol=1e-9)
    n_sets = 3 * len(got.tabled)  # three rolls per tabled altitude (the top one: ground radars)
    assert len(got.tabled) == 1
    assert cache.stats.columns_computed - before == 3 * n_sets  # the three pop-ups only


def test_improved_astar_prices_only_the_pop_up_in_its_h_field():
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    pr = problem_from_scenario(sc)
    planner = ImprovedAStar("improved")
    planner.plan(pr)
    stats = planner._pd_cache.stats
    computed = stats.columns_computed
    popped = pr.moved_to(pr.start_km + [2.0, 2.0, 0.0], pr.start_course_rad,
                         active=pr.active | (np.arange(len(pr.net)) == 10), picture_id=1)
    r = planner.replan(popped)
    assert r.status.name == "EXACT"
    sets = computed // int((~sc.popup_mask).sum())
    assert stats.columns_computed - computed == sets  # one new column per sample set


def test_improved_astar_without_the_cache_plans_the_same_routes():
    """``pd_cache_mib=0`` turns the cache off: every picture's tables priced whole (the P_D
    work counted by physics/work.py grows), the same plan and replan."""
    from stealth_onboard.physics import work

    sc = load_scenario(MISSIONS / "scenario3.yaml")
    pr = problem_from_scenario(sc)
    popped = pr.moved_to(pr.start_km + [2.0, 2.0, 0.0], pr.start_course_rad,
                         active=pr.active | (np.arange(len(pr.net)) == 10), picture_id=1)
    routes, pairs = [], []
    for mib in (128.0, 0.0):
        planner = ImprovedAStar("improved", pd_cache_mib=mib)
        assert (planner._pd_cache is None) == (mib == 0)
        planner.plan(pr)
        before = work.done()
        routes.append((planner.replan(popped).waypoints_km, planner._h_grid.values))
        pairs.append(work.done() - before)
    np.testing.assert_allclose(routes[0][0], routes[1][0], atol=1e-9)
    np.testing.assert_allclose(routes[0][1], routes[1][1], rtol=1e-12, atol=1e-9)
    assert pairs[1] > pairs[0]  # without the cache the replan's h prices every radar again


def test_pop_up_margin_from_the_kept_tails_equals_a_fresh_evaluation():
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    net, known = sc.net, ~sc.popup_mask
    pts, course, roll = _samples()
    cache = PdCache()
    for margin in (0.0, 0.2, 0.2, 0.7):  # the same tails serve every margin
        _rel(cache.p_net("s", net, known, pts, course, roll, margin),
             net.p_net(pts, course, roll, known, margin=margin))
        _rel(cache.p_net("s", net, known, pts, course, roll, margin, 0.3),
             net.p_net(pts, course, roll, known, margin=margin, margin_cap=0.3))
    assert cache.stats.columns_computed == 10
    popped = known.copy()
    popped[np.flatnonzero(sc.popup_mask)[0]] = True
    _rel(cache.p_net("s", net, popped, pts, course, roll, 0.2),
         net.p_net(pts, course, roll, popped, margin=0.2))
    assert cache.stats.columns_computed == 11
