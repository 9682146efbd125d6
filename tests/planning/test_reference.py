"""The reference search (planning/reference.py) on a small wall-with-a-gap layout."""

import dataclasses
import functools
import itertools

import numpy as np
import pytest

from stealth_onboard.layouts import FUSION, ORIGIN, SCANS, generate
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits, check_route
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.planning.cost import route_peak_p_net
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.reference import ReferencePlanner
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import ExpansionCap
from stealth_onboard.scenario import Region, Scenario, Threat, problem_from_scenario

WALL_X_KM = 15.0
GAP_BELOW_KM = 7.0  # the wall runs from y = 7 to 24 km; below it the way is clear
LEVEL = (2.0,)  # one altitude level on the wall layouts: the detour is horizontal (and 6x cheaper)


def wall_problem(speed_km_h: float, roll_deg: float) -> PlanningProblem:
    """Radars every km along x = 15 from y = 7 to 24 (P_Net ~1 on the wall), start and goal
    on either side at y = 14: the straight line crosses the wall, a detour south avoids it.
    A constant RCS, so that no course makes the wall transparent (with the ellipsoid, flying
    nose-on to the wall's radars crosses it at P_Net 0.01)."""
    c2 = c2_for_r50(1.0, 6000.0)
    threats = tuple(Threat(f"W{i}", WALL_X_KM, float(y), 0.0, 2.0, c2)
                    for i, y in enumerate(np.arange(GAP_BELOW_KM, 24.1, 1.0)))
    limits = VehicleLimits(speed_m_s=speed_km_h / 3.6, max_roll_deg=roll_deg)
    sc = Scenario("wall", "", ORIGIN, Region((0.0, 30.0), (0.0, 24.0), (0.0, 3.0)),
                  (2.0, 14.0, 2.0), 0.0, (28.0, 14.0, 2.0), limits, ConstantRcs(1.0), SCANS, FUSION,
                  threats)
    return problem_from_scenario(sc)


@functools.cache
def _level_plan(speed_km_h: float, roll_deg: float):
    """The wall problem of this airframe and the one-level reference search's plan of it: the
    two tests below check the same plan (it is deterministic, ``test_deterministic``), so it
    is planned once per airframe. Callers must not change either."""
    pr = wall_problem(speed_km_h, roll_deg)
    planner = ReferencePlanner(altitudes_km=LEVEL)
    return pr, planner, planner.plan(pr)


def _crossing_y(wp) -> float:
    """Where the waypoint polyline crosses the wall's line x = 15."""
    for a, b in itertools.pairwise(wp):
        if (a[0] - WALL_X_KM) * (b[0] - WALL_X_KM) <= 0 and a[0] != b[0]:
            return float(a[1] + (b[1] - a[1]) * (WALL_X_KM - a[0]) / (b[0] - a[0]))
    raise AssertionError("the route never crosses the wall's line")


@pytest.mark.parametrize("speed_km_h, roll_deg", [(500.0, 45.0), (700.0, 30.0)])
def test_flyable_detour_through_the_gap(speed_km_h, roll_deg):
    pr, _, res = _level_plan(speed_km_h, roll_deg)
    straight = np.array([pr.start_km, pr.goal_km])
    assert route_peak_p_net(pr, straight) > 0.9  # the straight line flies through the wall
    assert res.status is PlannerStatus.EXACT
    wp = res.waypoints_km
    assert np.allclose(wp[0], pr.start_km) and np.allclose(wp[-1], pr.goal_km)
    assert check_route(wp, pr.limits, pr.region, start_course_rad=pr.start_course_rad) == []
    peak = route_peak_p_net(pr, wp)
    assert peak < 0.05
    assert res.stats["flown_peak"] == pytest.approx(peak)
    assert _crossing_y(wp) < GAP_BELOW_KM - 1.0  # through the gap, around the wall's end
    if speed_km_h == 700.0:
        assert pr.limits.min_turn_radius_km > 6.5
        assert res.stats["step_km"] >= 3.0  # steps sized to r_min, not the paper's 3 km rule


@pytest.mark.parametrize("speed_km_h, roll_deg", [(500.0, 45.0), (700.0, 30.0)])
def test_peak_no_worse_than_improved_astar(speed_km_h, roll_deg):
    pr, planner, ref = _level_plan(speed_km_h, roll_deg)
    ia = make_planner("improved-astar").plan(pr)
    # peaks within one peak_quantum count as equal (then the shorter route wins)
    assert (route_peak_p_net(pr, ref.waypoints_km)
            <= route_peak_p_net(pr, ia.waypoints_km) + planner.quantum)


def test_deterministic():
    pr = wall_problem(700.0, 30.0)
    a, b = ReferencePlanner().plan(pr), ReferencePlanner().plan(pr)  # every altitude level
    assert np.array_equal(a.waypoints_km, b.waypoints_km)


def test_stops_on_its_termination_with_a_partial_route():
    pr = wall_problem(500.0, 45.0)
    res = ReferencePlanner(altitudes_km=LEVEL).plan(pr, ExpansionCap(40))
    assert res.status is PlannerStatus.APPROXIMATE
    assert res.stats["expansions"] <= 41
    assert "expansion cap" in res.message
    wp = res.waypoints_km
    assert len(wp) >= 2 and np.allclose(wp[0], pr.start_km)
    # the best partial route: closer to the goal than the start is
    assert np.linalg.norm(wp[-1] - pr.goal_km) < np.linalg.norm(pr.start_km - pr.goal_km)


