"""D* baseline (Stentz's original D* on a 3D grid): known answers, Dijkstra equality, repair
equal to a fresh search, termination, and the three paper scenarios (turn-limit breaches
only, P_h below the straight line's).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits, check_route
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning.cost import CostModel
from stealth_onboard.planning.dstar import CLOSED, DStar, simplify_collinear
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import Deadline, ExpansionCap
from stealth_onboard.scenario import Region, load_scenario, problem_from_scenario
from tests._clocks import TickingClock

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def radar(rid, x, y, r50_km=4.0):
    return RadarSite(rid, x, y, 0.0, 1.5, c2_for_r50(1.0, r50_km * 1000.0))


def small_problem(sites=(), active=None, start=(1.0, 4.0, 1.0), goal=(11.0, 4.0, 1.0),
                  region=((0, 12), (0, 8), (0, 2)), course=0.0):
    net = NettedRadar(tuple(sites), ConstantRcs(1.0))
    act = np.ones(len(sites), bool) if active is None else np.asarray(active, bool)
    return PlanningProblem(start_km=start, start_course_rad=course, goal_km=goal,
                           limits=VehicleLimits(), region=Region(*region), net=net,
                           active=act)


def dijkstra_h(ds: DStar) -> np.ndarray:
    """Cost to the goal of every grid node on D*'s own arc costs (reverse-graph Dijkstra)."""
    return dijkstra(ds.cost_matrix().T.tocsr(), indices=ds.goal)


def chain_cost(ds: DStar, states) -> float:
    nbr = ds.grid.nbr
    total = 0.0
    for a, b in itertools.pairwise(states):
        d = int(np.flatnonzero(nbr[a] == b)[0])
        total += ds._cost[a, d]
    return total


def peak_p(problem, waypoints):
    tr = sample_route(waypoints, problem.limits, spacing_km=0.1)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


# ------------------------------------------------------------------------- grid


def test_grid_arcs_are_26_neighbourhood_without_vertical():
    ds = DStar()
    r = ds.plan(small_problem())
    g = ds.grid
    assert r.status is PlannerStatus.EXACT
    assert g.shape == (13, 9, 5) and g.d == 24
    assert not np.any(np.all(g.offsets[:, :2] == 0, axis=1))  # no pure vertical arcs
    assert np.array_equal(g.offsets[g.opposite], -g.offsets)
    interior = g.n // 2
    assert np.all(g.nbr[interior] >= 0)
    assert DStar(horizontal=16).plan(small_problem()).stats["arcs_per_node"] == 48


def test_registry_builds_dstar():
    assert make_planner("dstar", res_xy_km=2.0).name == "dstar"


def test_simplify_collinear_keeps_corners():
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 1.0]])
    assert np.array_equal(simplify_collinear(pts), pts[[0, 2, 3, 4]])


# ----------------------------------------------------------------- known answers


def test_no_threats_gives_the_straight_route():
    p = small_problem(start=(1.0, 1.0, 1.0), goal=(7.0, 7.0, 1.0))
    ds = DStar()
    r = ds.plan(p)
    assert r.status is PlannerStatus.EXACT
    assert r.stats["h_start"] == pytest.approx(6 * np.sqrt(2.0), rel=1e-12)  # length only
    raw = r.stats["raw_route_km"]
    assert len(raw) == 7 and np.allclose(raw[:, 0], raw[:, 1])  # the diagonal, seen from above
    assert r.length_km >= 6 * np.sqrt(2.0) - 1e-9
    # the cost model prices horizontal length only, so climbs are free: on equal costs the
    # grid route may wander in altitude (a tie, not a better route); it stays within limits
    viol = check_route(r.waypoints_km, p.limits, p.region, p.start_course_rad)
    assert not [v for v in viol if v.kind in ("pitch", "region", "heading_change")]


def test_strong_radar_is_gone_around():
    p = small_problem(sites=[radar("R", 6.0, 4.0, r50_km=3.0)])
    r = DStar().plan(p)
    assert r.status is PlannerStatus.EXACT
    straight = np.array([p.start_km, p.goal_km])
    assert peak_p(p, r.waypoints_km) < 0.5 * peak_p(p, straight)
    raw = r.stats["raw_route_km"]
    assert np.min(np.hypot(raw[:, 0] - 6.0, raw[:, 1] - 4.0)) >= 2.0
    assert r.length_km > 10.5
    assert np.allclose(r.waypoints_km[0], p.start_km) and np.allclose(r.waypoints_km[-1],
                                                                      p.goal_km)


