"""The compiled look-ahead and edge cache (planning/_search_kernel.py) against the numpy form in
improved_astar.py (``_search_kernel.ENABLED = False`` selects it)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.physics import kernel, work
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning import _search_kernel
from stealth_onboard.planning.improved_astar import ImprovedAStar, _Node
from stealth_onboard.scenario import load_scenario, problem_from_scenario

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba not importable")

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(MISSIONS / "scenario3.yaml")


@pytest.fixture(scope="module")
def problem(scenario):
    return problem_from_scenario(scenario)


@pytest.fixture
def numpy_search():
    """A context switch: inside ``with numpy_search():`` the look-ahead runs in numpy."""

    class Switch:
        def __enter__(self):
            _search_kernel.ENABLED = False

        def __exit__(self, *exc):
            _search_kernel.ENABLED = True

    yield Switch
    _search_kernel.ENABLED = True


def _close(a, b, rel=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert np.array_equal(np.isinf(a), np.isinf(b))
    f = np.isfinite(a)
    bad = np.abs(a[f] - b[f]) > rel * np.maximum(np.abs(a[f]), np.abs(b[f])) + 1e-12
    assert not bad.any(), f"{bad.sum()} differ: {a[f][bad][:3]} vs {b[f][bad][:3]}"


def _roots(planner, problem, n=40, seed=1):
    """The start state, the nodes of the planned route, and random states in the region
    (some next to its edge, on courses out of it, where little or nothing is feasible)."""
    rng = np.random.default_rng(seed)
    start = _Node(problem.start_km.copy(), float(problem.start_course_rad), math.inf)
    roots = [start]
    wp = planner._route
    for i in range(1, len(wp) - 1):
        d = wp[i] - wp[i - 1]
        roots.append(_Node(wp[i].copy(), math.atan2(d[1], d[0]), float(np.hypot(*d[:2]))))
    # a state 0.9 km short of the goal, on course for it: its goal leg is taken whatever
    # route was planned
    g = problem.goal_km - problem.start_km
    toward = math.atan2(g[1], g[0])
    near = problem.goal_km - 0.9 * np.array([math.cos(toward), math.sin(toward), 0.0])
    roots.append(_Node(near, toward, 3.0))
    lo, hi = problem.region.lo, problem.region.hi
    for k in range(n):
        pos = rng.uniform(lo, hi)
        if k % 5 == 0:
            pos[:2] = lo[:2] + 0.3  # a corner, facing out
            course = math.pi + rng.uniform(-0.5, 0.5)
        else:
            course = rng.uniform(-math.pi, math.pi)
        flown = course + rng.choice([0.0, 0.05, -0.08])
        roots.append(_Node(pos, course, float(rng.choice([1.5, 3.0, 6.0])), flown))
    return roots


def _same_lookahead(planner, root, numpy_search, *args):
    got = planner._lookahead_once(root, *args)
    with numpy_search():
        ref = planner._lookahead_once(root, *args)
    assert got.first == ref.first
    assert got.edges == ref.edges
    assert np.array_equal(got.child_ok, ref.child_ok)
    ok = ref.child_ok
    for f in ("child_pos", "child_course", "child_leg", "child_flown"):
        _close(getattr(got, f)[ok], getattr(ref, f)[ok])
    _close(got.child_backed, ref.child_backed)
    _close([got.min_total, got.best_f, got.peak], [ref.min_total, ref.best_f, ref.peak])
    return ref


OPTIONS = [
    {},
    {"beam_width": None},
    {"beam_width": 8, "horizon": 3},
    {"climb_depth": 4, "glide_deg": 10.0, "start_turn": "waypoint", "horizon": 2},
    {"short_step_km": 1.0, "short_step_within_km": 50.0, "peak_rate": 0.0, "horizon": 1},
]


@pytest.mark.parametrize("opts", OPTIONS)
def test_compiled_lookahead_equals_the_numpy_form(problem, numpy_search, opts):
    planner = ImprovedAStar(**opts)
    planner.plan(problem)  # a learned h and a route to look ahead from
    assert _search_kernel.usable(planner) and np.isfinite(planner.table.values).any()
    firsts = set()
    for root in _roots(planner, problem):
        for extra in ((), (0.5 * planner.step_km,)):
            ref = _same_lookahead(planner, root, numpy_search, planner.beam_width,
                                  planner.horizon, extra)
            firsts.add(ref.first)
    # not vacuous: goal legs, ordinary moves and dead ends were all compared
    assert -2 in firsts and None in firsts and len(firsts - {-2, None}) >= 3


def test_compiled_edge_cache_equals_the_dict(problem, numpy_search):
    """Lookups before pricing, later duplicates overwrite, values kept across a table's
    growth: the dict's (cost, p_max) every time, and a repeated batch is not priced again."""
    planner = ImprovedAStar()
    planner.plan(problem)
    planner._edge_cache.clear()
    ctx = _search_kernel._context(planner)
    ctx.table = _search_kernel.EdgeTable(16)  # grows many times below
    rng = np.random.default_rng(4)
    n = 700
    p0 = np.c_[rng.uniform(0, 25, (n, 2)), np.full(n, 3.0)]
    leg = rng.uniform(-math.pi, math.pi, n)
    p1 = p0 + np.c_[3 * np.cos(leg), 3 * np.sin(leg), np.zeros(n)]
    c_in = leg + rng.choice([0.0, 0.26, -0.52], n)
    p0[::7], p1[::7], c_in[::7] = p0[3], p1[3], c_in[3]  # duplicates within the batch
    refs = {}
    for ns in (None, 11):
        got = planner._edges(p0, p1, c_in, ns)
        with numpy_search():
            ref = refs[ns] = planner._edges(p0, p1, c_in, ns)
        assert np.array_equal(got.cost, ref.cost) and np.array_equal(got.p_max, ref.p_max)
    assert len(ctx.table) == 2 * (n - len(range(0, n, 7)))  # index 3 is one of the rest
    before = planner._model.evaluated
    again = planner._edges(p0[::-1], p1[::-1], c_in[::-1], 11)
    assert planner._model.evaluated == before  # all from the table
    assert np.array_equal(again.cost, ref.cost[::-1])
    # the same key from inputs 1e-9 km apart (rounded to 1e-7): both priced in their batch,
    # the later one kept, as by dict.update
    q0 = np.r_[p0[5:6], p0[5:6] + 3e-9]
    fresh = planner._edges(q0, p1[5:7][[0, 0]], c_in[[5, 5]], 7)
    with numpy_search():
        fresh_ref = planner._edges(q0, p1[5:7][[0, 0]], c_in[[5, 5]], 7)
    assert fresh.cost[0] != fresh.cost[1] and np.array_equal(fresh.cost, fresh_ref.cost)
    kept = planner._edges(q0[:1], p1[5:6], c_in[5:6], 7)
    with numpy_search():
        kept_ref = planner._edges(q0[:1], p1[5:6], c_in[5:6], 7)
    assert kept.cost[0] == kept_ref.cost[0] == fresh.cost[1]
    # the default sample count and 11 are different keys, as None and 11 in the dict; the
    # first batch's entries came through the table's growth
    before = planner._model.evaluated
    first = planner._edges(p0, p1, c_in, None)
    assert planner._model.evaluated == before
    assert np.array_equal(first.cost, refs[None].cost)
    assert np.array_equal(first.p_max, refs[None].p_max)
    assert not np.array_equal(first.cost, again.cost[::-1])


