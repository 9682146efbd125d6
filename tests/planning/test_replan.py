"""fly_with_replanning / plan_original: with a stand-in planner, and the real planners."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.analysis.evaluate import evaluate_track
from stealth_onboard.analysis.flights import SPACING_KM, fly_with_replanning, plan_original
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import Scenario, Threat, Trigger, load_scenario, problem_from_scenario
from tests import _scenario1_flights as flights

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


class Detour:
    """A stand-in planner: plan() goes via a dog-leg point; replan() flies straight to the goal.

    Records every call so tests can see what it was asked.
    """

    name = "detour"

    def __init__(self, offset_km=(1.5, -1.5, 0.0), replan_status=PlannerStatus.EXACT):
        self.offset = np.asarray(offset_km, float)
        self.replan_status = replan_status
        self.calls: list[tuple[str, PlanningProblem]] = []

    def plan(self, problem, termination):
        self.calls.append(("plan", problem))
        mid = (problem.start_km + problem.goal_km) / 2 + self.offset
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, mid, problem.goal_km])

    def replan(self, problem, termination):
        self.calls.append(("replan", problem))
        if self.replan_status is PlannerStatus.EXACT:
            wp = [problem.start_km, problem.goal_km]
        else:  # stop half way
            wp = [problem.start_km, (problem.start_km + problem.goal_km) / 2]
        return make_result(problem, self.name, self.replan_status, wp)

    def reset(self):
        self.calls.clear()


@pytest.fixture(scope="module")
def sc1() -> Scenario:
    return load_scenario(MISSIONS / "scenario1.yaml")


@pytest.fixture(scope="module")
def sc2() -> Scenario:
    return load_scenario(MISSIONS / "scenario2.yaml")


def assert_continuous(track, speed_m_s):
    step = np.linalg.norm(np.diff(track.xyz_km, axis=0), axis=1)
    assert step.max() <= SPACING_KM + 1e-9
    np.testing.assert_allclose(np.diff(track.s_km), step, atol=1e-9)
    np.testing.assert_allclose(np.diff(track.t_s), step * 1000.0 / speed_m_s, atol=1e-6)
    assert np.all(np.diff(track.t_s) >= 0)
    assert np.all(np.diff(track.leg) >= 0)  # legs index the given route, in order


def test_original_plan_flies_the_route_without_replanning(sc1):
    planner = Detour()
    out = plan_original(sc1, planner)
    assert [c for c, _ in planner.calls] == ["plan"]
    assert not planner.calls[0][1].active[sc1.popup_mask].any()
    assert out.n_replans == 0 and out.replan_s == 0.0
    assert out.runtime_s == out.original_s >= 0.0
    np.testing.assert_allclose(out.route_km, planner_route(sc1, Detour()))
    assert out.reached_goal
    assert_continuous(out.track, sc1.limits.speed_m_s)
    # all_threats: the pop-up is known to the planner
    p2 = Detour()
    plan_original(sc1, p2, all_threats=True)
    assert p2.calls[0][1].active.all()


def planner_route(sc, planner):
    pr = problem_from_scenario(sc)
    return planner.plan(pr, None).waypoints_km


def test_replan_at_the_first_popup_trigger(sc1):
    planner = Detour()
    out = fly_with_replanning(sc1, planner)
    kinds = [c for c, _ in planner.calls]
    assert kinds == ["plan", "replan"]
    # where the trigger fires along the original flown track
    original = plan_original(sc1, Detour()).track
    t_trig = sc1.trigger_times(original.t_s, original.xyz_km)[sc1.popup_mask].min()
    assert len(out.replans) == 1
    rec = out.replans[0]
    assert rec.t_s == pytest.approx(t_trig)
    assert rec.activated == ("T4",)
    # the replan problem: vehicle state on the original track at that moment, new picture
    pr = planner.calls[1][1]
    assert pr.t0_s == pytest.approx(t_trig)
    assert pr.active.all() and pr.picture_id == 1
    expect = np.array([np.interp(t_trig, original.t_s, original.xyz_km[:, i]) for i in range(3)])
    np.testing.assert_allclose(pr.start_km, expect, atol=1e-6)
    np.testing.assert_allclose(rec.position_km, pr.start_km)
    # continuity of the flown track and time
    assert_continuous(out.track, sc1.limits.speed_m_s)
    k = int(np.flatnonzero(np.isclose(out.track.t_s, t_trig))[0])
    np.testing.assert_allclose(out.track.xyz_km[k], pr.start_km)
    np.testing.assert_allclose(out.track.xyz_km[:k], original.xyz_km[:k])
    # the given route: prefix waypoints, takeover point, new waypoints
    orig_route = planner_route(sc1, Detour())
    passed = orig_route[:int(original.leg[k - 1]) + 1]
    expected = np.vstack([passed, pr.start_km, sc1.goal_km])
    np.testing.assert_allclose(out.route_km, expected)
    assert rec.route_index == len(passed)
    assert out.reached_goal and out.n_replans == 1
    assert out.runtime_s == pytest.approx(out.original_s + out.replan_s)
    np.testing.assert_allclose(out.track.xyz_km[-1], sc1.goal_km, atol=1e-9)


def test_reaction_time_flies_on_with_the_popup_on_before_the_takeover(sc1):
    original = plan_original(sc1, Detour()).track
    t_trig = sc1.trigger_times(original.t_s, original.xyz_km)[sc1.popup_mask].min()
    planner = Detour()
    out = fly_with_replanning(sc1, planner, reaction_s=12.0)
    rec = out.replans[0]
    assert rec.t_s == pytest.approx(t_trig + 12.0) and rec.activated == ("T4",)
    pr = planner.calls[1][1]
    assert pr.t0_s == pytest.approx(t_trig + 12.0) and pr.active.all()
    # 12 s further along the old track (1.67 km at 500 km/h)
    expect = np.array([np.interp(t_trig + 12.0, original.t_s, original.xyz_km[:, i])
                       for i in range(3)])
    np.testing.assert_allclose(pr.start_km, expect, atol=1e-6)
    k = int(np.flatnonzero(np.isclose(out.track.t_s, t_trig + 12.0))[0])
    np.testing.assert_allclose(out.track.xyz_km[:k], original.xyz_km[:k])
    assert_continuous(out.track, sc1.limits.speed_m_s)
    assert out.reached_goal
    # the time the pop-up was on before the new route counts in the evaluation
    ev = evaluate_track(sc1, out.track)
    on = (out.track.t_s >= t_trig) & (out.track.t_s <= t_trig + 12.0)
    assert ev.p_net[on].max() > 0.0 and ev.active[on].all()
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="reaction_s"):
            fly_with_replanning(sc1, Detour(), reaction_s=bad)


def test_range_trigger_replans_at_a_track_sample(sc1):
    # only a range trigger: the replan happens at the first sample within range
    threats = tuple(t if not t.popup else Threat(t.id, t.x_km, t.y_km, t.z_km, t.c1, t.c2,
                                                  "popup", Trigger(None, 5.0))
                    for t in sc1.threats)
    sc = replace(sc1, threats=threats, _net=None)
    out = fly_with_replanning(sc, Detour())
    original = plan_original(sc, Detour()).track
    d = np.linalg.norm(original.xyz_km - [15, 10, 0], axis=1)
    first = int(np.flatnonzero(d <= 5.0)[0])
    assert out.replans[0].t_s == pytest.approx(original.t_s[first])
    np.testing.assert_allclose(out.replans[0].position_km, original.xyz_km[first])


def test_two_popups_two_replans_in_order(sc2):
    planner = Detour()
    out = fly_with_replanning(sc2, planner)
    assert [c for c, _ in planner.calls] == ["plan", "replan", "replan"]
    times = [r.t_s for r in out.replans]
    assert times == sorted(times) and len(set(times)) == 2
    assert [r.activated for r in out.replans] == [("T7",), ("T8",)]
    assert [r.picture_id for r in out.replans] == [1, 2]
    assert_continuous(out.track, sc2.limits.speed_m_s)
    # each takeover point is in the given route at its index, and on the flown track
    for r in out.replans:
        np.testing.assert_allclose(out.route_km[r.route_index], r.position_km)
        assert np.min(np.linalg.norm(out.track.xyz_km - r.position_km, axis=1)) < 1e-9
    # the second replan's trigger is evaluated on the concatenated flown track
    trig = sc2.trigger_times(out.track.t_s, out.track.xyz_km)
    assert sorted(trig[sc2.popup_mask]) == pytest.approx(times)


def test_incomplete_replan_is_recorded_and_flown(sc1):
    planner = Detour(replan_status=PlannerStatus.APPROXIMATE)
    out = fly_with_replanning(sc1, planner)
    assert out.replans[0].status is PlannerStatus.APPROXIMATE
    assert out.status is PlannerStatus.APPROXIMATE
    assert not out.reached_goal
    # flown as far as the partial route goes
    np.testing.assert_allclose(out.track.xyz_km[-1], out.route_km[-1])
    assert np.linalg.norm(out.track.xyz_km[-1] - sc1.goal_km) > sc1.goal_radius_km


class NoRoute(Detour):
    """replan(): no route from the takeover (INFEASIBLE, only the start), as a planner answers
    from a state whose every turn leaves the region."""

    def replan(self, problem, termination):
        self.calls.append(("replan", problem))
        return make_result(problem, self.name, PlannerStatus.INFEASIBLE, [problem.start_km])


def test_a_replan_with_no_route_keeps_the_route_flown(sc1):
    # the daemon keeps its mission when a plan fails; the offline flight does the same
    planner = NoRoute()
    out = fly_with_replanning(sc1, planner)
    original = plan_original(sc1, NoRoute())
    assert out.replans and all(r.status is PlannerStatus.INFEASIBLE for r in out.replans)
    assert "flies on along its route" in out.replans[0].message
    assert out.statuses[0] is PlannerStatus.EXACT and out.status is PlannerStatus.EXACT
    assert out.reached_goal and not out.violations
    np.testing.assert_allclose(out.route_km, original.route_km)
    np.testing.assert_allclose(out.track.xyz_km, original.track.xyz_km, atol=1e-9)


class SharpTurns(Detour):
    """plan(): a 90 deg corner at (25, 5) (never flown: the takeover comes first); replan():
    a 90 deg left turn off the vehicle's course at the takeover."""

    def plan(self, problem, termination):
        self.calls.append(("plan", problem))
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, [25.0, 5.0, 2.0], problem.goal_km])

    def replan(self, problem, termination):
        self.calls.append(("replan", problem))
        c = problem.start_course_rad + np.pi / 2
        side = problem.start_km + 2.0 * np.array([np.cos(c), np.sin(c), 0.0])
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, side, problem.goal_km])


