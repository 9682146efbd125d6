"""The improved A* (LRTA* + N-step look-ahead): known answers, learning, budgets, scenarios."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits, check_route
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import Deadline, ExpansionCap
from stealth_onboard.scenario import Region, load_scenario, problem_from_scenario
from tests._clocks import TickingClock

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
REGION = Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0))


def _net(sites, template):
    return NettedRadar(tuple(sites), template.rcs, template.scans, template.fusion)


@pytest.fixture(scope="module")
def scen1():
    return load_scenario(MISSIONS / "scenario1.yaml")


def _problem(scenario, radars_xy, start=(2.0, 2.0, 2.0), goal=(22.0, 2.0, 2.0), course=None,
             active=None, picture_id=0):
    sites = [RadarSite(f"R{i}", x, y, 0.0, 1.5, 6.25e-18) for i, (x, y) in enumerate(radars_xy)]
    net = _net(sites, scenario.net)
    course = np.arctan2(goal[1] - start[1], goal[0] - start[0]) if course is None else course
    return PlanningProblem(np.array(start), course, np.array(goal), VehicleLimits(), REGION, net,
                           np.ones(len(sites), bool) if active is None else active,
                           picture_id=picture_id)


def _peak(problem, wp):
    tr = sample_route(wp, problem.limits, 0.1)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


def _ok(problem, result):
    assert result.status is PlannerStatus.EXACT, result.message
    wp = result.waypoints_km
    np.testing.assert_allclose(wp[0], problem.start_km)
    np.testing.assert_allclose(wp[-1], problem.goal_km, atol=1e-9)
    v = check_route(wp, problem.limits, problem.region, problem.start_course_rad)
    assert v == [], [x.message for x in v]


# ---------------------------------------------------------------- known answers
@pytest.mark.parametrize("variant", ["improved", "paper"])
def test_no_threats_is_straight(scen1, variant):
    pr = _problem(scen1, [])
    r = ImprovedAStar(variant).plan(pr)
    _ok(pr, r)
    assert r.length_km == pytest.approx(20.0, abs=0.05)
    assert np.allclose(r.waypoints_km[:, 1], 2.0)


def test_strong_radar_on_the_line_is_avoided(scen1):
    # three radars (rank K: all must see) astride the straight line, which they detect; a way
    # round exists inside the region: the planner takes it, flyably
    from stealth_onboard.physics.radar import c2_for_r50
    from stealth_onboard.planning.cost import route_cost, route_peak_p_net

    sites = [RadarSite(f"R{i}", x, y, 0.0, 1.5, c2_for_r50(1.0, 8e3))
             for i, (x, y) in enumerate([(12.0, 2.0), (12.0, 4.5), (10.0, 3.0)])]
    pr = _problem(scen1, [], start=(2.0, 3.0, 2.0), goal=(22.0, 3.0, 2.0))
    pr = dataclasses.replace(pr, net=_net(sites, scen1.net), active=np.ones(3, bool))
    straight = np.array([pr.start_km, pr.goal_km])
    assert route_peak_p_net(pr, straight) > 0.9
    r = ImprovedAStar().plan(pr)
    _ok(pr, r)
    assert route_peak_p_net(pr, r.waypoints_km) < 0.4
    assert r.cost < route_cost(pr, straight)


def test_invalid_start_and_goal(scen1):
    pr = _problem(scen1, [], start=(-1.0, 2.0, 2.0))
    assert ImprovedAStar().plan(pr).status is PlannerStatus.INVALID_START
    pr = _problem(scen1, [], goal=(30.0, 2.0, 2.0))
    assert ImprovedAStar().plan(pr).status is PlannerStatus.INVALID_GOAL


def test_start_course_away_from_goal_turns_around(scen1):
    pr = _problem(scen1, [], start=(12.0, 12.0, 1.0), goal=(12.0, 20.0, 2.5), course=-np.pi / 2)
    _ok(pr, ImprovedAStar().plan(pr))


# ---------------------------------------------------------------- learned-h keys
def test_one_state_key_is_the_vectorised_key():
    """``_HTable.key`` (the search's per-step call, in plain floats) gives ``keys``'s key for
    states inside and outside the region, on and beside bin edges, at any course."""
    from stealth_onboard.planning.improved_astar import _BIN_BIAS, _HTable

    region = Region(x_km=(-3.0, 27.0), y_km=(0.0, 41.0), z_km=(0.5, 3.5))
    table = _HTable(region, 0.5, 0.5, 30.0, ref_course=0.3)
    rng = np.random.default_rng(5)
    pos = np.c_[rng.uniform(-6, 30, 4000), rng.uniform(-3, 44, 4000), rng.uniform(0, 4, 4000)]
    course = rng.uniform(-20, 20, 4000)
    edges = 0.3 + table.bin * (rng.integers(-24, 24, 500) + 0.5)  # half-bin turns
    course[:500] = edges - _BIN_BIAS * rng.choice([0.0, 1.0, 2.0], 500)
    pos[500:600, :2] = np.round(pos[500:600, :2] * 2.0) / 2.0  # on cell edges
    want = table.keys(pos, course)
    got = np.array([table.key(p, c) for p, c in zip(pos, course, strict=True)])
    assert np.array_equal(got, want)
    assert len(np.unique(want)) > 1000  # the states spread over many keys


# ---------------------------------------------------------------- learning
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000))
def test_learning_never_lowers_h(seed):
    scen = load_scenario(MISSIONS / "scenario1.yaml")
    rng = np.random.default_rng(seed)
    radars = rng.uniform(3, 22, size=(int(rng.integers(2, 6)), 2))
    pr = _problem(scen, [tuple(r) for r in radars], start=(2.0, 2.0, 2.0),
                  goal=(23.0, 23.0, 2.0))
    planner = ImprovedAStar(beam_width=int(rng.integers(8, 64)))
    before = None
    for _ in range(6):
        r = planner.replan(pr, ExpansionCap(3))
        now = planner.table.values.copy()
        if before is not None:
            assert np.all(now >= before)
        before = now
        if r.complete:
            break


def test_replan_keeps_learned_h_and_removal_forgets(scen1):
    pr = _problem(scen1, [(12.0, 2.0), (12.0, 6.0), (8.0, 4.0)], active=np.array([1, 1, 0], bool))
    planner = ImprovedAStar()
    planner.plan(pr)
    learned = planner.table.values.copy()
    assert np.isfinite(learned).any()
    # a pop-up: one more radar on, from a state along the route; learned h kept
    wp = planner._route
    popped = pr.moved_to(wp[2], np.arctan2(*(wp[3] - wp[2])[1::-1]),
                         active=np.array([1, 1, 1], bool), picture_id=1)
    r = planner.replan(popped)
    _ok(popped, r)
    assert np.all(planner.table.values >= learned)
    # a removal: forgotten
    removed = popped.moved_to(popped.start_km, popped.start_course_rad,
                              active=np.array([1, 0, 0], bool), picture_id=2)
    planner.replan(removed, ExpansionCap(1))
    # forgotten: only what one look-ahead learns (the root and its children) is in the table
    assert np.isfinite(planner.table.values).sum() <= 1 + len(planner.turns) * len(planner.climbs)


# ---------------------------------------------------------------- budgets
def test_deadline_returns_best_so_far(scen1):
    """A deadline far shorter than the search: it stops at its first check past the
    deadline, and the answer is APPROXIMATE, the route flown so far from the start
    (flyable). The clock moves 1 s per reading (tests._clocks): a 5 s deadline has passed by
    the 5th check, whatever the machine's speed (the first trial needs 10 look-aheads)."""
    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario3.yaml"))
    planner = ImprovedAStar(beam_width=None, trials=3)
    planner.plan(pr, ExpansionCap(1))  # the picture's initial h built outside the deadline
    clock = TickingClock()
    deadline = Deadline(5.0, clock=clock)
    r = planner.replan(pr, deadline)
    assert clock.readings_from(deadline.deadline) <= 2  # its stop check and its report
    assert 0 < r.stats["expansions"] <= 5 and deadline.reason in r.message
    assert r.status is PlannerStatus.APPROXIMATE
    np.testing.assert_allclose(r.waypoints_km[0], pr.start_km)
    assert check_route(r.waypoints_km, pr.limits, pr.region, pr.start_course_rad) == []
    assert np.linalg.norm(r.waypoints_km[-1] - pr.goal_km) > 1.0  # not at the goal: partial


def test_resumption_completes_over_several_calls(scen1):
    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario2.yaml"))
    planner = ImprovedAStar()
    statuses = []
    for _ in range(60):
        r = planner.replan(pr, ExpansionCap(2))
        statuses.append(r.status)
        if r.complete:
            break
    assert statuses[0] is PlannerStatus.APPROXIMATE
    assert statuses[-1] is PlannerStatus.EXACT
    assert len(statuses) > 2
    _ok(pr, r)
    again = planner.replan(pr, ExpansionCap(1))  # the same problem again: the same route
    np.testing.assert_allclose(again.waypoints_km, r.waypoints_km)


# ---------------------------------------------------------------- scenarios
@pytest.mark.parametrize("all_threats", [False, True])
@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3"])
def test_scenarios_reach_goal_flyably(name, all_threats):
    sc = load_scenario(MISSIONS / f"{name}.yaml")
    pr = problem_from_scenario(sc, all_threats=all_threats)
    r = ImprovedAStar().plan(pr)
    _ok(pr, r)
    print(f"{name} all={all_threats}: {r.length_km:.2f} km, P_h {_peak(pr, r.waypoints_km):.3f}")


@pytest.mark.parametrize("situation", ["original", "replanning"])
@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3"])
def test_scenario_compare_peak_detection_below_half(name, situation):
    # the compare command's two situations (the paper's Tables 5/7/9): goal, eq. 3-5 clean
    # (check_route on every route given and check_track on the flown track), P_h < 0.5
    from stealth_onboard.analysis.compare import run_one

    row = run_one(load_scenario(MISSIONS / f"{name}.yaml"), situation, "improved-astar")
    assert row.reached_goal
    assert row.violations == [], [v.message for v in row.violations][:3]
    assert row.p_h < 0.5, row.p_h


def test_random_layouts_always_complete(scen1):
    """Seeded random layouts of 4-13 radars, starts, courses and goals: every plan reaches the
    goal, flyably. Ten layouts, one of them needing 216 expansions and the others 25-65: each
    costs the unit run about a second."""
    rng = np.random.default_rng(20240607)
    fails = []
    for i in range(10):
        m = int(rng.integers(4, 14))
        radars = [tuple(p) for p in rng.uniform(2, 23, size=(m, 2))]
        start = (float(rng.uniform(1, 6)), float(rng.uniform(1, 6)), 2.0)
        goal = (float(rng.uniform(19, 25)), float(rng.uniform(19, 25)), float(rng.uniform(1, 3)))
        # the start course within 60 deg of the goal's bearing: a vehicle 1 km from the edge
        # flying out of the region cannot turn back inside it (2 r_min ~ 3.9 km)
        bearing = np.arctan2(goal[1] - start[1], goal[0] - start[0])
        pr = _problem(scen1, radars, start=start, goal=goal,
                      course=float(bearing + rng.uniform(-np.pi / 3, np.pi / 3)))
        r = ImprovedAStar().plan(pr)
        v = check_route(r.waypoints_km, pr.limits, pr.region, pr.start_course_rad)
        if not (r.complete and np.allclose(r.waypoints_km[-1], pr.goal_km) and not v):
            fails.append((i, r.status, r.message, [x.message for x in v][:2]))
    assert fails == []


def _random_scenario(base, rng, name):
    """A layout like the scenarios': 4-13 radars of the scenario type, a quarter of them
    pop-ups (time trigger 30-110 s, range 5 km), start, course and goal of ``base``."""
    from dataclasses import replace

    from stealth_onboard.scenario import Threat, Trigger

    t0 = base.threats[0]
    m = int(rng.integers(4, 14))
    xy = rng.uniform(3, 23, size=(m, 2))
    n_pop = max(1, round(0.25 * m))
    threats = tuple(
        Threat(f"T{j + 1}", float(x), float(y), 0.0, t0.c1, t0.c2,
               "popup" if j >= m - n_pop else "known",
               Trigger(float(rng.uniform(30, 110)), 5.0) if j >= m - n_pop else None)
        for j, (x, y) in enumerate(xy))
    return replace(base, name=name, threats=threats, _net=None)


def test_random_scenarios_fly_clean_in_both_situations(scen1):
    # compare's two situations on seeded random layouts: the goal, and no eq. 3-5 breach on
    # any route given (check_route) or on the flown track (check_track)
    from stealth_onboard.analysis.compare import run_one

    rng = np.random.default_rng(4242)
    for i in range(4):
        sc = _random_scenario(scen1, rng, f"random{i}")
        for situation in ("original", "replanning"):
            row = run_one(sc, situation, "improved-astar")
            assert row.reached_goal, (i, situation)
            assert row.violations == [], (i, situation, [v.message for v in row.violations][:2])


def test_a_turn_is_judged_from_the_course_flown_into_it_too():
    # after a start turn the arc ends short of the chord's course: a turn planned as 60 deg
    # between chords is flown as 61.6 deg, which check_route refuses (eq. 3)
    from stealth_onboard.planning.improved_astar import _turn_ok

    r_min, phi = 1.97, math.radians(60.0)
    legs = np.array([3.0]), np.array([3.0])
    assert _turn_ok(np.radians([60.0]), np.radians([60.0]), *legs, r_min, phi)[0]
    assert not _turn_ok(np.radians([60.0]), np.radians([61.6]), *legs, r_min, phi)[0]
    assert not _turn_ok(np.radians([61.6]), np.radians([60.0]), *legs, r_min, phi)[0]


def test_the_lattice_field_takes_each_place_at_its_best_altitude():
    # goal at 1 km, ceiling at 3 km, a ground radar: flying high is safer. The field tabled
    # at the goal's altitude alone charges the threat as if flown at 1 km everywhere; with
    # the band's altitudes each node takes the lowest P_Net, so the threat excess can only
    # fall, and does near the radar
    from stealth_onboard.physics.detection import NettedRadar, RadarSite
    from stealth_onboard.physics.limits import VehicleLimits
    from stealth_onboard.planning._cost_to_go import LatticeCostToGo
    from stealth_onboard.scenario import Region

    sc = load_scenario(MISSIONS / "scenario1.yaml")
    site = RadarSite("R", 12.0, 10.0, 0.0, 1.5, 6.25e-15)
    net = NettedRadar((site,), sc.net.rcs, sc.net.scans, sc.net.fusion)
    region = Region((0.0, 25.0), (0.0, 20.0), (0.5, 3.0))
    pr = PlanningProblem(np.array([2.0, 10.0, 1.0]), 0.0, np.array([22.0, 10.0, 1.0]),
                         VehicleLimits(), region, net, np.ones(1, bool))
    turns = np.radians(np.arange(-60.0, 61.0, 15.0))
    goal_only = LatticeCostToGo(pr, 3.0, turns, 0.0, 12)
    band = LatticeCostToGo(pr, 3.0, turns, 0.0, 12, levels=2)
    assert goal_only.altitudes.tolist() == [1.0]
    assert band.altitudes.tolist() == [0.5, 1.0, 3.0]
    assert np.all(band.values <= goal_only.values + 1e-9)
    here = np.array([[8.0, 10.0, 1.0]])
    assert band(here, [0.0])[0] < goal_only(here, [0.0])[0] - 1.0


def test_the_choice_prices_the_sequence_peak_below_the_soft_limit():
    # a generated dense net (layouts.generate("dense", 3, 11)[2], 22 radars): eq. 18 prices
    # P_Net below P_c only through its mean, so two routes within 0.5 of each other in cost
    # peak at 0.28 and 0.05; the choice's peak_rate (20 per unit of the sequence's peak, the
    # refinement's trade-off) takes the low one, for 0.4 of cost
    from stealth_onboard.layouts import generate
    from stealth_onboard.planning.cost import route_peak_p_net

    pr = problem_from_scenario(generate("dense", 3, 11)[2])
    plain = ImprovedAStar(peak_rate=0.0).plan(pr)
    priced = ImprovedAStar().plan(pr)
    _ok(pr, plain)
    _ok(pr, priced)
    assert route_peak_p_net(pr, priced.waypoints_km) < 0.1
    assert route_peak_p_net(pr, plain.waypoints_km) > 0.2
    # the default rate is the problem's CostWeights.peak_rate (the one route trade-off)
    zero = dataclasses.replace(pr, weights=dataclasses.replace(pr.weights, peak_rate=0.0))
    np.testing.assert_array_equal(ImprovedAStar().plan(zero).waypoints_km, plain.waypoints_km)
    assert ImprovedAStar("paper").peak_rate == 0.0  # the paper's rule: eq. 20 as written
    with pytest.raises(ValueError, match="peak_rate"):
        ImprovedAStar(peak_rate=-1.0)


def test_half_steps_give_room_to_turn_at_the_region_edge():
    # a takeover 2 km from the east edge of a generated wide region (layouts.generate("wide",
    # 5, 11)[4], every radar on), flying -17.7 deg toward that edge: no 4-step sequence of
    # 2.5 km steps turns back inside the region; with the fine_step (half-step) look-ahead
    # that a dead end tries, it does, and the route is flyable from the start course
    from stealth_onboard.layouts import generate

    pr = problem_from_scenario(generate("wide", 5, 11)[4])
    q = pr.moved_to(np.array([39.16, 25.61, 3.0]), math.radians(-17.68), t0_s=pr.t0_s,
                    active=np.ones(len(pr.active), bool), picture_id=1)
    # (the start's long steps, the next rescue when nothing leaves the start, off as well)
    off = ImprovedAStar(fine_step=None, start_long_steps=None).plan(q)
    assert off.status is PlannerStatus.INFEASIBLE
    _ok(q, ImprovedAStar().plan(q))
    assert ImprovedAStar("paper").fine_step is None
    with pytest.raises(ValueError, match="fine_step"):
        ImprovedAStar(fine_step=1.0)


def _dense_plan(k: int) -> tuple[float, float]:
    """Plan layout k of the dense family (seed 1), every known threat; its (peak, eq. 18 cost)."""
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_cost, route_peak_p_net

    pr = problem_from_scenario(generate_one("dense", 1, k))
    res = ImprovedAStar().plan(pr)
    _ok(pr, res)
    return route_peak_p_net(pr, res.waypoints_km), route_cost(pr, res.waypoints_km)


def test_the_lattice_field_does_not_lead_into_a_corridor_the_choice_refuses():
    # a generated dense net (layouts.generate_one("dense", 1, 117), 16 radars known): the
    # lattice field priced its soft limit from P_c = 0.4, the choice from P_c - margin = 0.3,
    # so the field's cheapest way led north between radars at 0.3-0.4, where every 4-step
    # sequence then met the choice's kappa term; both trials pushed through at 0.81 / 0.91
    # (eq. 18 cost 113) where SAS flies south at 0.23 (cost 51)
    peak, cost = _dense_plan(117)
    assert peak < 0.4 and cost < 60.0


def test_the_step_after_a_start_turn_is_priced_from_the_course_flown_into_it():
    # a takeover in a generated dense net (layouts.generate_one("dense", 1, 62), every threat
    # on, the state a replanning flight reached at 41.1 s): the start turn ends on its
    # tangent's course, so the vehicle banks at the next waypoint even where the chords run
    # straight on; priced from the chord's course (no turn) that waypoint sat over the pop-up
    # R23 and the flight met 0.68 there (SAS from the same state: 0.16)
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_peak_p_net

    pr = problem_from_scenario(generate_one("dense", 1, 62))
    q = pr.moved_to(np.array([7.607, 13.385, 2.945]), math.radians(-10.25), t0_s=41.1,
                    active=np.ones(len(pr.active), bool), picture_id=1)
    res = ImprovedAStar().plan(q)
    _ok(q, res)
    assert route_peak_p_net(q, res.waypoints_km) < 0.4


def test_the_look_ahead_can_climb_to_where_the_field_assumes_it_flies():
    # a generated dense net (layouts.generate_one("dense", 1, 152), 16 radars known), start at
    # 2 km: the lattice field takes each place at its best altitude (the band's top, 3 km,
    # here), but with climbs at the first depth only the 4-step look-ahead could reach 2.5 km,
    # so every sequence from the start met 0.55 below the radars' corridor; the choice took
    # the least bad, and both trials flew 0.70 (eq. 18 cost 111) where SAS climbs to 3 km in
    # two steps and flies 0.38 (53)
    peak, cost = _dense_plan(152)
    assert peak < 0.5 and cost < 60.0
    assert ImprovedAStar("paper").climb_depth == 4  # the paper's rule: no climbs anyway



def test_a_wandering_route_gets_a_trial_on_the_field_priced_as_eq18():
    # scenario 2, the first pop-up's state on the original route: the field prices each step
    # in the band P_c - margin .. P_c at kappa (the choice's threshold), the corridor north
    # to the goal lies in that band (0.36), so the field rated it several times its eq. 18
    # cost (h 71 at the start where the route costs 42); LRTA* never lowers an initial h and
    # both trials walked around it: 88 km at 0.66 (eq. 18 cost 107; SAS 24 km at 0.50)
    from stealth_onboard.planning.cost import route_cost, route_peak_p_net

    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario2.yaml"))
    active = np.ones(len(pr.active), bool)
    active[-1] = False  # known threats and the first pop-up
    q = pr.moved_to(np.array([8.67487011, 12.28578285, 3.0]), math.radians(45.0), t0_s=100.0,
                    active=active, picture_id=1)
    p = ImprovedAStar()
    res = p.plan(q)
    _ok(q, res)
    straight = float(np.hypot(*(q.goal_km[:2] - q.start_km[:2])))
    assert res.length_km < 1.5 * straight + 2 * p.step_km
    assert route_peak_p_net(q, res.waypoints_km) < 0.45
    assert route_cost(q, res.waypoints_km) < 60.0
    assert ImprovedAStar("paper").initial_h == "admissible"  # the paper's rule: no field



def test_a_route_through_p_c_gets_a_trial_on_the_worst_course_field():
    # fast-s1-k013 (layouts.generate_one("fast", 1, 13), 512 km/h, 5 radars known, the goal
    # in the region's corner): the field, priced at its bins' centres, has a corridor past R5
    # whose cheap centre course no move holds (P_Net 0.41 at the 345 deg bin's centre, 0.83 at
    # its edge), so the trials wandered: 73.6 km at 0.65 (eq. 18 cost 160; SAS 35 km at 0.50,
    # cost 81). The best route meets P_Net above P_c, so one more trial runs on the field
    # priced at each bin's worst course, with a fresh learned h: 31 km, cost 98
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_cost

    pr = problem_from_scenario(generate_one("fast", 1, 13))
    p = ImprovedAStar()
    res = p.plan(pr)
    _ok(pr, res)
    assert "worst_course_trial" in res.stats
    straight = float(np.hypot(*(pr.goal_km[:2] - pr.start_km[:2])))
    assert res.length_km < 1.5 * straight + 2 * p.step_km
    assert route_cost(pr, res.waypoints_km) < 110.0
    assert p._h_grid.tables[0].shape == (12, 26 * 26) and p._main is None  # set back after it
    assert p._h_grid is p._grid(pr)  # the centre-priced field, cached, is the main one again


def test_a_corridor_the_field_overprices_gets_a_trial_on_the_admissible_bound():
    # fast-s1-k014 (550 km/h, 6 radars known): the field's threat excess leads every trial
    # east past R0 and R7, whose route is priced at P_Net 0.30 and flown at 0.37 (eq. 18
    # cost 43.2); the west corridor, SAS's (0.26, cost 41.6), is priced higher by the field
    # and LRTA* never lowers an initial h. The flown peak is above P_c - margin, so one more
    # trial runs on the admissible bound alone and its route, cheaper by eq. 18, wins
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_cost, route_peak_p_net

    pr = problem_from_scenario(generate_one("fast", 1, 14))
    without = ImprovedAStar(retry_admissible=False).plan(pr)
    p = ImprovedAStar()
    res = p.plan(pr)
    _ok(pr, res)
    assert "admissible_trial" not in without.stats and "admissible_trial" in res.stats
    assert route_peak_p_net(pr, without.waypoints_km) > 0.35
    assert route_peak_p_net(pr, res.waypoints_km) < 0.3
    assert route_cost(pr, res.waypoints_km) < route_cost(pr, without.waypoints_km)
    assert p._main is None and p._h_grid is p._grid(pr)  # the field set back after it
    assert float(p._h_grid.values.max()) > 0.0


def test_a_start_turn_that_holds_every_step_gets_longer_first_steps():
    # fast-s3-k037's takeover at its second pop-up (559 km/h, 31 deg bank, r_min 4.06 km):
    # 0.98 km from the west edge on course 122 deg. The right turn's circle keeps 0.36 km
    # inside the region, but every step-long leg (and half-step) ends inside that circle, so
    # no sequence leaves the start: INFEASIBLE, where SAS plans a route. Legs of 2 and 3 steps
    # end outside it
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_peak_p_net

    pr = problem_from_scenario(generate_one("fast", 3, 37))
    q = pr.moved_to(np.array([0.9828455962491665, 15.657728473185117, 3.0]),
                    2.129507839191816, t0_s=87.9, active=np.ones(len(pr.active), bool),
                    picture_id=1)
    assert ImprovedAStar(start_long_steps=None).plan(q).status is PlannerStatus.INFEASIBLE
    p = ImprovedAStar()
    res = p.plan(q)
    _ok(q, res)
    first = float(np.hypot(*(res.waypoints_km[1, :2] - q.start_km[:2])))
    assert first > 1.5 * p.step_km
    assert route_peak_p_net(q, res.waypoints_km) < 0.3
    assert ImprovedAStar("paper").start_long_steps is None
    with pytest.raises(ValueError, match="start_long_steps"):
        ImprovedAStar(start_long_steps=(0.5,))


def test_complete_routes_compete_by_eq18_plus_the_peak_rate_times_the_flown_peak():
    # scenario 1's replan at its first pop-up completes routes whose eq. 18 order and J order
    # differ (by eq. 18 alone it returned a route flown at 0.368; by J, one at 0.333)
    from stealth_onboard.physics.trajectory import sample_route
    from stealth_onboard.planning.cost import route_cost, route_peak_p_net

    sc = load_scenario(MISSIONS / "scenario1.yaml")
    pr = problem_from_scenario(sc)
    p = ImprovedAStar()
    r = p.plan(pr)
    track = sample_route(r.waypoints_km, pr.limits, 0.1, start_course_rad=pr.start_course_rad)
    trig = sc.trigger_times(track.t_s, track.xyz_km)
    i = min(int(np.searchsorted(track.t_s, float(np.min(trig[sc.popup_mask])))), len(track) - 1)
    q = pr.moved_to(track.xyz_km[i], float(track.course_rad[i]), t0_s=track.t_s[i],
                    active=trig <= track.t_s[i] + 1e-9, picture_id=1)
    seen = []
    score = p._score
    p._score = lambda problem, wp: seen.append(wp) or score(problem, wp)
    res = p.replan(q)
    _ok(q, res)

    def j(wp):
        return route_cost(q, wp) + q.weights.peak_rate * route_peak_p_net(q, wp)

    assert len(seen) >= 2
    by_j = min(seen, key=j)
    by_cost = min(seen, key=lambda wp: route_cost(q, wp))
    assert route_cost(q, by_cost) < route_cost(q, by_j)  # the two orders differ here
    np.testing.assert_array_equal(res.waypoints_km, by_j)
    assert res.cost == route_cost(q, res.waypoints_km)  # the result's cost is eq. 18's, not J
    paper = ImprovedAStar("paper")
    paper.plan(q)
    scored = paper._score(q, by_j)  # the paper: eq. 18 alone, no peak priced
    assert scored.score == scored.cost == route_cost(q, by_j) and scored.flown_peak is None


def test_no_admissible_trial_below_the_margin_nor_in_the_paper_variant():
    from stealth_onboard.planning.cost import route_peak_p_net

    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario3.yaml"))
    res = ImprovedAStar().plan(pr)
    assert route_peak_p_net(pr, res.waypoints_km) <= pr.weights.p_limit - 0.1
    assert "admissible_trial" not in res.stats
    assert ImprovedAStar("paper").retry_admissible is False
    with pytest.raises(ValueError, match="retry_admissible"):
        ImprovedAStar(retry_admissible="yes")


def test_the_worst_course_trial_starts_only_when_the_budget_leaves_room_for_its_field():
    # its field is built whole before the trial and cannot be interrupted: with less work
    # left than 4x the main field's point-radar pairs a cycle would overrun its budget.
    # fast-s1-k014 at its last replan of a replanning flight (t = 96.2 s, every threat on):
    # every route from here meets P_Net 0.6, so the extra trial is due
    from stealth_onboard.clock import ManualClock
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.termination import Deadline, WorkBudget

    pr = problem_from_scenario(generate_one("fast", 1, 14))
    q = pr.moved_to(np.array([17.92926682, 8.23766021, 3.0]), 0.056569157444352314, t0_s=96.2,
                    active=np.ones(len(pr.active), bool), picture_id=1)
    without = WorkBudget(1e12)
    # the admissible trial, due here too after it, off: the work before it is what counts
    p = ImprovedAStar(retry_course_samples=None, retry_admissible=False)
    assert p.plan(q, without).status is PlannerStatus.EXACT
    pairs = p._h_grid.pairs
    for units, runs in ((without.used + 2 * pairs, False), (without.used + 8 * pairs, True)):
        res = ImprovedAStar(retry_admissible=False).plan(q, WorkBudget(units))
        assert res.status is PlannerStatus.EXACT
        assert ("worst_course_trial" in res.stats) is runs
        assert (res.stats.get("worst_course_skipped") == "budget") is not runs
    # a deadline on a clock that is not the wall clock (a sim's, here a frozen one) is not
    # held against wall-time estimates: the same run on any machine
    res = ImprovedAStar().plan(q, Deadline(1e-6, clock=ManualClock()))
    assert "worst_course_trial" in res.stats


def test_no_worst_course_trial_below_p_c_nor_in_the_paper_variant(scen1):
    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario3.yaml"))
    res = ImprovedAStar().plan(pr)
    assert "worst_course_trial" not in res.stats
    assert ImprovedAStar("paper").retry_course_samples is None
    assert ImprovedAStar(retry_course_samples=None).retry_course_samples is None
    with pytest.raises(ValueError, match="retry_course_samples"):
        ImprovedAStar(retry_course_samples=1)


def test_a_route_flown_through_the_net_gets_a_rescue_search_below_the_level():
    # fast-s1-k044's original plan: every trial's route is flown above 0.6 (SAS's too), but a
    # flyable route below 0.5 exists. The trials' best is flown above rescue_above (0.5), so
    # the rescue search runs (the reference lattice, legs priced above 0.49 left out) and its
    # route, flown below the level, is taken
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning.cost import route_peak_p_net

    pr = problem_from_scenario(generate_one("fast", 1, 44))
    without = ImprovedAStar(rescue_above=None).plan(pr)
    assert "rescue" not in without.stats
    assert route_peak_p_net(pr, without.waypoints_km) > 0.6
    res = ImprovedAStar().plan(pr)
    _ok(pr, res)
    rescue = res.stats["rescue"]
    assert rescue["status"] == "EXACT" and rescue["taken"]
    peak = route_peak_p_net(pr, res.waypoints_km)
    assert peak < 0.5 and rescue["flown_peak"] == pytest.approx(peak)
    assert rescue["before"] == pytest.approx(route_peak_p_net(pr, without.waypoints_km))


def test_a_rescue_cut_short_by_the_termination_leaves_the_trials_route():
    # the same layout with a cap 20 look-aheads past what the trials take: the rescue starts,
    # is stopped after 20 of its states, and the trials' route is answered, EXACT
    from stealth_onboard.layouts import generate_one

    pr = problem_from_scenario(generate_one("fast", 1, 44))
    without = ImprovedAStar(rescue_above=None).plan(pr)
    res = ImprovedAStar().plan(pr, ExpansionCap(without.stats["expansions"] + 20))
    assert res.status is PlannerStatus.EXACT
    assert res.stats["rescue"]["status"] == "APPROXIMATE"
    assert res.stats["rescue"]["expansions"] <= 21 and not res.stats["rescue"]["taken"]
    np.testing.assert_array_equal(res.waypoints_km, without.waypoints_km)


def test_a_rescue_route_still_above_the_level_is_taken_only_if_it_scores_lower(monkeypatch):
    # fast-s1-k044 with the rescue's legs allowed up to 0.6: its route is flown at 0.59, lower
    # than the trials' 0.67 but above the level, and it scores higher J, so it is not taken
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.planning import improved_astar

    monkeypatch.setattr(improved_astar, "_RESCUE_SLACK", -0.1)
    pr = problem_from_scenario(generate_one("fast", 1, 44))
    without = ImprovedAStar(rescue_above=None).plan(pr)
    p = ImprovedAStar()
    found = []
    score = p._score
    p._score = lambda problem, wp: found.append(score(problem, wp)) or found[-1]
    res = p.plan(pr)
    rescue = res.stats["rescue"]
    assert rescue["status"] == "EXACT" and rescue["violations"] == 0
    assert rescue["before"] > rescue["flown_peak"] > 0.5 and not rescue["taken"]
    assert found[-1].score > min(f.score for f in found[:-1])  # the rescue's J is higher
    np.testing.assert_array_equal(res.waypoints_km, without.waypoints_km)


def test_a_rescue_is_not_started_when_the_budget_leaves_too_little():
    # a daemon cycle's work budget: what the trials leave is below _RESCUE_MIN_UNITS, so the
    # rescue is skipped (it could not finish, and would take the refinement's share)
    from stealth_onboard.layouts import generate_one
    from stealth_onboard.physics import work
    from stealth_onboard.planning.termination import WorkBudget

    pr = problem_from_scenario(generate_one("fast", 1, 44))
    before = work.done()
    without = ImprovedAStar(rescue_above=None).plan(pr)
    trials = work.done() - before
    res = ImprovedAStar().plan(pr, WorkBudget(trials + 5e5))
    assert res.status is PlannerStatus.EXACT
    assert res.stats["rescue"]["status"] == "SKIPPED" and not res.stats["rescue"]["taken"]
    np.testing.assert_array_equal(res.waypoints_km, without.waypoints_km)
    room = ImprovedAStar().plan(pr, WorkBudget(trials + 2e6))  # room to start, not finish
    assert room.stats["rescue"]["status"] == "APPROXIMATE"
    assert room.stats["rescue"]["flown_peak"] is None  # no complete route to judge


def test_no_rescue_below_the_level_nor_in_the_paper_variant():
    from stealth_onboard.layouts import generate_one

    pr = problem_from_scenario(load_scenario(MISSIONS / "scenario2.yaml"))
    assert "rescue" not in ImprovedAStar().plan(pr).stats
    paper = ImprovedAStar("paper")
    assert paper.rescue_above is None
    assert "rescue" not in paper.plan(problem_from_scenario(generate_one("fast", 1, 44))).stats
    for bad in ({"rescue_above": 1.5}, {"rescue_above": 0.005}, {"rescue_states": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            ImprovedAStar(**bad)