def _replan_problem(scenario, problem, route):
    track = sample_route(route, problem.limits, 0.1, start_course_rad=problem.start_course_rad)
    trig = scenario.trigger_times(track.t_s, track.xyz_km)
    i = int(np.searchsorted(track.t_s, float(np.min(trig[scenario.popup_mask]))))
    return problem.moved_to(track.xyz_km[i], float(track.course_rad[i]), t0_s=track.t_s[i],
                            active=trig <= track.t_s[i] + 1e-9, picture_id=1)


def _plan_and_replan(problem, scenario):
    planner = ImprovedAStar()
    w0 = work.done()
    r = planner.plan(problem)
    rr = planner.replan(_replan_problem(scenario, problem, r.waypoints_km))
    return r, rr, work.done() - w0, planner._model.evaluated


@pytest.mark.parametrize("name", ["scenario3", "scenario2"])
def test_compiled_and_numpy_search_give_the_same_routes(name, numpy_search):
    """The whole plan and pop-up replan: the same routes, look-aheads, edges and P_Net work
    (what a WorkBudget counts) on both paths."""
    sc = load_scenario(MISSIONS / f"{name}.yaml")
    pr = problem_from_scenario(sc)
    got = _plan_and_replan(pr, sc)
    with numpy_search():
        ref = _plan_and_replan(pr, sc)
    for g, f in zip(got[:2], ref[:2], strict=True):
        assert np.allclose(g.waypoints_km, f.waypoints_km, rtol=0, atol=1e-9)
        for k in ("expansions", "edges_evaluated", "loops_cut", "backtracks", "trials"):
            assert g.stats[k] == f.stats[k], k
    assert got[2:] == ref[2:]  # P_Net pairs counted, edges priced


