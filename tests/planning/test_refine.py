"""Route refinement: never worse, better where the lattice route is poor, anytime, wrapped."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stealth_onboard.clock import ManualClock
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits, check_route
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.cost import route_cost, route_peak_p_net
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.refine import (
    RefinedPlanner,
    RefineParams,
    reanchor,
    refine_route,
    remaining_s,
)
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import Cancelled, Deadline, ExpansionCap, Never
from stealth_onboard.planning.weights import CostWeights
from stealth_onboard.scenario import Region, load_scenario, problem_from_scenario
from tests._clocks import TickingClock

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
REGION = Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0))
W = CostWeights().peak_rate  # the route trade-off refinement minimises with


@pytest.fixture(scope="module")
def scen1():
    return load_scenario(MISSIONS / "scenario1.yaml")


def _problem(scenario, radars_xy, start=(2.0, 10.0, 1.0), goal=(22.0, 10.0, 1.0), c2=6.25e-15):
    # c2 6.25e-15: P_net about 0.6 at 4 km from a radar at 1 km altitude, falling off within a
    # few km (the paper's c2 makes a plateau of P_net ~ 1 that no local move gets out of)
    sites = [RadarSite(f"R{i}", x, y, 0.0, 1.5, c2) for i, (x, y) in enumerate(radars_xy)]
    net = NettedRadar(tuple(sites), scenario.net.rcs, scenario.net.scans, scenario.net.fusion)
    course = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return PlanningProblem(np.array(start), course, np.array(goal), VehicleLimits(), REGION, net,
                           np.ones(len(sites), bool))


def _line(a, b, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + (b - a) * (np.arange(n + 1) / n)[:, None]


def _j(problem, wp):
    return route_cost(problem, wp) + W * route_peak_p_net(problem, wp)


def test_straight_route_past_a_radar_is_bent_away_and_gets_safer(scen1):
    # A radar 4 km beside a straight route: moving the waypoints away lowers the peak a lot.
    problem = _problem(scen1, [(12.0, 14.0)])
    wp = _line(problem.start_km, problem.goal_km, 6)
    out, stats = refine_route(problem, wp)
    assert not stats.kept_input and stats.moves > 0
    assert stats.peak_before > 0.5
    assert route_peak_p_net(problem, out) < stats.peak_before - 0.2
    assert _j(problem, out) < _j(problem, wp)
    np.testing.assert_allclose(out[0], wp[0])
    np.testing.assert_allclose(out[-1], wp[-1])
    assert check_route(out, problem.limits, problem.region, problem.start_course_rad) == []
    # away from the radar: farther from it, or higher (P_net falls with altitude here)
    def clearance(route):
        d = np.hypot(route[1:-1, 0] - 12.0, route[1:-1, 1] - 14.0)
        return float(np.min(d + route[1:-1, 2]))

    assert clearance(out) > clearance(wp)


def test_the_trade_off_is_the_problems_peak_rate(scen1):
    """J = cost + peak_rate x peak with the problem's CostWeights.peak_rate (the one route
    trade-off): at 0 only cost counts, at 1000 the peak does."""
    problem = _problem(scen1, [(12.0, 14.0)])
    wp = _line(problem.start_km, problem.goal_km, 6)
    out = {}
    for rate in (0.0, 1000.0):
        q = dataclasses.replace(problem, weights=dataclasses.replace(problem.weights,
                                                                     peak_rate=rate))
        route, _ = refine_route(q, wp)
        out[rate] = (route_cost(q, route), route_peak_p_net(q, route))
    assert out[1000.0][1] < out[0.0][1] - 0.02  # lower peak ...
    assert out[1000.0][0] > out[0.0][0] + 0.5  # ... bought with path


def test_needless_waypoints_are_dropped_in_an_empty_sky(scen1):
    problem = _problem(scen1, [(12.0, 24.5)])  # far away: P_net ~ 0 on the route
    zigzag = np.array([[2, 10, 1], [6, 11, 1], [10, 9, 1], [14, 11, 1], [18, 9, 1], [22, 10, 1]],
                      float)
    out, stats = refine_route(problem, zigzag)
    assert stats.dropped >= 1 and len(out) < len(zigzag)
    assert route_cost(problem, out) < route_cost(problem, zigzag) - 0.2


_SCEN1 = load_scenario(MISSIONS / "scenario1.yaml")


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(4.0, 20.0), st.floats(4.0, 16.0)), min_size=1, max_size=4),
       st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
       st.sampled_from([Never, "expired", "tiny"]))
def test_never_worse_never_unflyable(radars, bumps, stop):
    problem = _problem(_SCEN1, radars)
    wp = _line(problem.start_km, problem.goal_km, 5)
    wp[1:5, 1] += np.asarray(bumps)  # a wiggly but (often) flyable route
    flyable = not check_route(wp, problem.limits, problem.region, problem.start_course_rad)
    term = (Never() if stop is Never else Deadline(0.0) if stop == "expired"
            else ExpansionCap(0) | Deadline(0.01))
    out, stats = refine_route(problem, wp, term)
    p0, p1 = route_peak_p_net(problem, wp), route_peak_p_net(problem, out)
    assert p1 <= p0 + 1e-12
    assert _j(problem, out) <= _j(problem, wp) + 1e-9
    np.testing.assert_allclose(out[0], wp[0])
    np.testing.assert_allclose(out[-1], wp[-1])
    if stats.kept_input:
        np.testing.assert_array_equal(out, wp)
    else:  # a changed route is always flyable, whatever the input was
        assert check_route(out, problem.limits, problem.region, problem.start_course_rad) == []
    if flyable:
        assert check_route(out, problem.limits, problem.region, problem.start_course_rad) == []
    if stop == "expired":
        assert stats.stopped_early and stats.kept_input


def test_refinement_of_planner_routes_on_a_paper_scenario_is_no_worse_and_often_better():
    scen = load_scenario(MISSIONS / "scenario2.yaml")
    problem = problem_from_scenario(scen, all_threats=True)
    res = make_planner("improved-astar").plan(problem)
    out, stats = refine_route(problem, res.waypoints_km)
    assert stats.peak_after <= stats.peak_before
    assert stats.peak_after == pytest.approx(route_peak_p_net(problem, out))
    assert stats.cost_after == pytest.approx(route_cost(problem, out))
    assert check_route(out, problem.limits, problem.region, problem.start_course_rad) == []


def test_remaining_s_finds_the_earliest_deadline():
    assert remaining_s(None) == math.inf
    assert remaining_s(Never() | Cancelled()) == math.inf
    clock = ManualClock(3.0)
    t = remaining_s(Cancelled() | (Deadline(5.0, clock=clock) | Deadline(0.5, clock=clock)))
    assert t == 0.5
    clock.advance(0.25)
    assert remaining_s(Deadline(0.5, start=3.0, clock=clock)) == 0.25


class _Inner:
    name = "fake"

    def __init__(self, status=PlannerStatus.EXACT, wp=None):
        self.status, self.wp, self.seen, self.resets = status, wp, [], 0

    def _answer(self, problem, termination):
        self.seen.append(remaining_s(termination))
        return make_result(problem, self.name, self.status, self.wp)

    plan = replan = _answer

    def reset(self):
        self.resets += 1


def test_refined_planner_gives_the_inner_planner_its_share_and_refines_exact_routes(scen1):
    problem = _problem(scen1, [(12.0, 14.0)])
    wp = _line(problem.start_km, problem.goal_km, 6)
    inner = _Inner(wp=wp)
    planner = RefinedPlanner(inner, plan_share=0.5)
    assert planner.name == "fake+refine"
    # on a clock that stands still: the share is exact, and the refinement is never cut
    res = planner.replan(problem, Deadline(2.0, clock=ManualClock()))
    assert inner.seen[0] == 1.0  # half of the two seconds left
    assert res.status is PlannerStatus.EXACT and res.algorithm == "fake+refine"
    assert res.stats["refine"]["peak_after"] < res.stats["refine"]["peak_before"]
    assert res.cost == pytest.approx(route_cost(problem, res.waypoints_km))
    planner.reset()
    assert inner.resets == 1
    # no deadline: the inner planner runs unbounded, then the refinement to convergence
    planner.plan(problem, None)
    assert inner.seen[-1] == math.inf


def test_refined_planner_passes_incomplete_results_through(scen1):
    problem = _problem(scen1, [(12.0, 14.0)])
    part = _line(problem.start_km, (12.0, 10.0, 1.0), 3)
    res = RefinedPlanner(_Inner(PlannerStatus.APPROXIMATE, part)).replan(problem, Deadline(1.0))
    assert res.status is PlannerStatus.APPROXIMATE and "refine" not in res.stats
    np.testing.assert_array_equal(res.waypoints_km, part)
    # a failed search is never covered up, whatever was offered
    planner = RefinedPlanner(_Inner(PlannerStatus.INFEASIBLE, part))
    planner.offer(_line(problem.start_km, problem.goal_km, 6))
    assert planner.replan(problem, Deadline(1.0)).status is PlannerStatus.INFEASIBLE


def test_an_offered_route_competes_once_and_answers_an_unfinished_search(scen1):
    problem = _problem(scen1, [(12.0, 14.0)])
    straight = _line(problem.start_km, problem.goal_km, 6)  # over the radar
    planner = RefinedPlanner(_Inner(wp=straight))
    good = planner.replan(problem, None).waypoints_km  # refined off the radar
    flown = np.vstack([problem.start_km - np.array([0.5, 0.0, 0.0]), good[1:]])
    # the vehicle flies ``good``; a fresh planner (no previous route) is offered it, 0.3 km on
    later = problem.moved_to(problem.start_km + np.array([0.3, 0.0, 0.0]),
                             problem.start_course_rad)
    fresh = _Inner(wp=np.vstack([later.start_km, straight[1:]]))
    planner = RefinedPlanner(fresh)
    planner.offer(flown)
    res = planner.replan(later, Deadline(0.0))
    assert res.stats["refine"]["start"] == "offered"
    np.testing.assert_allclose(res.waypoints_km[0], later.start_km)  # re-anchored
    assert route_peak_p_net(later, res.waypoints_km) < route_peak_p_net(
        later, fresh.wp) - 0.2
    # once only: the next call has its own refined route, not the offer
    assert planner.replan(later, Deadline(0.0)).stats["refine"]["start"] == "previous"
    # an unfinished search with a flyable alternative: that one, refined, as a complete route
    stuck = RefinedPlanner(_Inner(PlannerStatus.APPROXIMATE,
                                  _line(later.start_km, (12.0, 10.0, 1.0), 3)))
    stuck.offer(flown)
    res = stuck.replan(later, Deadline(1.0))
    assert res.status is PlannerStatus.EXACT and problem.at_goal(res.waypoints_km[-1])[0]
    assert res.stats["refine"]["inner_status"] == PlannerStatus.APPROXIMATE.value
    assert res.stats["refine"]["start"] == "offered"
    assert "unfinished" in res.message
    assert res.interim  # the search goes on: a better route may follow
    assert not planner.replan(later, Deadline(0.0)).interim  # a finished search's answer
    # an offer that does not reach the goal, or is not flyable from the start, is ignored
    stuck = RefinedPlanner(_Inner(PlannerStatus.APPROXIMATE, flown[:2]))
    stuck.offer(flown[:-1])
    assert stuck.replan(later, Deadline(1.0)).status is PlannerStatus.APPROXIMATE
    behind = problem.moved_to(later.start_km, problem.start_course_rad + math.pi)
    stuck.offer(flown)
    assert stuck.replan(behind, Deadline(1.0)).status is PlannerStatus.APPROXIMATE


def test_refinement_stops_at_its_deadline(scen1):
    problem = _problem(scen1, [(8.0, 12.5), (12.0, 7.5), (16.0, 12.5)])
    wp = _line(problem.start_km, problem.goal_km, 8)
    # on a clock that moves 1 s per reading (tests._clocks), a 10 s deadline has passed by
    # the 10th check (one per sweep and per waypoint tried): the 2nd of the many sweeps that
    # a 1 m minimum step would take, whatever the machine's speed
    clock = TickingClock()
    deadline = Deadline(10.0, clock=clock)
    _, stats = refine_route(problem, wp, deadline, RefineParams(min_step_km=0.001))
    assert clock.readings_from(deadline.deadline) == 1  # it stopped at its first look
    assert stats.stopped_early and stats.sweeps == 2


@pytest.mark.parametrize(("kw", "word"), [
    ({"step_km": 0}, "step_km"), ({"min_step_km": 1.0}, "min_step_km"),
    ({"climb_fraction": -0.1}, "climb_fraction"), ({"drop_waypoints": 1}, "drop_waypoints"),
    ({"samples_per_km": 0}, "samples_per_km"), ({"max_sweeps": 0}, "max_sweeps")])
def test_bad_params_are_refused_by_name(kw, word):
    with pytest.raises(ValueError, match=word):
        RefineParams(**kw)
    with pytest.raises(ValueError, match="plan_share"):
        RefinedPlanner(_Inner(), plan_share=0.0)


def test_reanchor_keeps_what_is_ahead_of_the_start():
    route = np.array([[0, 0, 1], [4, 0, 1], [8, 3, 1], [12, 3, 1]], float)
    out = reanchor(route, (5.0, 0.9, 1.2))  # on the second leg, 0.1 km off it
    np.testing.assert_allclose(out, [[5.0, 0.9, 1.2], [8, 3, 1], [12, 3, 1]])
    np.testing.assert_allclose(reanchor(route, (4.0, 0.0, 1.0)), [[4, 0, 1], [8, 3, 1], [12, 3, 1]])
    assert reanchor(route, (5.0, -2.0, 1.0)) is None  # 2 km off the route
    assert reanchor(route, (12.0, 3.0, 1.0)) is None  # nothing left
    assert reanchor(route[:1], (0.0, 0.0, 1.0)) is None


def test_reanchor_on_a_route_that_comes_back_past_its_start():
    # out east and back west 0.25 km north of the start: at (1, 0.15) the way back is
    # nearer (0.10 km) than the first leg (0.15 km), but the first leg is the one being flown
    loop = np.array([[0, 0, 1], [5, 0, 1], [5, 0.25, 1], [0.5, 0.25, 1], [0.5, 5, 1]], float)
    out = reanchor(loop, (1.0, 0.15, 1.0))
    np.testing.assert_allclose(out, [[1.0, 0.15, 1.0], *loop[1:]])
    # just past a corner: the leg it is on, not the first one whose end is within reach
    route = np.array([[0, 0, 1], [4, 0, 1], [8, 3, 1], [12, 3, 1]], float)
    np.testing.assert_allclose(reanchor(route, (4.3, 0.2, 1.0)),
                               [[4.3, 0.2, 1.0], [8, 3, 1], [12, 3, 1]])


def test_warm_start_carries_the_refined_route_to_the_next_call(scen1):
    from dataclasses import replace as dc_replace

    problem = _problem(scen1, [(12.0, 14.0)])
    straight = _line(problem.start_km, problem.goal_km, 6)
    inner = _Inner(wp=straight)
    planner = RefinedPlanner(inner)
    first = planner.replan(problem, None)
    assert first.stats["refine"]["start"] == "planner"
    # one second later, 0.14 km on, the inner planner offers the poor straight route again
    later = problem.moved_to(problem.start_km + np.array([0.14, 0.0, 0.0]),
                             problem.start_course_rad)
    inner.wp = straight.copy()
    inner.wp[0] = later.start_km
    # no time to refine at all: the warm start alone gives the good route back
    second = planner.replan(later, Deadline(0.0))
    assert second.stats["refine"]["start"] == "previous"
    cold = RefinedPlanner(_Inner(wp=inner.wp), warm_start=False).replan(later, Deadline(0.0))
    assert cold.stats["refine"]["start"] == "planner"
    assert route_peak_p_net(later, second.waypoints_km) < route_peak_p_net(
        later, cold.waypoints_km) - 0.2
    np.testing.assert_allclose(second.waypoints_km[1:], first.waypoints_km[1:])
    # a new goal, or a reset, forgets the route
    moved_goal = dc_replace(later, goal_km=np.array([22.0, 12.0, 1.0]))
    inner.wp = _line(later.start_km, moved_goal.goal_km, 6)
    assert planner.replan(moved_goal, None).stats["refine"]["start"] == "planner"
    planner.reset()
    inner.wp = straight.copy()
    inner.wp[0] = later.start_km
    assert planner.replan(later, None).stats["refine"]["start"] == "planner"


class _SlowSearch:
    """Needs ``calls`` calls from one start to finish (an LRTA* trial continues only from the
    start it began at); records the starts it was asked to search from."""

    name = "slow"
    resumes_from_start = True

    def __init__(self, wp_from, calls=2, so_far=()):
        self.wp_from, self.calls, self.starts = wp_from, calls, []
        self.so_far = so_far  # the unfinished route's waypoints after its start (km offsets)

    def plan(self, problem, termination):
        start = tuple(np.round(problem.start_km, 9))
        self.starts.append(start)
        done = self.starts.count(start) >= self.calls
        if not done:
            return make_result(problem, self.name, PlannerStatus.APPROXIMATE,
                               [problem.start_km] + [problem.start_km + d for d in self.so_far])
        return make_result(problem, self.name, PlannerStatus.EXACT, self.wp_from(problem))

    replan = plan

    def reset(self):
        self.starts.clear()


def test_an_unfinished_search_is_resumed_from_its_own_start(scen1):
    problem = _problem(scen1, [(12.0, 14.0)])
    # the search's route: a dog-leg south of the radar, from whatever start it is given
    via = np.array([[7.0, 8.5, 1.0], [17.0, 8.5, 1.0]])
    inner = _SlowSearch(lambda p: np.vstack([p.start_km, via, p.goal_km]))
    planner = RefinedPlanner(inner)
    starts = [problem.moved_to(problem.start_km + np.array([0.2 * k, 0.0, 0.0]),
                               problem.start_course_rad) for k in range(4)]
    first = planner.replan(starts[0], Deadline(1.0))
    assert first.status is PlannerStatus.APPROXIMATE  # nothing to answer with yet
    second = planner.replan(starts[1], Deadline(1.0))
    # the search went on from its own start and finished; its route, seen from the start
    # of this call, was refined
    assert inner.starts == [tuple(starts[0].start_km)] * 2
    assert second.status is PlannerStatus.EXACT
    np.testing.assert_allclose(second.waypoints_km[0], starts[1].start_km)
    assert second.stats["refine"]["start"] == "planner"
    assert second.stats["refine"]["resumed"] == 1
    # finished: the next search starts from the call's own start
    planner.replan(starts[2], Deadline(1.0))
    assert inner.starts[-1] == tuple(starts[2].start_km)
    # a search that never finishes is resumed for as long as the call's start stays within
    # REANCHOR_KM of the route it has built so far (here its start alone), then begun afresh
    never = _SlowSearch(lambda p: None, calls=99)
    planner = RefinedPlanner(never)
    for q in starts[:3] + starts[:3] + starts[:3]:  # 0, 0.2 and 0.4 km from its start
        planner.replan(q, Deadline(1.0))
    assert never.starts == [tuple(starts[0].start_km)] * 9
    planner.replan(starts[3], Deadline(1.0))  # 0.6 km
    assert never.starts[-1] == tuple(starts[3].start_km)
    # the route so far, not the search's start: 3 km along it (and 0.3 km off) is near it
    along = _SlowSearch(lambda p: None, calls=99, so_far=[np.array([4.0, 0.0, 0.0])])
    planner = RefinedPlanner(along)
    planner.replan(starts[0], Deadline(1.0))
    ahead = starts[0].moved_to(starts[0].start_km + np.array([3.0, 0.3, 0.0]),
                               starts[0].start_course_rad)
    planner.replan(ahead, Deadline(1.0))
    assert along.starts == [tuple(starts[0].start_km)] * 2
    off = starts[0].moved_to(starts[0].start_km + np.array([3.0, 0.7, 0.0]),
                             starts[0].start_course_rad)
    planner.replan(off, Deadline(1.0))
    assert along.starts[-1] == tuple(off.start_km)
    # a planner whose search does not go on from its old start (SAS, D*) is asked from each
    # call's own start
    memoryless = _SlowSearch(lambda p: None, calls=99)
    memoryless.resumes_from_start = False
    planner = RefinedPlanner(memoryless)
    for q in starts[:3]:
        planner.replan(q, Deadline(1.0))
    assert memoryless.starts == [tuple(q.start_km) for q in starts[:3]]
    # a new picture is a new search
    planner = RefinedPlanner(_SlowSearch(lambda p: None, calls=99))
    planner.replan(starts[0], Deadline(1.0))
    planner.replan(starts[1].moved_to(starts[1].start_km, starts[1].start_course_rad,
                                      picture_id=7), Deadline(1.0))
    assert planner.inner.starts[-1] == tuple(starts[1].start_km)


@pytest.mark.parametrize("course_deg", [0.0, 40.0, -70.0])
def test_incremental_edge_prices_match_a_fresh_pricing(scen1, course_deg):
    # The refinement re-prices only the edges a move touches: after every accepted move or
    # drop the kept per-edge figures must equal pricing the whole route again.
    from stealth_onboard.planning.refine import _Route

    problem = _problem(scen1, [(8.0, 13.0), (15.0, 7.0)])
    problem = problem.moved_to(problem.start_km, math.radians(course_deg))
    wp = _line(problem.start_km, problem.goal_km, 7)
    wp[2:6, 1] += [0.6, -0.5, 0.4, -0.3]
    route = _Route(problem, wp, RefineParams())
    changes = 0
    for step in (0.4, 0.2):
        i = 1
        while i < len(route.wp) - 1:
            done = route.improve(i, step, drop=True)
            changes += bool(done)
            cost, peak = route._price_all()
            np.testing.assert_allclose(route.cost, cost, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(route.peak, peak, rtol=1e-9, atol=1e-9)
            if done != "dropped":
                i += 1
    assert changes >= 3


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(4.0, 20.0), st.floats(4.0, 16.0)), min_size=1, max_size=3),
       st.floats(-3.0, 3.0), st.lists(st.floats(-2.0, 2.0), min_size=5, max_size=5))
def test_kept_edge_prices_never_drift_on_random_routes(radars, course, bumps):
    from stealth_onboard.planning.refine import _Route

    problem = _problem(_SCEN1, radars).moved_to(np.array([2.0, 10.0, 1.0]), course)
    wp = _line(problem.start_km, problem.goal_km, 6)
    wp[1:6, 1] += np.asarray(bumps)
    route = _Route(problem, wp, RefineParams())
    for step in (0.8, 0.4, 0.1):
        i = 1
        while i < len(route.wp) - 1:
            before = route.objective()
            done = route.improve(i, step, drop=True)
            cost, peak = route._price_all()
            np.testing.assert_allclose(route.cost, cost, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(route.peak, peak, rtol=1e-9, atol=1e-9)
            assert route.objective() <= before + 1e-9
            if done != "dropped":
                i += 1


def test_a_search_too_long_for_one_budget_finishes_over_as_many_calls_as_it_needs():
    # A slow machine: scenario 3's first trial needs ~10 budgets of 200 000 P_Net units. The
    # vehicle waits near the start (0.04 km further on each call, within REANCHOR_KM), so the
    # improved A*'s trial goes on from its own start every call until it reaches the goal
    # (restarted after a fixed few calls, as before, it never did).
    from stealth_onboard.planning.improved_astar import ImprovedAStar
    from stealth_onboard.planning.termination import WorkBudget

    problem = problem_from_scenario(load_scenario(MISSIONS / "scenario3.yaml"))
    course = problem.start_course_rad
    ahead = np.array([math.cos(course), math.sin(course), 0.0])
    planner = RefinedPlanner(ImprovedAStar())
    statuses = []
    for k in range(16):
        q = problem.moved_to(problem.start_km + 0.04 * k * ahead, course)
        result = planner.replan(q, WorkBudget(200_000))
        statuses.append(result.status)
        if result.status is PlannerStatus.EXACT:
            break
    assert statuses[-1] is PlannerStatus.EXACT and len(statuses) > 5
    assert result.stats["refine"]["start"] == "planner"
    assert result.stats["refine"]["resumed"] == len(statuses) - 1
    np.testing.assert_allclose(result.waypoints_km[0], q.start_km)
    assert not check_route(result.waypoints_km, q.limits, q.region,
                           start_course_rad=q.start_course_rad)