def test_replan_from_a_turning_state_on_a_generated_layout():
    sc = generate("fast", 1, seed=2)[0]
    pr = problem_from_scenario(sc).moved_to(
        np.add(sc.start_km, (1.0, 1.0, 0.0)), sc.start_course_rad + 2.0)
    res = make_planner("reference").replan(pr, ExpansionCap(200_000))
    assert res.status is PlannerStatus.EXACT
    assert check_route(res.waypoints_km, pr.limits, pr.region,
                       start_course_rad=pr.start_course_rad) == []


def ring_problem() -> PlanningProblem:
    """The wall problem (500 km/h, 45 deg) with a ring of ten radars 2.5 km round the goal:
    P_Net ~1 there, whatever the route."""
    base = wall_problem(500.0, 45.0)
    ang = np.arange(10) * (2 * np.pi / 10)
    ring = tuple(RadarSite(f"G{i}", min(28.0 + 2.5 * np.cos(a), 30.0),
                           14.0 + 2.5 * np.sin(a), 0.0, 2.0, c2_for_r50(1.0, 6000.0))
                 for i, a in enumerate(ang))
    net = NettedRadar(base.net.sites + ring, base.net.rcs, base.net.scans, base.net.fusion)
    return dataclasses.replace(base, net=net, active=np.ones(len(net), dtype=bool))


def test_goal_inside_the_net_coverage_finishes_fast():
    """A ring of radars around the goal: every route ends at P_Net ~1, so the search must
    not exhaust the region below that before finishing (the goal floor)."""
    pr = ring_problem()
    goal_p = float(pr.p_net(pr.goal_km[None], [0.0], [0.0])[0])
    assert goal_p > 0.9
    res = ReferencePlanner(altitudes_km=LEVEL).plan(pr, ExpansionCap(5000))
    assert res.status is PlannerStatus.EXACT
    assert res.stats["goal_floor"] > 0.9
    assert check_route(res.waypoints_km, pr.limits, pr.region,
                       start_course_rad=pr.start_course_rad) == []


def test_a_peak_limit_leaves_out_legs_above_it_and_a_coarse_quantum_orders_by_length():
    # one peak class (peak_quantum 1): A* on length, so the route flies straight through the
    # wall; with legs above 0.5 left out it goes round the wall's end instead
    pr = wall_problem(500.0, 45.0)
    through = ReferencePlanner(altitudes_km=LEVEL, peak_quantum=1.0).plan(pr)
    assert through.status is PlannerStatus.EXACT
    assert through.stats["lattice_peak"] > 0.9
    limited = ReferencePlanner(altitudes_km=LEVEL, peak_quantum=1.0, peak_limit=0.5).plan(pr)
    assert limited.status is PlannerStatus.EXACT
    assert limited.stats["lattice_peak"] <= 0.5
    assert route_peak_p_net(pr, limited.waypoints_km) < 0.5
    assert _crossing_y(limited.waypoints_km) < GAP_BELOW_KM
    # below the goal's own P_Net: every route ends there, refused before any expansion
    none = ReferencePlanner(altitudes_km=LEVEL, peak_limit=-1.0).plan(pr)
    assert none.status is PlannerStatus.INFEASIBLE and none.stats["expansions"] == 0
    with pytest.raises(ValueError, match="peak_limit"):
        ReferencePlanner(peak_limit=float("nan"))


def test_a_climbing_turn_is_priced_at_the_altitudes_it_is_flown_at():
    # fast-s3-k003 below 0.49: the route climbs from 2 to 3 km on the leg into a turn near a
    # radar. sample_route flies the turn's altitude linearly from the incoming leg to the
    # outgoing one, so the turn is lower than its waypoint; priced at the waypoint's altitude,
    # the legs all stayed below 0.49 and the route flew at 0.549
    pr = problem_from_scenario(generate("fast", 4, 3)[3])
    res = ReferencePlanner(peak_quantum=1.0, peak_limit=0.49).plan(pr)
    assert res.status is PlannerStatus.EXACT
    assert res.stats["lattice_peak"] <= 0.49
    assert res.stats["flown_peak"] <= res.stats["lattice_peak"] + 0.005


def test_a_peak_limit_no_route_meets_exhausts_the_lattice_to_infeasible(monkeypatch):
    # the goal inside a ring of radars, its own floor check switched off: every leg into the
    # ring is priced above 0.5 and left out, the goal leg too, so the search expands every
    # state it can reach below the limit and answers INFEASIBLE (a coarse lattice: 3 km legs,
    # 15 deg courses, one level)
    pr = ring_problem()
    monkeypatch.setattr(ReferencePlanner, "_goal_floor", lambda self, problem: 0.0)
    monkeypatch.setattr(ReferencePlanner, "_centre_floor", lambda self, problem: 0.0)
    planner = ReferencePlanner(altitudes_km=LEVEL, step_km=3.0, heading_step_deg=15.0,
                               peak_quantum=1.0, peak_limit=0.5)
    cap = planner.lattice_states(pr.limits, pr.region, float(pr.goal_km[2]))
    res = planner.plan(pr, ExpansionCap(cap))
    assert res.status is PlannerStatus.INFEASIBLE
    assert 100 < res.stats["expansions"] < cap
