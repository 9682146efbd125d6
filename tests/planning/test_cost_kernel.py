"""The compiled cost model, lattice h and search h (planning/_cost_kernel.py) against their
numpy reference paths."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.physics import kernel
from stealth_onboard.planning._cost_to_go import LatticeCostToGo
from stealth_onboard.planning.cost import CostModel
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.pd_cache import PdCache
from stealth_onboard.scenario import load_scenario, problem_from_scenario

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba not importable")

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


@pytest.fixture(scope="module")
def problem():
    return problem_from_scenario(load_scenario(MISSIONS / "scenario3.yaml"))


def _rel(a, b, rel=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    bad = np.abs(a - b) > rel * np.maximum(np.abs(a), np.abs(b)) + 1e-300
    assert not bad.any(), f"{bad.sum()} of {bad.size} differ: {a[bad][:3]} vs {b[bad][:3]}"


def _edges(n=600, seed=0):
    """Edges of every kind: turns both ways up to 170 deg, straight on (and within the 0.5 deg
    of it), zero and short lengths, climbs, from inside and outside the net."""
    rng = np.random.default_rng(seed)
    p0 = np.c_[rng.uniform(-2, 27, (n, 2)), rng.uniform(0.5, 3, n)]
    leg = rng.uniform(-math.pi, math.pi, n)
    length = rng.uniform(0.05, 6.0, n)
    length[:8] = 0.0
    p1 = p0 + np.c_[length * np.cos(leg), length * np.sin(leg), rng.uniform(-0.6, 0.6, n)]
    turn = rng.choice([0.0, 0.004, -0.004, 0.26, -0.52, 1.05, -1.05, 2.97], n)
    turn = turn + rng.uniform(-0.05, 0.05, n) * (turn != 0)
    return p0, p1, leg - turn


@pytest.mark.parametrize("n_samples", [None, 3, 11])
def test_compiled_edges_equal_the_numpy_reference(problem, n_samples):
    model = CostModel(problem, backend="numba")
    assert model.compiled and not CostModel(problem, backend="numpy").compiled
    p0, p1, c_in = _edges()
    got = model.edges(p0, p1, c_in, n_samples=n_samples)
    ref = model.edges_numpy(p0, p1, c_in, n_samples=n_samples)
    for f in ("cost", "length_km", "turn_rad", "p_mean", "p_max"):
        _rel(getattr(got, f), getattr(ref, f))
    assert (ref.p_max > 0.4).any() and (ref.p_max < 1e-6).any()  # near and far from radars


def test_compiled_start_edges_and_goal_distance_term_equal_the_reference(problem):
    weighted = dataclasses.replace(problem, weights=dataclasses.replace(
        problem.weights, goal_distance=0.01))
    p0, p1, _ = _edges(200, seed=3)
    for prob in (problem, weighted):
        got = CostModel(prob, backend="numba").start_edges(p0[0], 0.3, p1)
        ref = CostModel(prob, backend="numpy").start_edges(p0[0], 0.3, p1)
        _rel(got.cost, ref.cost)
        _rel(got.p_max, ref.p_max)


def test_compiled_edges_of_an_empty_batch(problem):
    e = CostModel(problem, backend="numba").edges(np.empty((0, 3)), np.empty((0, 3)), [])
    assert e.cost.shape == (0,)


def _lattice(problem, **kw):
    return LatticeCostToGo(problem, 3.0, np.deg2rad([-60, -30, 0, 30, 60]), 0.2, 12, 1.0,
                           levels=2, **kw)


@pytest.mark.parametrize("samples", [1, 4])
def test_compiled_lattice_equals_the_scipy_reference(problem, samples):
    graphs = {}
    got = _lattice(problem, backend="numba", graph_cache=graphs, course_samples=samples)
    ref = _lattice(problem, backend="numpy", course_samples=samples)
    assert np.array_equal(got.values, ref.values)  # the same sums on the same graph
    assert len(graphs) == 1
    # a pop-up: the kept graph (moves, threat-free cost-to-go) serves the new picture
    act = np.ones(len(problem.net), dtype=bool)
    popped = dataclasses.replace(problem, active=act)
    again = _lattice(popped, backend="numba", graph_cache=graphs, pd_cache=PdCache(),
                     course_samples=samples)
    assert len(graphs) == 1
    assert np.array_equal(again.values,
                          _lattice(popped, backend="numpy", course_samples=samples).values)
    assert not np.array_equal(again.values, got.values)


@pytest.mark.parametrize("samples", [1, 2, 4, 3])
def test_each_course_bin_is_priced_at_its_worst_course(problem, samples):
    """A bin's table entry is the highest P_Net over ``samples`` courses per bin spacing
    within half a bin of its centre (an even count: both edges too), level and banked; 1 is
    the centre alone. The ground radars of scenario 3: only the top altitude is tabled."""
    field = _lattice(problem, backend="numba", course_samples=samples, pd_cache=PdCache())
    nodes = np.c_[np.repeat(np.linspace(0, 25, 26), 26), np.tile(np.linspace(0, 25, 26), 26),
                  np.full(26 * 26, 3.0)]
    bank = problem.limits.max_roll_rad
    offsets = (field.bin / samples) * np.arange(-(samples // 2), samples // 2 + 1)
    for table, roll in zip(field.tables, (0.0, -bank, bank), strict=True):
        for k in (0, 5, 11):
            want = np.max([problem.p_net(nodes, np.full(len(nodes), 0.2 + k * field.bin + o),
                                         roll) for o in offsets], axis=0)
            _rel(table[k], want)
    if samples > 1:  # the worst course is not the centre's everywhere near the radars
        centre = _lattice(problem, backend="numba")
        assert (field.tables[0] > centre.tables[0] + 0.05).any()
        assert np.all(field.tables[0] >= centre.tables[0] * (1 - 1e-9))
    with pytest.raises(ValueError, match="course_samples"):
        _lattice(problem, course_samples=0)


def test_lattice_tables_only_the_top_altitude_when_the_radars_are_below(problem):
    """Radars on the ground: P_Net falls with altitude, so the envelope is the top table; a
    radar above the lowest altitude keeps every altitude tabled."""
    calls = []

    class Counting:
        def __getattr__(self, name):
            return getattr(problem, name)

        def p_net(self, pts, crs, roll):
            calls.append(float(pts[0, 2]))
            return problem.p_net(pts, crs, roll)

    _lattice(Counting(), backend="numba")
    assert sorted(set(calls)) == [3.0]
    # the same envelope as every altitude's minimum
    top = _lattice(problem, backend="numba")
    sites = list(problem.net.sites)
    sites[0] = dataclasses.replace(sites[0], z_km=0.5)
    net = type(problem.net)(tuple(sites), problem.net.rcs, problem.net.scans,
                            problem.net.fusion)
    raised = dataclasses.replace(problem, net=net)
    calls.clear()

    class CountingRaised(Counting):
        def __getattr__(self, name):
            return getattr(raised, name)

        def p_net(self, pts, crs, roll):
            calls.append(float(pts[0, 2]))
            return raised.p_net(pts, crs, roll)

    _lattice(CountingRaised(), backend="numba")
    assert sorted(set(calls)) == [0.0, 2.0, 3.0]
    # on the ground net: the top table equals the minimum over the three altitudes
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 25, (3000, 2))
    crs, roll = rng.uniform(-3, 3, 3000), rng.choice([0.0, 0.78, -0.78], 3000)
    p = [problem.p_net(np.c_[xy, np.full(3000, z)], crs, roll) for z in (0.0, 2.0, 3.0)]
    assert np.array_equal(np.minimum(np.minimum(p[0], p[1]), p[2]), p[2])
    assert top.values.shape == (26, 26, 12)


def test_compiled_search_h_equals_the_numpy_h(problem):
    planner = ImprovedAStar()
    wp = planner.plan(problem).waypoints_km
    assert planner._model.compiled
    rng = np.random.default_rng(2)
    # random states, and the route's own (where h was learned: random ones may miss every key)
    d = np.diff(wp, axis=0)
    pos = np.r_[np.c_[rng.uniform(-1, 26, (2000, 2)), rng.uniform(0, 3.2, 2000)], wp[1:-1]]
    course = np.r_[rng.uniform(-7, 7, 2000), np.arctan2(d[:-1, 1], d[:-1, 0])]
    got = planner._h(pos, course)
    planner._model.compiled = False
    ref = planner._h(pos, course)
    _rel(got, ref)
    assert np.isfinite(planner.learned_h(pos, course)).any()  # the learned h is in play


def test_compiled_and_numpy_plans_agree(problem):
    """The whole search on both paths: the same route (the compiled path's ulps do not tip
    a choice on scenario 3)."""
    kernel.set_backend("numpy")
    try:
        ref = ImprovedAStar().plan(problem)
    finally:
        kernel.set_backend(None)
    got = ImprovedAStar().plan(problem)
    assert np.allclose(got.waypoints_km, ref.waypoints_km, atol=1e-9)
    _rel(got.cost, ref.cost, rel=1e-9)


def test_route_cost_is_the_sum_of_its_edges_each_with_its_own_samples(problem):
    """route_cost prices its edges in one call per sample count; the total is the flown
    sum edge by edge: the start edge from the start state, each later one from the course
    the vehicle arrives on, with samples_per_km over its own length."""
    from stealth_onboard.planning.cost import route_cost

    model = CostModel(problem)
    rng = np.random.default_rng(3)
    lo, hi = problem.region.lo, problem.region.hi
    for _ in range(30):
        m = int(rng.integers(2, 12))
        wp = np.c_[rng.uniform(lo[0], hi[0], m), rng.uniform(lo[1], hi[1], m),
                   rng.uniform(lo[2], hi[2], m)]
        wp[0] = problem.start_km
        first = model.start_edges(wp[0], problem.start_course_rad, wp[1:2])
        want, course_in = float(first.cost[0]), float(first.course_out[0])
        for i in range(1, m - 1):
            d = wp[i + 1] - wp[i]
            n = model.samples_for(math.hypot(d[0], d[1]))
            want += float(model.edges(wp[i:i + 1], wp[i + 1:i + 2], [course_in],
                                      n_samples=n).cost[0])
            course_in = math.atan2(d[1], d[0])
        _rel(route_cost(problem, wp), want)
