"""Steps, turns and goal closure sized to the airframe and the net (planning/steps.py), in the
improved A* and SAS; the paper variant keeps the paper's 3 km / fixed-turn rule."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.physics.limits import VehicleLimits, check_route
from stealth_onboard.physics.turns import max_turn_rad, turn_fits
from stealth_onboard.planning.cost import route_peak_p_net
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.sas import SparseAStar
from stealth_onboard.planning.steps import StepRule, auto_step, lattice_moves, radar_spacing_km
from stealth_onboard.scenario import Region, Threat, load_scenario, problem_from_scenario

MISSIONS = Path(__file__).resolve().parents[2] / "missions"

BASE = load_scenario(MISSIONS / "scenario2.yaml")
C1, C2 = BASE.threats[0].c1, BASE.threats[0].c2


def wall_with_gap(speed_km_h=700.0, roll_deg=30.0, spacing_km=2.0, gap_y_km=10.0, gap_km=20.0):
    """A wall of radars across a 50 x 40 km region: two staggered columns at x = 24, 26 km,
    ``spacing_km`` apart along y (one column alone lets an oblique crossing through, the
    stealth RCS being small nose- and tail-on), open where |y - gap_y_km| <= gap_km / 2 (a
    narrower gap is covered by the radars beside it, broadside). Start (4, 30), goal (46, 30):
    the straight line (42 km) meets the wall; the detour through the gap is about 55 km."""
    threats = []
    for j, x in enumerate((24.0, 26.0)):
        for y in np.arange(-2.0 + j * spacing_km / 2, 42.01, spacing_km):
            if abs(y - gap_y_km) > gap_km / 2:
                threats.append(Threat(f"W{len(threats)}", x, float(y), 0.0, C1, C2))
    threats = tuple(threats)
    limits = VehicleLimits(speed_m_s=speed_km_h / 3.6, max_roll_deg=roll_deg)
    return dataclasses.replace(BASE, name="wall", region=Region((0, 50), (0, 40), (0, 3)),
                               start_km=(4.0, 30.0, 2.0), start_course_rad=0.0,
                               goal_km=(46.0, 30.0, 2.0), limits=limits, threats=threats,
                               _net=None)


def fence(speed_km_h=700.0, roll_deg=30.0):
    """One column of radars 1.5 km apart at x = 20 km across a 40 km square, open for 8 km
    about y = 10 km; start (4, 30), goal (36, 30). The straight line meets a radar (P_h 1);
    oblique crossings between two radars stay low (the stealth RCS is small nose- and
    tail-on). With the paper's fixed 3 km steps and 15 deg turns the 700 km/h, 30 deg airframe
    (r_min 6.7 km) flew 163 km here and met P_h 1.0; SAS found 49 km at 0.14."""
    ys = [y for y in np.arange(-2.0, 42.01, 1.5) if abs(y - 10.0) > 4.0]
    threats = tuple(Threat(f"F{i}", 20.0, float(y), 0.0, C1, C2) for i, y in enumerate(ys))
    limits = VehicleLimits(speed_m_s=speed_km_h / 3.6, max_roll_deg=roll_deg)
    return dataclasses.replace(BASE, name="fence", region=Region((0, 40), (0, 40), (0, 3)),
                               start_km=(4.0, 30.0, 2.0), start_course_rad=0.0,
                               goal_km=(36.0, 30.0, 2.0), limits=limits, threats=threats,
                               _net=None)


def flown_ok(problem, result):
    """Reaches the goal and check_route (from the start course) finds nothing."""
    wp = result.waypoints_km
    assert result.status == PlannerStatus.EXACT, result.message
    assert np.linalg.norm(wp[-1] - problem.goal_km) < 1e-6
    bad = check_route(wp, problem.limits, problem.region, problem.start_course_rad)
    assert not bad, [v.message for v in bad]


def test_auto_step_follows_r_min_and_the_radar_spacing():
    # the fast airframe: the step is the shortest on which a 30 deg turn fits at both ends
    pr = problem_from_scenario(wall_with_gap())
    r = pr.limits.min_turn_radius_km
    sz = auto_step(pr)
    assert sz.step_km == pytest.approx(2 * r * math.tan(math.radians(15)), rel=1e-5)
    assert math.degrees(sz.max_turn_rad) == pytest.approx(30.0, abs=1e-3)
    assert sz.goal_leg_max_km == pytest.approx(2 * r)
    # the paper's airframe over the same net: 0.6 x the radar spacing (median nearest
    # neighbour 2 km) and L_fly(30 deg) = 1.05 km are below the 2.5 km floor; over scenario 2
    # (median spacing 5.24 km) the step is 0.6 x the spacing; without the floor 0.6 x 2 km,
    # and with a finer net fraction L_fly
    paper_wall = problem_from_scenario(wall_with_gap(500.0, 45.0))
    assert radar_spacing_km(paper_wall) == pytest.approx(2.0)
    assert auto_step(paper_wall).step_km == pytest.approx(2.5)
    assert auto_step(paper_wall, StepRule(min_km=0.1)).step_km == pytest.approx(1.2)
    r_paper = paper_wall.limits.min_turn_radius_km
    assert auto_step(paper_wall, StepRule(min_km=0.1, net_fraction=0.1)).step_km == \
        pytest.approx(2 * r_paper * math.tan(math.radians(15)), rel=1e-5)
    s2 = problem_from_scenario(BASE, all_threats=True)
    assert auto_step(s2).step_km == pytest.approx(0.6 * radar_spacing_km(s2))
    assert math.degrees(auto_step(s2).max_turn_rad) == pytest.approx(60.0, abs=1e-3)
    # every turn of a set fits on two step-long legs; the top one is the largest that does
    for p in (pr, paper_wall, s2):
        sz = auto_step(p)
        rm = p.limits.min_turn_radius_km
        assert turn_fits(rm, sz.turns_rad, sz.step_km, sz.step_km).all()
        assert sz.turns_rad[len(sz.turns_rad) // 2] == 0.0
        assert sz.max_turn_rad == pytest.approx(
            min(math.radians(60), float(max_turn_rad(rm, sz.step_km, sz.step_km))), rel=1e-6)
    # options: a coarser net fraction and a ceiling
    assert auto_step(s2, StepRule(net_fraction=1.0, max_km=4.0)).step_km == 4.0


def test_lattice_moves_are_flyable():
    for r in (1.26, 1.97, 3.9, 6.68):
        length, turns = lattice_moves(r, math.radians(60), 2.0, math.radians(30))
        assert length >= 2.0
        assert np.abs(turns).max() >= math.radians(30) - 1e-12  # a one-bin turn always
        assert turn_fits(r, turns, length, length).all()
        np.testing.assert_allclose(np.mod(turns / math.radians(30) + 1e-9, 1.0), 0, atol=1e-6)


def test_the_paper_variant_keeps_3_km_steps_and_its_turns():
    pr = problem_from_scenario(wall_with_gap())  # an airframe the rule would resize
    planner = ImprovedAStar("paper")
    res = planner.plan(pr)
    assert planner.step_km == 3.0 and planner.sizing is None
    np.testing.assert_allclose(np.degrees(planner.turns), [-60, -30, 0, 30, 60])
    legs = np.hypot(*np.diff(res.waypoints_km[:, :2], axis=0).T)
    np.testing.assert_allclose(legs[:-1], 3.0, atol=1e-9)  # every step but the closure leg
    sas = SparseAStar(step_km=3.0, rho_deg=30.0)  # the paper's SAS
    sas.plan(pr)
    assert sas.step_km == 3.0 and math.degrees(sas.rho) == pytest.approx(30.0)


@pytest.mark.parametrize("make", [lambda: ImprovedAStar("improved"), lambda: SparseAStar()],
                         ids=["improved-astar", "sas"])
def test_fast_airframe_crosses_the_wall_through_its_gap(make):
    pr = problem_from_scenario(wall_with_gap())
    straight = np.array([pr.start_km, pr.goal_km])
    assert route_peak_p_net(pr, straight) > 0.99  # the wall is closed on the straight line
    res = make().plan(pr)
    flown_ok(pr, res)
    wp = res.waypoints_km
    # it crosses x = 25 km in the gap (y < 20 km), and its flown peak stays below 0.5
    i = int(np.flatnonzero(np.diff(np.sign(wp[:, 0] - 25.0)))[0])
    f = (25.0 - wp[i, 0]) / (wp[i + 1, 0] - wp[i, 0])
    y_cross = wp[i, 1] + f * (wp[i + 1, 1] - wp[i, 1])
    assert 0.0 < y_cross < 20.0, y_cross
    assert route_peak_p_net(pr, wp) < 0.5
    assert res.length_km < 80.0  # a detour, not a wander (straight 42 km, via the gap ~55)


AIRFRAMES = [(400.0, 30.0), (400.0, 45.0), (550.0, 37.5), (700.0, 30.0), (700.0, 45.0)]


@pytest.mark.parametrize("speed,roll", AIRFRAMES)
def test_routes_of_every_airframe_pass_check_route(speed, roll):
    """Scenario 3's net flown by 400-700 km/h airframes with a 30-45 deg bank limit, from its
    start and from a takeover whose course points 60 deg away from the goal: both planners
    reach the goal on routes check_route passes (from the start course)."""
    sc = load_scenario(MISSIONS / "scenario3.yaml")
    sc = dataclasses.replace(sc, limits=VehicleLimits(speed_m_s=speed / 3.6, max_roll_deg=roll),
                             _net=None)
    pr = problem_from_scenario(sc)
    to_goal = math.atan2(*(pr.goal_km[1::-1] - pr.start_km[1::-1]))
    takeover = pr.moved_to([8.0, 6.0, 2.0], to_goal - math.radians(60), picture_id=1)
    for problem in (pr, takeover):
        for planner in (ImprovedAStar("improved"), SparseAStar()):
            flown_ok(problem, planner.plan(problem))


@pytest.mark.parametrize("make", [lambda: ImprovedAStar("improved"), lambda: SparseAStar()],
                         ids=["improved-astar", "sas"])
def test_fast_airframe_neither_flies_through_the_fence_nor_wanders(make):
    pr = problem_from_scenario(fence())
    assert route_peak_p_net(pr, np.array([pr.start_km, pr.goal_km])) > 0.99
    res = make().plan(pr)
    flown_ok(pr, res)
    assert route_peak_p_net(pr, res.waypoints_km) < 0.5
    assert res.length_km < 60.0  # straight 32 km; SAS's 3 km route was 49 km


def test_sas_start_turn_pricing_options_keep_routes_flyable():
    pr = problem_from_scenario(wall_with_gap())
    takeover = pr.moved_to([6.0, 26.0, 2.0], math.radians(70.0), picture_id=1)
    costs = {}
    for start_turn in ("flown", "waypoint"):
        res = SparseAStar(start_turn=start_turn).plan(takeover)
        flown_ok(takeover, res)
        costs[start_turn] = res.stats["g"]
    assert costs["flown"] != costs["waypoint"]  # the option changes the first steps' prices
    with pytest.raises(ValueError, match="start_turn"):
        SparseAStar(start_turn="banked")