def test_violations_are_those_of_the_routes_given_where_flown(sc1):
    from stealth_onboard.physics.limits import check_route, check_track

    # the original route alone breaks eq. 3 at its corner (index 1) ...
    orig = plan_original(sc1, SharpTurns())
    assert [(v.kind, v.index) for v in orig.route_violations] == [("heading_change", 1)]
    # ... which is never flown: the time trigger at 50 s comes on the first leg
    out = fly_with_replanning(sc1, SharpTurns())
    rec = out.replans[0]
    assert rec.t_s == pytest.approx(50.0) and rec.route_index == 1
    # where the original flight (its start turn from 45 deg onto the leg east, then the leg)
    # is at 50 s
    at = [np.interp(50.0, orig.track.t_s, orig.track.xyz_km[:, k]) for k in range(3)]
    np.testing.assert_allclose(rec.position_km, at, atol=1e-3)
    assert rec.position_km[1] > 5.0 and orig.track.roll_rad[0] != 0.0  # turned, not teleported
    # the replanned route breaks eq. 3 at the takeover, judged from the vehicle's course there;
    # and its first waypoint, 2 km off at 90 deg, lies inside the turn circle at the roll
    # limit (r_min 1.97 km): no turn at the limit reaches it (eq. 5)
    assert [(v.kind, v.index) for v in out.route_violations] == [("heading_change", 1),
                                                                  ("turn", 1)]
    assert "inside the turn circle" in out.route_violations[1].message
    v = out.route_violations[0]
    assert v.value == pytest.approx(90.0)
    assert "point 1 (" in v.message
    assert out.route_violations == [
        replace(w, index=1, message=w.message.replace("point 0 (", "point 1 (", 1))
        for w in check_route(out.route_km[1:], sc1.limits, sc1.region,
                             start_course_rad=rec.course_rad)]
    # and the flown track shows the kink at the takeover sample
    assert out.track_violations == check_track(out.track.xyz_km, out.track.roll_rad,
                                               sc1.limits, sc1.region)
    k = int(np.flatnonzero(np.isclose(out.track.t_s, rec.t_s))[0])
    assert any(w.kind == "heading_change" and w.index == k for w in out.track_violations)
    assert out.violations == out.route_violations + out.track_violations