def test_initial_search_equals_dijkstra_on_the_same_arc_costs():
    p = small_problem(sites=[radar("A", 4.0, 3.0), radar("B", 8.0, 6.0)],
                      start=(0.5, 0.3, 0.2), goal=(11.6, 7.7, 1.7))
    ds = DStar()
    r = ds.plan(p)
    s = ds.grid.nearest(p.start_km)
    dist = dijkstra_h(ds)
    assert ds.h[s] == pytest.approx(dist[s], rel=1e-12, abs=0)
    assert chain_cost(ds, r.stats["grid_states"]) == pytest.approx(dist[s], rel=1e-12)
    # every state D* closed has its Dijkstra cost
    closed = np.flatnonzero(np.array(ds.t) == CLOSED)
    assert np.allclose(np.array(ds.h)[closed], dist[closed], rtol=1e-12, atol=0)
    # the route starts at the exact start and ends at the exact goal, off the grid
    assert np.allclose(r.waypoints_km[0], p.start_km) and np.allclose(r.waypoints_km[-1],
                                                                      p.goal_km)


def test_arc_costs_are_the_shared_cost_model_with_no_turn():
    p = small_problem(sites=[radar("A", 4.0, 3.0)])
    ds = DStar()
    ds.plan(p)
    g = ds.grid
    x, d, y = ds._arc_x[::97], ds._arc_d[::97], ds._arc_y[::97]
    p0, p1 = g.xyz[x], g.xyz[y]
    course = np.arctan2(p1[:, 1] - p0[:, 1], p1[:, 0] - p0[:, 0])
    model = CostModel(p)
    n = model.samples_for(float(np.hypot(*g.step[:2])))
    ec = model.edges(p0, p1, course, n_samples=n)
    assert np.allclose(ec.turn_rad, 0.0)
    assert np.array_equal(ds._cost[x, d], ec.cost)


# ------------------------------------------------------------------------ repair