def test_a_table_rcs_net_uses_the_numpy_form(problem):
    """An RCS the detection kernel does not compute: the numpy look-ahead, which still plans."""
    from stealth_onboard.physics.rcs import TableRcs

    aspect, roll = np.arange(0.0, 181.0, 10.0), np.array([-60.0, 0.0, 60.0])
    a, r = np.meshgrid(np.radians(aspect), np.radians(roll), indexing="ij")
    table = TableRcs(aspect, roll, problem.net.rcs(a, r))
    net = dataclasses.replace(problem.net, rcs=table)
    planner = ImprovedAStar()
    res = planner.plan(dataclasses.replace(problem, net=net))
    assert not _search_kernel.usable(planner) and "compiled" not in planner._edge_cache
    assert res.status.name == "EXACT"


def test_a_new_picture_prices_its_edges_again(scenario, problem, numpy_search):
    """The edge table is kept between pictures but emptied: after a pop-up, an edge the
    plan priced has the new picture's cost, as the dict (new per picture) gives it."""
    planner = ImprovedAStar()
    r = planner.plan(problem)
    wp = r.waypoints_km
    p0, p1 = wp[1:-2], wp[2:-1]
    c_in = np.arctan2(wp[1:-2, 1] - wp[:-3, 1], wp[1:-2, 0] - wp[:-3, 0])
    old = planner._edges(p0, p1, c_in, 9).cost
    table = planner._edge_table
    assert len(table) > len(p0)
    planner.replan(_replan_problem(scenario, problem, wp))
    assert planner._edge_table is table
    got = planner._edges(p0, p1, c_in, 9).cost
    with numpy_search():
        ref = planner._edges(p0, p1, c_in, 9).cost
    assert np.array_equal(got, ref) and not np.array_equal(got, old)


def test_compiled_lookahead_with_a_pop_up_margin_equals_the_numpy_form(problem, numpy_search):
    """The pop-up margin reaches the compiled pricing as it reaches the numpy one: the same
    look-aheads, and not the margin-free ones."""
    from dataclasses import replace

    margined = replace(problem, weights=replace(problem.weights, popup_margin=0.6))
    bare = replace(problem, weights=replace(problem.weights, popup_margin=0.0))
    planner = ImprovedAStar()
    planner.plan(margined)
    root = _roots(planner, margined, n=0)[0]
    ref = _same_lookahead(planner, root, numpy_search, planner.beam_width, planner.horizon, ())
    other = ImprovedAStar()
    other.plan(bare)
    plain = other._lookahead_once(root, planner.beam_width, planner.horizon, ())
    assert ref.min_total > plain.min_total  # the margin priced the same tree dearer


def test_the_turn_sample_count_is_read_when_priced_not_when_compiled(problem, numpy_search,
                                                                     monkeypatch):
    """``cost.TURN_SAMPLES`` reaches the compiled look-ahead as an argument: a module global
    read inside a compiled function is frozen into numba's on-disk cache, so a changed count
    priced the numpy look-ahead with the new one and the compiled one with the old."""
    from stealth_onboard.planning import cost

    monkeypatch.setattr(cost, "TURN_SAMPLES", 7)
    planner = ImprovedAStar()
    planner.plan(problem)
    for root in _roots(planner, problem, n=10):
        _same_lookahead(planner, root, numpy_search, planner.beam_width, planner.horizon, ())
