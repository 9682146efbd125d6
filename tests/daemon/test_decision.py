"""should_upload / assess: complete, flyable candidates only; swap when the flown mission is
unsafe under the new picture, or the candidate is clearly safer, or clearly cheaper at no more
risk."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stealth_onboard.daemon.config import DecisionConfig
from stealth_onboard.daemon.decision import (
    Accepted,
    Assessment,
    Reason,
    _from_vehicle,
    assess,
    held,
    route_deviation_km,
    route_peak_p_net,
    should_upload,
    unsafe_unanswered,
    waits_for_search,
)
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.cost import route_cost
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import Region

REGION = Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0))
START, GOAL = (5.0, 5.0, 2.0), (20.0, 20.0, 2.0)
DIRECT = [START, GOAL]  # over the radar
DETOUR = [START, (15.0, 5.0, 2.0), (20.0, 10.0, 2.0), GOAL]  # 45 deg turns, 7+ km from it
# P_t = 0.5 at 4 km against 1 m^2: overhead at 2 km it sees us, at 7 km hardly.
RADAR = RadarSite("R", 12.0, 12.0, 0.0, 1.5, 1.0 / 4000.0**4)


def problem(radars=(RADAR,)) -> PlanningProblem:
    net = NettedRadar(tuple(radars), ConstantRcs(1.0), scans=3)
    return PlanningProblem(start_km=np.array(START), start_course_rad=math.pi / 4,
                           goal_km=np.array(GOAL), limits=VehicleLimits(), region=REGION,
                           net=net, active=np.ones(len(radars), bool), picture_id=3)


def cand(p, wp, status=PlannerStatus.EXACT):
    return make_result(p, "stand-in", status, wp)


def test_peak_p_net_along_routes():
    p = problem()
    assert route_peak_p_net(p, DIRECT) > 0.9
    assert route_peak_p_net(p, DETOUR) < 0.4
    assert route_peak_p_net(problem(radars=()), DIRECT) == 0.0
    assert route_peak_p_net(p, [START]) == 0.0


def test_incomplete_candidate_never_uploaded():
    p = problem()
    assert should_upload(None, cand(p, DETOUR, PlannerStatus.APPROXIMATE), p) == \
        (False, Reason.NOT_COMPLETE)
    assert should_upload(DIRECT, cand(p, [START], PlannerStatus.INFEASIBLE), p)[1] \
        is Reason.NOT_COMPLETE


def test_bad_candidate_routes():
    p = problem()
    nan = cand(p, DETOUR)
    nan.waypoints_km = np.array([START, (math.nan, 5.0, 2.0), GOAL])
    assert should_upload(None, nan, p) == (False, Reason.BAD_ROUTE)
    assert should_upload(None, cand(p, DETOUR[1:]), p) == (False, Reason.BAD_ROUTE)
    assert should_upload(None, cand(p, [START, (15.0, 5.0, 2.0)]), p) == \
        (False, Reason.NOT_AT_GOAL)


def test_candidate_breaking_limits_or_region_rejected():
    p = problem()
    sharp = [START, (20.0, 5.0, 2.0), GOAL]  # 90 deg at (20, 5): eq. 3 (phi_max 60)
    a = assess(None, cand(p, sharp), p)
    assert (a.upload, a.reason) == (False, Reason.LIMITS) and "heading change" in a.detail
    outside = [START, (15.0, 5.0, 2.0), (20.0, 10.0, 3.5), GOAL]  # above the region
    a = assess(None, cand(p, outside), p)
    assert a.reason is Reason.LIMITS and "region" in a.detail
    steep = [START, (5.3, 5.3, 3.0), GOAL]  # 1 km up over 0.42 km: 67 deg (eq. 4: 60)
    a = assess(None, cand(p, steep), p)
    assert a.reason is Reason.LIMITS and "pitch" in a.detail


def test_no_current_mission_uploads_a_valid_candidate():
    p = problem()
    a = assess(None, cand(p, DETOUR), p)
    assert (a.upload, a.reason) == (True, Reason.NO_CURRENT_MISSION)
    assert a.candidate_peak_p_net < 0.4 and math.isfinite(a.candidate_cost)
    assert should_upload(np.zeros((0, 3)), cand(p, DETOUR), p) == \
        (True, Reason.NO_CURRENT_MISSION)


def test_current_unsafe_under_new_picture_is_replaced():
    p = problem()
    a = assess(DIRECT, cand(p, DETOUR), p)
    assert (a.upload, a.reason) == (True, Reason.CURRENT_UNSAFE)
    assert a.current_peak_p_net > 0.9 > 0.4 > a.candidate_peak_p_net
    # the remaining mission without the vehicle's position in front means the same
    assert should_upload([GOAL], cand(p, DETOUR), p) == (True, Reason.CURRENT_UNSAFE)


def test_unsafe_current_not_replaced_by_no_safer_candidate():
    p = problem()
    assert should_upload(DIRECT, cand(p, DIRECT), p) == (False, Reason.NOT_SAFER)
    # lower, but by less than unsafe_min_gain: noise, not safety
    nudged = [START, (12.3, 11.7, 2.0), GOAL]  # 0.42 km off the radar's overhead
    a = assess(DIRECT, cand(p, nudged), p)
    assert a.current_peak_p_net - 0.02 < a.candidate_peak_p_net < a.current_peak_p_net
    assert (a.upload, a.reason) == (False, Reason.NOT_SAFER)
    a = assess(DIRECT, cand(p, nudged), p, DecisionConfig(unsafe_min_gain=0.0))
    assert (a.upload, a.reason) == (True, Reason.CURRENT_UNSAFE)


def test_unsafe_candidate_does_not_replace_a_safe_mission():
    p = problem()
    cfg = DecisionConfig(unsafe_p_net=0.4, min_improvement=0.0)
    assert should_upload(DETOUR, cand(p, DIRECT), p, cfg) == (False, Reason.CANDIDATE_UNSAFE)


def test_clearly_better_margin():
    p = problem(radars=())  # no radar: cost is mostly length (27.1 km vs 21.2 km)
    a = assess(DETOUR, cand(p, DIRECT), p, DecisionConfig(min_improvement=0.1))
    assert (a.upload, a.reason) == (True, Reason.CLEARLY_BETTER)
    assert a.candidate_cost < 0.9 * a.current_cost
    # 22 % cheaper is not enough at a 30 % margin
    assert should_upload(DETOUR, cand(p, DIRECT), p, DecisionConfig(min_improvement=0.3)) \
        == (False, Reason.NOT_BETTER_ENOUGH)
    # the same route again is never "better"
    assert should_upload(DIRECT, cand(p, DIRECT), p) == (False, Reason.NOT_BETTER_ENOUGH)
    assert should_upload(DIRECT, cand(p, DETOUR), p) == (False, Reason.NOT_BETTER_ENOUGH)


def test_figures_reported():
    p = problem()
    a = assess(DETOUR, cand(p, DETOUR), p)
    assert a.current_cost == pytest.approx(a.candidate_cost)
    assert a.current_peak_p_net == pytest.approx(a.candidate_peak_p_net)


# a route further out than DETOUR (45 deg turns, flyable from START's course)
WIDE = [START, (17.0, 3.0, 2.0), (23.5, 8.5, 2.0), (23.5, 16.0, 2.0), GOAL]


def test_clearly_safer_candidate_replaces_a_safe_mission_whatever_it_costs():
    # P_t = 0.5 at 5.3 km: DETOUR peaks at 0.34 (safe, below 0.4), WIDE at 0.18
    p = problem((RadarSite("R", 12.0, 12.0, 0.0, 1.5, 1.0 / 5300.0**4),))
    cost_never_enough = DecisionConfig(min_improvement=0.99)
    a = assess(DETOUR, cand(p, WIDE), p, cost_never_enough)
    assert (a.upload, a.reason) == (True, Reason.CLEARLY_SAFER)
    assert 0.4 > a.current_peak_p_net > a.candidate_peak_p_net + 0.1
    # a gain smaller than min_peak_gain is not a reason
    gain = a.current_peak_p_net - a.candidate_peak_p_net
    a = assess(DETOUR, cand(p, WIDE), p, DecisionConfig(min_improvement=0.99,
                                                        min_peak_gain=gain + 0.01))
    assert (a.upload, a.reason) == (False, Reason.NOT_BETTER_ENOUGH)
    # and the other way round nothing is gained
    assert should_upload(WIDE, cand(p, DETOUR), p)[0] is False


def test_cheaper_but_riskier_candidate_is_not_uploaded():
    # a small radar beside the direct line: DIRECT is 17 % cheaper but peaks at 0.05, DETOUR 0
    p = problem((RadarSite("R", 10.0, 13.0, 0.0, 1.5, 1.0 / 1500.0**4),))
    a = assess(DETOUR, cand(p, DIRECT), p)
    assert (a.upload, a.reason) == (False, Reason.RISKIER)
    assert a.candidate_cost < 0.9 * a.current_cost
    assert a.candidate_peak_p_net > a.current_peak_p_net


def _said(reason, current_peak=0.3, candidate_peak=0.2, current_cost=50.0, candidate_cost=40.0):
    return Assessment(True, reason, "", current_peak, candidate_peak, current_cost,
                      candidate_cost)


def test_hysteresis_only_for_the_picture_the_mission_was_chosen_for():
    acc = Accepted(picture_id=7, peak_p_net=0.25, cost=45.0)
    a = _said(Reason.CLEARLY_SAFER, current_peak=0.37, candidate_peak=0.26)
    assert held(a, acc, 7)  # the same route re-judged from elsewhere: no swap
    assert not held(a, acc, 8)  # a new picture always allows it
    assert not held(a, None, 7)  # nothing accepted yet
    assert not held(dataclasses.replace(a, upload=False), acc, 7)  # nothing to hold


def test_an_unsafe_mission_yields_to_a_real_gain_short_of_min_peak_gain():
    # scenario 2, seed 2 (noise 100 m), after T7: accepted at 0.472 (unsafe), re-judged 0.473,
    # a 0.416 candidate was held for not being min_peak_gain below 0.472, and the vehicle flew
    # the 0.472 route at 0.541. A gain of unsafe_min_gain on the accepted figure is a swap.
    cfg = DecisionConfig(min_peak_gain=0.1, unsafe_min_gain=0.02, hold_slack_p_net=0.15)
    acc = Accepted(picture_id=7, peak_p_net=0.472, cost=40.0)
    assert not held(_said(Reason.CURRENT_UNSAFE, current_peak=0.473, candidate_peak=0.416),
                    acc, 7, cfg)
    # within unsafe_min_gain of the accepted peak: the same mission judged again, held
    assert held(_said(Reason.CURRENT_UNSAFE, current_peak=0.473, candidate_peak=0.455), acc, 7,
                cfg)
    # the bar is the configured gain
    assert held(_said(Reason.CURRENT_UNSAFE, current_peak=0.473, candidate_peak=0.416), acc, 7,
                dataclasses.replace(cfg, unsafe_min_gain=0.06))


def test_hysteresis_thresholds_are_the_decision_config():
    cfg = DecisionConfig(min_peak_gain=0.1, min_improvement=0.1, hold_slack_p_net=0.15,
                         unsafe_min_gain=0.02)
    acc = Accepted(picture_id=1, peak_p_net=0.25, cost=50.0)
    # unsafe: only when grown by more than the slack since it was accepted
    assert held(_said(Reason.CURRENT_UNSAFE, current_peak=0.40, candidate_peak=0.24), acc, 1,
                cfg)
    assert not held(_said(Reason.CURRENT_UNSAFE, current_peak=0.41, candidate_peak=0.24), acc,
                    1, cfg)
    # ... or when the candidate is unsafe_min_gain below what was accepted
    assert not held(_said(Reason.CURRENT_UNSAFE, current_peak=0.40, candidate_peak=0.22), acc,
                    1, cfg)
    # clearly safer: below the accepted peak by the gain as well
    assert held(_said(Reason.CLEARLY_SAFER, candidate_peak=0.16), acc, 1, cfg)
    assert not held(_said(Reason.CLEARLY_SAFER, candidate_peak=0.14), acc, 1, cfg)
    # clearly better: cheaper than the accepted cost by the margin, at no higher peak
    assert held(_said(Reason.CLEARLY_BETTER, candidate_cost=46.0, candidate_peak=0.2), acc, 1,
                cfg)
    assert held(_said(Reason.CLEARLY_BETTER, candidate_cost=40.0, candidate_peak=0.3), acc, 1,
                cfg)
    assert not held(_said(Reason.CLEARLY_BETTER, candidate_cost=40.0, candidate_peak=0.2), acc,
                    1, cfg)
    # the first mission is never held
    assert not held(_said(Reason.NO_CURRENT_MISSION), acc, 1, cfg)


def test_flown_mission_is_judged_from_the_vehicles_foot_point_on_its_leg():
    p = problem()
    # the vehicle 120 m left of DETOUR's first leg (START -> (15, 5)), course along it
    on = p.moved_to(np.array([8.0, 5.12, 2.0]), 0.02)
    a = assess(DETOUR[1:], cand(on, [on.start_km, *DETOUR[1:]]), on, leg_start_km=START)
    foot = p.moved_to(np.array([8.0, 5.0, 2.0]), 0.0)
    expected = route_cost(foot, [foot.start_km, *DETOUR[1:]])
    assert a.current_cost == pytest.approx(expected)
    # not on the leg: 1 km off, or at a right angle to it -> from the vehicle, as before
    for off in (p.moved_to(np.array([8.0, 6.0, 2.0]), 0.0),
                p.moved_to(np.array([8.0, 5.12, 2.0]), math.pi / 2)):
        judged, route, *_ = _from_vehicle(off, DETOUR[1:], START, 0.3)
        assert judged is off
        np.testing.assert_allclose(route, [off.start_km, *DETOUR[1:]])
    # unknown leg start, or on_route_km = 0: from the vehicle
    a = assess(DETOUR[1:], cand(on, [on.start_km, *DETOUR[1:]]), on)
    assert a.current_cost == pytest.approx(a.candidate_cost)
    a = assess(DETOUR[1:], cand(on, [on.start_km, *DETOUR[1:]]), on,
               DecisionConfig(on_route_km=0.0), leg_start_km=START)
    assert a.current_cost == pytest.approx(a.candidate_cost)


def test_the_turn_ahead_is_judged_with_the_lead_of_the_whole_leg():
    # a radar just outside DETOUR's first corner (15, 5): the sharper the turn there, the
    # closer the track passes it. 1 km short of the corner, what is left of the leg is too
    # short for the turn's lead (0.81 km at the 45 deg bank limit), but the autopilot took
    # the lead from the whole leg (sim/guidance.py): the mission is judged the same as when
    # it was accepted at START, not as a sharper turn from the foot point
    p = problem((RadarSite("C", 16.5, 3.5, 0.0, 1.5, 1.0 / 2500.0**4),))
    accepted = route_peak_p_net(p.moved_to(np.array(START), 0.0), DETOUR)
    on = p.moved_to(np.array([14.0, 5.0, 2.0]), 0.0)
    flown = _from_vehicle(on, DETOUR[1:], START, 0.3)
    assert flown.on_leg and flown.flown_km == pytest.approx(9.0)
    assert flown.peak_p_net(10.0) == pytest.approx(accepted, abs=1e-9)
    assert route_peak_p_net(flown.problem, flown.route) > accepted + 0.01  # from the foot
    # what is behind the vehicle does not count: leaving the radar, the peak is at the start
    away = p.moved_to(np.array([16.5, 5.0, 2.0]), 0.0)
    leg = [away.start_km, (24.0, 5.0, 2.0)]
    assert route_peak_p_net(away, leg, flown_km=3.0) < route_peak_p_net(away, leg) - 0.1


def test_route_deviation():
    a = [(0.0, 0.0, 2.0), (10.0, 0.0, 2.0)]
    assert route_deviation_km(a, a) == pytest.approx(0.0, abs=1e-12)
    assert route_deviation_km(a, [(0.0, 0.5, 2.0), (10.0, 0.5, 3.0)]) == pytest.approx(0.5)
    # a dog-leg 2 km out, in either order; altitude is not counted
    dog = [(0.0, 0.0, 2.0), (5.0, 2.0, 1.0), (10.0, 0.0, 2.0)]
    assert route_deviation_km(a, dog) == pytest.approx(2.0)
    assert route_deviation_km(dog, a) == pytest.approx(2.0)
    # extra waypoints on the same line are the same route
    assert route_deviation_km(a, [(0.0, 0.0, 2.0), (4.0, 0.0, 2.0), (10.0, 0.0, 2.0)]) \
        == pytest.approx(0.0, abs=1e-12)


def test_new_picture_adopts_a_no_worse_different_route_once():
    p = problem(radars=())  # nothing to see: equal peaks, and DIRECT is the cheaper route
    cfg = DecisionConfig(min_improvement=0.99)  # cost alone is never enough here
    a = assess(DETOUR, cand(p, DIRECT), p, cfg, new_picture=True)
    assert (a.upload, a.reason) == (True, Reason.NEW_PICTURE)
    # the same picture as the flown mission's: kept
    assert should_upload(DETOUR, cand(p, DIRECT), p, cfg)[1] is Reason.NOT_BETTER_ENOUGH
    # switched off
    off = DecisionConfig(min_improvement=0.99, adopt_new_picture=False)
    assert assess(DETOUR, cand(p, DIRECT), p, off, new_picture=True).upload is False
    # the same route (within on_route_km) is not a new route
    assert assess(DIRECT, cand(p, DIRECT), p, cfg, new_picture=True).upload is False
    # worse in cost: kept
    assert assess(DIRECT, cand(p, DETOUR), p, cfg, new_picture=True).upload is False
    # worse in peak: kept, however cheap
    risky = problem((RadarSite("R", 10.0, 13.0, 0.0, 1.5, 1.0 / 1500.0**4),))
    a = assess(DETOUR, cand(risky, DIRECT), risky, cfg, new_picture=True)
    assert a.upload is False and a.candidate_peak_p_net > a.current_peak_p_net
    # safer but longer: adopted when the peak it saves is worth more than the extra cost at
    # peak_rate (cost units per unit of peak), else kept
    # planner.weights.peak_rate, the one route trade-off (the problem's weights)
    for w, upload in ((20.0, False), (1000.0, True)):
        at_w = dataclasses.replace(risky, weights=dataclasses.replace(risky.weights, peak_rate=w))
        a = assess(DIRECT, cand(at_w, DETOUR), at_w, cfg, new_picture=True)
        assert a.candidate_peak_p_net < a.current_peak_p_net - 0.05
        assert a.candidate_cost > a.current_cost + 4.0
        assert (a.upload, a.reason is Reason.NEW_PICTURE) == (upload, upload)


def test_new_radars_are_answered_once_by_the_candidate_or_the_flown_route():
    """Rule 4: new radars while the flown mission is safe and rules 1-3 keep it."""
    p = problem(radars=())
    cfg = DecisionConfig(min_improvement=0.99)
    # the same route, planned with the new radars: kept by rule 3, uploaded by rule 4
    assert assess(DETOUR, cand(p, DETOUR), p, cfg, new_picture=True).upload is False
    a = assess(DETOUR, cand(p, DETOUR), p, cfg, new_picture=True, new_threats=True)
    assert (a.upload, a.reason, a.route_km) == (True, Reason.NEW_THREATS, None)
    assert a.uploaded_peak_p_net == a.candidate_peak_p_net
    # a riskier candidate: the flown route is re-sent from the vehicle on, with its figures
    risky = problem((RadarSite("R", 10.0, 13.0, 0.0, 1.5, 1.0 / 1500.0**4),))
    for flown in (DETOUR, DETOUR[1:]):
        a = assess(flown, cand(risky, DIRECT), risky, cfg, new_picture=True,
                   new_threats=True)
        assert (a.upload, a.reason) == (True, Reason.NEW_THREATS_FLOWN), a
        np.testing.assert_allclose(a.route_km, DETOUR)
        assert a.candidate_peak_p_net > a.current_peak_p_net
        assert (a.uploaded_peak_p_net, a.uploaded_cost) == (a.current_peak_p_net,
                                                            a.current_cost)
    # switched off: kept
    off = dataclasses.replace(cfg, answer_new_threats=False)
    assert assess(DETOUR, cand(risky, DIRECT), risky, off, new_picture=True,
                  new_threats=True).upload is False
    # an unsafe flown mission is never re-sent (rule 3 goes on looking for a safer route)
    a = assess(DIRECT, cand(problem(), DIRECT), problem(), cfg, new_picture=True,
               new_threats=True)
    assert (a.upload, a.reason) == (False, Reason.NOT_SAFER)
    # nor a flown route the vehicle cannot join from where it is: its next waypoint lies
    # 90 deg off the vehicle's course (eq. 3: 60 deg)
    aside = [(5.3, 4.7, 2.0), *DETOUR[1:]]
    a = assess(aside, cand(risky, DIRECT), risky, cfg, new_picture=True, new_threats=True)
    assert a.upload is False and a.route_km is None, a
    assert a.candidate_peak_p_net > a.current_peak_p_net  # (so the flown route was tried)


def test_an_unsafe_interim_answer_waits_for_the_search():
    p = problem()
    risky = [START, (8.0, 15.0, 2.0), GOAL]  # near the radar: unsafe (0.6), lower than DIRECT
    c = cand(p, risky)
    a = assess(DIRECT, c, p)
    assert (a.upload, a.reason) == (True, Reason.CURRENT_UNSAFE)
    assert a.candidate_peak_p_net > DecisionConfig().unsafe_p_net
    assert not waits_for_search(a, c)  # a finished search's answer: uploaded
    c.interim = True
    assert waits_for_search(a, c)
    assert not waits_for_search(a, c, DecisionConfig(wait_for_search=False))
    safe = cand(p, DETOUR)
    safe.interim = True  # a safe interim answer is taken at once
    assert not waits_for_search(assess(DIRECT, safe, p), safe)
    kept = dataclasses.replace(a, upload=False)
    assert not waits_for_search(kept, c)  # nothing to wait with


def test_prediction_past_the_current_waypoint_is_judged_on_the_next_leg():
    p = problem()
    # DETOUR's first leg ends at (15, 5); predicted 1 km past it on the next leg (45 deg)
    nxt = np.array([15.0, 5.0, 2.0]) + np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    ahead = p.moved_to(nxt, math.pi / 4)
    judged, route, *_ = _from_vehicle(ahead, DETOUR[1:], START, 0.3)
    np.testing.assert_allclose(route[0], nxt, atol=1e-9)  # the foot point, on the 2nd leg
    np.testing.assert_allclose(route[1:], DETOUR[2:])  # (15, 5) is not flown back to
    assert judged.start_course_rad == pytest.approx(math.pi / 4)


def test_an_unsafe_flown_mission_without_a_better_candidate_asks_for_an_early_cycle():
    p = problem()
    # flown DIRECT (over the radar, unsafe); a candidate as bad as it is: not safer -> again
    a = assess(DIRECT, cand(p, DIRECT), p)
    assert (a.upload, a.reason) == (False, Reason.NOT_SAFER)
    assert unsafe_unanswered(a)
    # the safe DETOUR replaces it: answered
    a = assess(DIRECT, cand(p, DETOUR), p)
    assert a.upload and not unsafe_unanswered(a)
    # a safe flown mission kept: nothing urgent
    a = assess(DETOUR, cand(p, DIRECT), p)
    assert not a.upload and not unsafe_unanswered(a)
    # a candidate refused before the figures (breaks limits): current peak unknown, not urgent
    a = assess(DIRECT, cand(p, [START, (5.0, 5.5, 2.0), GOAL]), p)
    assert a.reason is Reason.LIMITS and not unsafe_unanswered(a)
    # the threshold is the configured one
    a = assess(DIRECT, cand(p, DIRECT), p)
    assert not unsafe_unanswered(a, DecisionConfig(unsafe_p_net=1.0))  # P_net <= 1


def test_settling_judges_a_fresh_mission_by_its_accepted_figures_until_the_vehicle_joins_it():
    p = problem()
    acc = Accepted(picture_id=0, peak_p_net=0.123, cost=45.6)
    # 1 km off DETOUR's first leg, turning onto it: judged by what it was accepted with
    off = p.moved_to(np.array([8.0, 6.0, 2.0]), 0.0)
    a = assess(DETOUR[1:], cand(off, [off.start_km, *DETOUR[1:]]), off, leg_start_km=START,
               settling=acc)
    assert a.reason is not Reason.LIMITS
    assert (a.current_peak_p_net, a.current_cost) == (0.123, 45.6)
    plain = assess(DETOUR[1:], cand(off, [off.start_km, *DETOUR[1:]]), off, leg_start_km=START)
    assert plain.current_cost != pytest.approx(45.6)
    # ... for safety only: the same route from further on is cheaper than its accepted cost
    # (the stretch flown since is in it), which must not make it "clearly better"
    assert a.candidate_cost < 0.9 * 45.6 and (a.upload, a.reason) == (False,
                                                                       Reason.NOT_BETTER_ENOUGH)
    unsafe = Accepted(picture_id=0, peak_p_net=0.45, cost=45.6)
    a = assess(DETOUR[1:], cand(off, [off.start_km, *DETOUR[1:]]), off, leg_start_km=START,
               settling=unsafe)
    assert (a.upload, a.reason) == (True, Reason.CURRENT_UNSAFE)  # judged, then held() decides
    # on the leg (its foot point found): judged from there, settling or not
    on = p.moved_to(np.array([8.0, 5.1, 2.0]), 0.0)
    a = assess(DETOUR[1:], cand(on, [on.start_km, *DETOUR[1:]]), on, leg_start_km=START,
               settling=acc)
    b = assess(DETOUR[1:], cand(on, [on.start_km, *DETOUR[1:]]), on, leg_start_km=START)
    assert a.current_peak_p_net == b.current_peak_p_net != 0.123
    assert a.current_cost == pytest.approx(b.current_cost)