def test_random_cost_changes_repaired_equal_dijkstra_and_a_fresh_search():
    rng = np.random.default_rng(7)
    p = small_problem(sites=[radar("A", 4.0, 3.0), radar("B", 8.0, 6.0)])
    ds = DStar(res_xy_km=1.0, res_z_km=1.0)
    ds.plan(p)
    arcs = np.flatnonzero(ds.grid.nbr.ravel() >= 0)
    for _ in range(12):
        cost = ds._cost.copy()
        pick = rng.choice(arcs, size=int(rng.integers(1, 400)), replace=False)
        cost.ravel()[pick] *= rng.uniform(0.1, 15.0, size=len(pick))  # rises and falls
        ds.install_costs(cost)
        s = int(rng.integers(ds.grid.n))  # the vehicle moved somewhere
        ds.settle(s)
        dist = dijkstra_h(ds)
        assert ds.h[s] == pytest.approx(dist[s], rel=1e-12)
        assert chain_cost(ds, ds.chain(s)) == pytest.approx(dist[s], rel=1e-12)
        fresh = DStar(res_xy_km=1.0, res_z_km=1.0)
        fresh._init_grid(p)
        fresh.install_costs(cost)
        fresh.settle(s)
        assert ds.h[s] == pytest.approx(fresh.h[s], rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_popup_radar_repair_equals_fresh_search(seed):
    rng = np.random.default_rng(seed)
    sites = [radar("A", 4.0, 3.0), radar("B", 8.0, 6.0),
             radar("P", *rng.uniform([2, 1], [10, 7]), r50_km=rng.uniform(2, 5))]
    before = small_problem(sites=sites, active=[True, True, False])
    ds = DStar()
    ds.plan(before)
    # the pop-up appears; the vehicle has moved on
    start = np.array([rng.uniform(0, 6), rng.uniform(0, 8), rng.uniform(0, 2)])
    after = before.moved_to(start, 0.3, active=[True, True, True], picture_id=1)
    r = ds.replan(after)
    assert r.status is PlannerStatus.EXACT and not r.stats["fresh"]
    assert r.stats["arcs_changed"] > 0 and r.stats["modify_cost_inserts"] > 0
    f = DStar().plan(after)
    assert f.stats["fresh"]
    assert r.stats["h_start"] == pytest.approx(f.stats["h_start"], rel=1e-12)
    s = ds.grid.nearest(start)
    assert r.stats["h_start"] == pytest.approx(dijkstra_h(ds)[s], rel=1e-12)
    assert chain_cost(ds, r.stats["grid_states"]) == pytest.approx(r.stats["h_start"],
                                                                   rel=1e-12)
    # the same picture again: nothing changes, nothing is expanded
    again = ds.replan(after)
    assert again.stats["arcs_changed"] == 0 and again.stats["expansions"] == 0


def test_replan_with_another_goal_is_a_fresh_search():
    p = small_problem()
    ds = DStar()
    ds.plan(p)
    q = PlanningProblem(start_km=p.start_km, start_course_rad=0.0, goal_km=(6.0, 7.0, 1.0),
                        limits=p.limits, region=p.region, net=p.net, active=p.active)
    r = ds.replan(q)
    assert r.stats["fresh"] and r.status is PlannerStatus.EXACT
    assert np.allclose(r.waypoints_km[-1], q.goal_km)


def test_invalid_start_and_goal():
    p = small_problem()
    assert DStar().plan(p.moved_to((20.0, 4.0, 1.0), 0.0)).status is PlannerStatus.INVALID_START
    q = PlanningProblem(start_km=p.start_km, start_course_rad=0.0, goal_km=(6.0, 70.0, 1.0),
                        limits=p.limits, region=p.region, net=p.net, active=p.active)
    assert DStar().plan(q).status is PlannerStatus.INVALID_GOAL


# ------------------------------------------------------------------- termination


@pytest.fixture(scope="module")
def scenario3():
    return load_scenario(MISSIONS / "scenario3.yaml")


def test_deadline_is_honoured(scenario3):
    p = problem_from_scenario(scenario3)
    # on a clock that moves 1 s per reading (tests._clocks), a 10 s deadline has passed by
    # the 10th check: pricing the 51 x 51 x 7 grid (far more chunks than that) stops there
    ds = DStar(res_xy_km=0.5)
    clock = TickingClock()
    deadline = Deadline(10.0, clock=clock)
    r = ds.plan(p, deadline)
    assert clock.readings_from(deadline.deadline) <= 2  # its stop check and its report
    assert r.status is PlannerStatus.APPROXIMATE and r.stats["stopped"] == deadline.reason
    assert r.message == "stopped while pricing the new threat picture"
    assert r.stats["expansions"] == 0
    assert np.allclose(r.waypoints_km[0], p.start_km)


def test_expansion_cap_is_honoured_and_the_search_resumes(scenario3):
    p = problem_from_scenario(scenario3)
    ds = DStar()
    r = ds.plan(p, ExpansionCap(200))
    assert r.status is PlannerStatus.APPROXIMATE
    assert r.stats["expansions"] == 200
    # the best partial route: a searched tail to the goal behind an unsearched first leg
    assert r.stats["unsearched_leg_km"] > 0
    assert np.allclose(r.waypoints_km[0], p.start_km) and np.allclose(r.waypoints_km[-1],
                                                                      p.goal_km)
    done = ds.replan(p)  # same picture: the search continues where it stopped
    assert done.status is PlannerStatus.EXACT and not done.stats["fresh"]
    assert done.stats["h_start"] == pytest.approx(DStar().plan(p).stats["h_start"], rel=1e-12)


# --------------------------------------------------------------------- scenarios


#: The breaches D*'s routes may have: its grid moves ignore the turn limits (the heading
#: change per waypoint and the room a turn needs), never the region or the pitch limit.
TURN_KINDS = {"turn", "heading_change"}


@pytest.mark.parametrize("n", [1, 2, 3])
def test_scenarios_plan_and_replan_with_popups(n):
    """The paper's scenarios, planned and then repaired with every pop-up on: the goal, only
    turn-limit breaches (the grid keeps the region and the pitch limit), a P_h (the flown
    track's peak) below the straight line's in the same picture, and a repair equal to a
    fresh search."""
    sc = load_scenario(MISSIONS / f"scenario{n}.yaml")
    before = problem_from_scenario(sc)
    after = problem_from_scenario(sc, all_threats=True, picture_id=1)
    ds = DStar()
    for label, prob, res in (("plan", before, ds.plan(before)),
                             ("replan", after, ds.replan(after))):
        assert res.status is PlannerStatus.EXACT
        assert np.allclose(res.waypoints_km[0], prob.start_km)
        assert np.allclose(res.waypoints_km[-1], prob.goal_km)
        viol = check_route(res.waypoints_km, prob.limits, prob.region, prob.start_course_rad)
        assert {v.kind for v in viol} <= TURN_KINDS, [v.message for v in viol]
        p_h = peak_p(prob, res.waypoints_km)
        straight = peak_p(prob, np.array([prob.start_km, prob.goal_km]))
        assert p_h < straight, f"scenario{n} {label}: P_h {p_h:.3f}, straight {straight:.3f}"
    fresh = DStar().plan(after)
    assert ds.h[ds.grid.nearest(after.start_km)] == pytest.approx(fresh.stats["h_start"],
                                                                  rel=1e-12)