def test_p_h_is_the_peak_of_evaluate_track_on_the_flown_track(sc1):
    from stealth_onboard.analysis.compare import run_one

    row = run_one(sc1, "replanning", "detour", make=lambda name: Detour())
    ev = evaluate_track(sc1, row.outcome.track)
    assert row.p_h == pytest.approx(float(ev.p_net.max()))
    assert row.distance_km == pytest.approx(row.outcome.track.length_km)


# --- the real planners --------------------------------------------------------------------


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_real_planner_replans_in_scenario1(algorithm):
    """Each registered planner flown with replanning (the flight compare's replanning row
    flies, shared with tests/test_compare.py): one replan at T4's trigger on its own original
    track, a continuous flight to the goal, no breach but D*'s turn-limit ones, and a P_h below
    the straight line's (which T4 sits across) for every planner whose flown track is its
    plan."""
    rows = flights.scenario1_rows()
    sc = flights.scenario1()
    out = rows[("replanning", algorithm)].outcome
    assert out.n_replans == 1
    assert out.replans[0].activated == ("T4",)
    original = rows[("original", algorithm)].outcome.track
    t_trig = sc.trigger_times(original.t_s, original.xyz_km)[sc.popup_mask].min()
    assert out.replans[0].t_s == pytest.approx(t_trig)
    assert_continuous(out.track, sc.limits.speed_m_s)
    np.testing.assert_allclose(out.route_km[out.replans[0].route_index],
                               out.replans[0].position_km)
    assert out.status.complete and out.reached_goal
    assert np.linalg.norm(out.track.xyz_km[-1] - sc.goal_km) <= sc.goal_radius_km + 1e-9
    if algorithm in flights.FLYABLE:
        assert out.violations == [], [v.message for v in out.violations][:3]
    else:
        assert {v.kind for v in out.violations} <= flights.DSTAR_KINDS
    p_h = evaluate_track(sc, out.track).p_h
    straight = flights.straight_line_p_h("replanning")
    if algorithm != "dstar":
        assert p_h < straight, (p_h, straight)
    if algorithm in flights.BELOW_P_C:
        assert p_h <= flights.P_C + flights.SAMPLED_PEAK_TOL, p_h
