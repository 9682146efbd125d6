"""SAS baseline (sparse A* over position + course): known answers, optimality against brute
force, limits kept, termination, batch invariance, and the three paper scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits, check_route, heading_changes_rad
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.physics.turns import start_arc
from stealth_onboard.planning.cost import CostModel
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.sas import SparseAStar
from stealth_onboard.planning.termination import Deadline, ExpansionCap
from stealth_onboard.scenario import Region, load_scenario, problem_from_scenario
from tests._clocks import TickingClock
from tests._scenario1_flights import SAMPLED_PEAK_TOL

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def radar(rid, x, y, r50_km=4.0):
    return RadarSite(rid, x, y, 0.0, 1.5, c2_for_r50(1.0, r50_km * 1000.0))


def small_problem(sites=(), start=(1.0, 4.0, 1.0), goal=(11.0, 4.0, 1.0), course=0.0,
                  region=((0, 12), (0, 8), (0, 2))):
    net = NettedRadar(tuple(sites), ConstantRcs(1.0))
    return PlanningProblem(start_km=start, start_course_rad=course, goal_km=goal,
                           limits=VehicleLimits(), region=Region(*region), net=net,
                           active=np.ones(len(sites), bool))


def peak_p(problem, waypoints, start_course_rad=None):
    """The peak P_Net of the track flown along ``waypoints`` (from ``start_course_rad``)."""
    tr = sample_route(waypoints, problem.limits, spacing_km=0.1,
                      start_course_rad=start_course_rad)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


def ends_at_goal(problem, res):
    return (np.allclose(res.waypoints_km[0], problem.start_km)
            and np.array_equal(res.waypoints_km[-1], problem.goal_km))


def test_registry_builds_sas():
    assert make_planner("sas", n_headings=5).name == "sas"


def test_no_threats_gives_the_straight_route():
    p = small_problem()
    r = SparseAStar().plan(p)
    assert r.status is PlannerStatus.EXACT and ends_at_goal(p, r)
    assert r.stats["g"] == pytest.approx(10.0, rel=1e-12)  # length only, no turn
    assert np.allclose(r.waypoints_km[:, 1], 4.0)  # on the line, seen from above
    assert check_route(r.waypoints_km, p.limits, p.region, p.start_course_rad) == []


def test_turns_stay_in_the_sector_and_within_the_limits():
    # flying north, the goal is to the east and behind: the route has to come round
    p = small_problem(start=(3.0, 2.0, 1.0), goal=(6.0, 1.0, 1.0), course=math.pi / 2,
                      region=((0, 20), (0, 20), (0, 2)))
    sas = SparseAStar()
    r = sas.plan(p)
    assert r.status is PlannerStatus.EXACT and ends_at_goal(p, r)
    back = p.start_km - 0.001 * np.array([0.0, 1.0, 0.0])
    turns = heading_changes_rad(np.vstack([back, r.waypoints_km]))
    assert np.all(turns <= sas.rho + 1e-9)
    assert check_route(r.waypoints_km, p.limits, p.region, p.start_course_rad) == []


def test_strong_radar_is_gone_around():
    p = small_problem(sites=[radar("R", 10.0, 7.0, r50_km=2.5)], start=(1.0, 7.0, 1.0),
                      goal=(19.0, 7.0, 1.0), region=((0, 20), (0, 14), (0, 2)))
    r = SparseAStar().plan(p)
    assert r.status is PlannerStatus.EXACT and ends_at_goal(p, r)
    straight = np.array([p.start_km, p.goal_km])
    assert peak_p(p, straight) > 0.99 and peak_p(p, r.waypoints_km) < 0.1
    track = sample_route(r.waypoints_km, p.limits).xyz_km
    assert np.min(np.hypot(track[:, 0] - 10.0, track[:, 1] - 7.0)) > 4.0
    assert r.cost < CostModel(p).edges(p.start_km[None], p.goal_km[None], [0.0]).cost[0]
    assert check_route(r.waypoints_km, p.limits, p.region, p.start_course_rad) == []


def brute_force(problem, sas: SparseAStar, depth: int) -> float:
    """The cheapest route of at most ``depth`` sector steps plus a final leg, by enumeration
    with SAS's own expansion rules and sample counts (no duplicate merging). From the start
    state the vehicle turns where it is (``start_arc``, priced by ``start_edges``): the step
    after it turns from the arc's final course, with the arc's straight rest as its room."""
    model = CostModel(problem)
    lim, goal, reg = problem.limits, problem.goal_km, problem.region
    n_reg, n_fin = model.samples_for(sas.step_km), model.samples_for(sas.final_leg_km)
    r_min = lim.min_turn_radius_km
    pos = problem.start_km[None, :]
    crs = np.array([problem.start_course_rad])
    g = np.zeros(1)
    leg = np.array([np.inf])
    best = math.inf
    for level in range(depth + 1):
        dg = goal[:2] - pos[:, :2]
        dh = np.hypot(dg[:, 0], dg[:, 1])
        gc = np.arctan2(dg[:, 1], dg[:, 0])
        turn = (gc - crs + np.pi) % (2 * np.pi) - np.pi
        if level == 0:
            fits = start_arc(pos[0], crs[0], gc, dh, r_min)[0] > 0
        else:
            fits = r_min * np.tan(np.abs(turn) / 2) <= np.minimum(leg, dh) / 2 + 1e-9
        ok = ((dh > 1e-9) & (dh <= sas.final_leg_km) & (np.abs(turn) <= sas.rho + 1e-9) & fits)
        if ok.any():
            if level == 0:
                c = model.start_edges(pos[0], float(crs[0]), goal[None, :], gc,
                                      n_samples=n_fin).cost
            else:
                c = model.edges(pos[ok], np.broadcast_to(goal, (ok.sum(), 3)), crs[ok],
                                n_samples=n_fin).cost
            best = min(best, float(np.min(g[ok] + c)))
        if level == depth:
            break
        heads = (crs[:, None] + sas.turns[None, :])[:, :, None].repeat(len(sas.climb_km), 2)
        dz = np.broadcast_to(np.array(sas.climb_km), heads.shape)
        kid = np.stack([pos[:, None, None, 0] + sas.step_km * np.cos(heads),
                        pos[:, None, None, 1] + sas.step_km * np.sin(heads),
                        pos[:, None, None, 2] + dz], axis=-1).reshape(-1, 3)
        par = np.repeat(np.arange(len(pos)), heads[0].size)
        inside = reg.contains(kid, tol_km=1e-9)
        kid, par, hk = kid[inside], par[inside], heads.reshape(-1)[inside]
        if level == 0:
            room, flown = start_arc(pos[0], crs[0], hk, np.full(len(hk), sas.step_km), r_min)
            ok = room > 0
            kid, par, hk, room, flown = kid[ok], par[ok], hk[ok], room[ok], flown[ok]
            c = model.start_edges(pos[0], float(crs[0]), kid, hk, n_samples=n_reg).cost
            pos, crs, g, leg = kid, flown, g[par] + c, room
            continue
        c = model.edges(pos[par], kid, crs[par], n_samples=n_reg).cost
        pos, crs, g, leg = kid, hk, g[par] + c, np.full(len(kid), sas.step_km)
    return best


def test_optimal_against_brute_force_enumeration():
    p = small_problem(sites=[radar("A", 5.5, 5.0, r50_km=3.0)], goal=(10.0, 4.0, 1.0))
    # the paper's 3 km step (the auto rule's 1.2 km here makes routes too deep to enumerate)
    sas = SparseAStar(step_km=3.0, rho_deg=30.0, cell_xy_km=1e-3, cell_z_km=1e-3,
                      course_bin_deg=0.01)  # no merging
    r = sas.plan(p)
    assert r.status is PlannerStatus.EXACT and ends_at_goal(p, r)
    assert len(r.waypoints_km) - 2 <= 3
    assert r.stats["g"] == pytest.approx(brute_force(p, sas, 3), rel=1e-12)


def test_price_batch_changes_nothing_but_time():
    p = small_problem(sites=[radar("A", 5.5, 5.0), radar("B", 8.0, 2.0)])
    one = SparseAStar(price_batch=1).plan(p)
    many = SparseAStar(price_batch=32).plan(p)
    assert one.stats["expansions"] == many.stats["expansions"]
    assert one.stats["g"] == many.stats["g"]
    assert np.array_equal(one.waypoints_km, many.waypoints_km)
    assert many.stats["pricing_batches"] < one.stats["pricing_batches"]


def test_replan_is_a_new_search():
    p = small_problem(sites=[radar("A", 5.5, 5.0)])
    sas = SparseAStar()
    a = sas.plan(p)
    b = sas.replan(p)
    assert np.array_equal(a.waypoints_km, b.waypoints_km) and a.stats == {
        **b.stats, "elapsed_s": a.stats["elapsed_s"]}


def test_infeasible_when_open_empties():
    # a 2 km box: every 3 km step leaves it, and the goal is behind the vehicle
    p = small_problem(start=(1.5, 1.0, 1.0), goal=(0.2, 1.0, 1.0), region=((0, 2), (0, 2),
                                                                           (0, 2)))
    r = SparseAStar().plan(p)
    assert r.status is PlannerStatus.INFEASIBLE and r.cost == math.inf


def test_invalid_start():
    p = small_problem()
    r = SparseAStar().plan(p.moved_to((30.0, 4.0, 1.0), 0.0))
    assert r.status is PlannerStatus.INVALID_START


@pytest.fixture(scope="module")
def scenario3():
    return load_scenario(MISSIONS / "scenario3.yaml")


def test_deadline_is_honoured(scenario3):
    # on a clock that moves 1 s per reading (tests._clocks), a 10 s deadline has passed by
    # the 10th check: the search stops there, whatever the machine's speed
    p = problem_from_scenario(scenario3)
    clock = TickingClock()
    deadline = Deadline(10.0, clock=clock)
    r = SparseAStar().plan(p, deadline)
    assert clock.readings_from(deadline.deadline) <= 2  # its stop check and its report
    assert r.status is PlannerStatus.APPROXIMATE and r.stats["stopped"] == deadline.reason
    assert 0 < r.stats["expansions"] <= 10
    assert np.allclose(r.waypoints_km[0], p.start_km)


def test_expansion_cap_is_honoured(scenario3):
    p = problem_from_scenario(scenario3)
    r = SparseAStar().plan(p, ExpansionCap(100))
    assert r.status is PlannerStatus.APPROXIMATE
    assert r.stats["expansions"] == 100
    # the best state by h: closer to the goal than the start, reached through the sector
    d0 = np.linalg.norm(p.goal_km - p.start_km)
    assert np.linalg.norm(p.goal_km - r.waypoints_km[-1]) < d0
    assert check_route(r.waypoints_km, p.limits, p.region, p.start_course_rad) == []


@pytest.mark.parametrize("n", [1, 2, 3])
def test_scenarios_plan_and_replan_with_popups(n):
    """The paper's scenarios, planned against the known threats and replanned with every
    pop-up on: the goal, no eq. 3-5 breach, and a P_h (the flown track's peak, start turn
    included) below the straight line's in the same picture and within the soft limit P_c."""
    sc = load_scenario(MISSIONS / f"scenario{n}.yaml")
    sas = SparseAStar()
    for label, prob in (("plan", problem_from_scenario(sc)),
                        ("replan", problem_from_scenario(sc, all_threats=True))):
        res = sas.plan(prob) if label == "plan" else sas.replan(prob)
        assert res.status is PlannerStatus.EXACT and ends_at_goal(prob, res)
        viol = check_route(res.waypoints_km, prob.limits, prob.region, prob.start_course_rad)
        assert viol == []  # the sector keeps eq. 3-5 by construction
        p_h = peak_p(prob, res.waypoints_km, prob.start_course_rad)
        straight = peak_p(prob, [prob.start_km, prob.goal_km], prob.start_course_rad)
        what = f"scenario{n} {label}: P_h {p_h:.3f}, straight line {straight:.3f}"
        assert p_h < straight, what
        assert p_h <= prob.weights.p_limit + SAMPLED_PEAK_TOL, what  # the soft limit
