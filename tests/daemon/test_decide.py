"""decide(situation, memory) -> (action, memory): every rule and every reason, and how the
memory carries the decision from one candidate to the next. Situations and memories are built
by hand; no sockets, threads or processes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stealth_onboard.daemon.config import DecisionConfig
from stealth_onboard.daemon.decision import (
    Accepted,
    Act,
    DecisionMemory,
    Reason,
    Situation,
    decide,
    route_peak_p_net,
)
from stealth_onboard.physics.detection import RadarSite
from stealth_onboard.planning.cost import route_cost
from stealth_onboard.planning.result import PlannerStatus
from tests.daemon.test_decision import DETOUR, DIRECT, GOAL, RADAR, START, WIDE, cand, problem

PID = 3  # the picture id of test_decision's problem()
# a radar beside the direct line: DIRECT 17 % cheaper than DETOUR but peaks at 0.05, DETOUR 0
SIDE = RadarSite("S", 10.0, 13.0, 0.0, 1.5, 1.0 / 1500.0**4)
# P_t = 0.5 at 5.3 km: DETOUR peaks at 0.34 (safe), WIDE at 0.18
FAINT = RadarSite("F", 12.0, 12.0, 0.0, 1.5, 1.0 / 5300.0**4)
# near the radar: unsafe (0.6), but lower than DIRECT (> 0.9)
RISKY = [START, (8.0, 15.0, 2.0), GOAL]
COST_NEVER = DecisionConfig(min_improvement=0.99)  # cost alone is never a reason here


def knowing(p, **kw) -> DecisionMemory:
    """A memory that knew every radar of ``p`` at the start (no pop-up)."""
    return DecisionMemory(start_radar_ids=frozenset(s.id for s in p.net.sites), **kw)


def accepted(p, peak: float, cost: float, picture_id: int = PID) -> Accepted:
    """The flown mission accepted for ``picture_id`` with every radar of ``p``."""
    return Accepted(picture_id, peak, cost, frozenset(s.id for s in p.net.sites))


def situation(p, flown, candidate, status=PlannerStatus.EXACT, interim=False, **kw):
    c = cand(p, candidate, status)
    c.interim = interim
    current = None if flown is None else np.asarray(flown, dtype=float)
    return Situation(c, p, current, **kw)


# -- every reason: one situation that produces it, and the action it leads to ----------------

def _cases():
    """Reason -> (situation, memory, config). The memory knows the flown mission's radars
    unless the case is about new ones."""
    p, quiet, side, faint = problem(), problem(()), problem((SIDE,)), problem((FAINT,))
    new_side = DecisionMemory()  # SIDE came after the start: a pop-up
    return {
        Reason.NO_CURRENT_MISSION: (situation(p, None, DETOUR), knowing(p), None),
        Reason.CURRENT_UNSAFE: (situation(p, DIRECT, DETOUR), knowing(p), None),
        Reason.CLEARLY_SAFER: (situation(faint, DETOUR, WIDE), knowing(faint), COST_NEVER),
        Reason.CLEARLY_BETTER: (situation(quiet, DETOUR, DIRECT), knowing(quiet),
                                DecisionConfig(min_improvement=0.1)),
        Reason.NEW_PICTURE: (situation(quiet, DETOUR, DIRECT), knowing(quiet), COST_NEVER),
        Reason.NEW_THREATS: (situation(side, DETOUR, DETOUR), new_side, COST_NEVER),
        Reason.NEW_THREATS_FLOWN: (situation(side, DETOUR, DIRECT), new_side, COST_NEVER),
        Reason.NOT_COMPLETE: (situation(p, DETOUR, DETOUR, PlannerStatus.APPROXIMATE),
                              knowing(p), None),
        Reason.BAD_ROUTE: (situation(p, None, DETOUR[1:]), knowing(p), None),
        Reason.NOT_AT_GOAL: (situation(p, None, [START, (15.0, 5.0, 2.0)]), knowing(p), None),
        Reason.LIMITS: (situation(p, None, [START, (20.0, 5.0, 2.0), GOAL]), knowing(p), None),
        Reason.CANDIDATE_UNSAFE: (situation(p, DETOUR, DIRECT), knowing(p),
                                  DecisionConfig(min_improvement=0.0)),
        Reason.NOT_SAFER: (situation(p, DIRECT, DIRECT), knowing(p), None),
        Reason.RISKIER: (situation(side, DETOUR, DIRECT), knowing(side), None),
        Reason.NOT_BETTER_ENOUGH: (situation(p, DETOUR, DETOUR), knowing(p), None),
    }


# written out by hand, not derived from the module: (action, counted as kept out)
EXPECTED = {
    Reason.NO_CURRENT_MISSION: (Act.UPLOAD, False),
    Reason.CURRENT_UNSAFE: (Act.UPLOAD, False),
    Reason.CLEARLY_SAFER: (Act.UPLOAD, False),
    Reason.CLEARLY_BETTER: (Act.UPLOAD, False),
    Reason.NEW_PICTURE: (Act.UPLOAD, False),
    Reason.NEW_THREATS: (Act.UPLOAD, False),
    Reason.NEW_THREATS_FLOWN: (Act.UPLOAD, False),
    Reason.NOT_COMPLETE: (Act.KEEP, False),
    Reason.BAD_ROUTE: (Act.KEEP, True),
    Reason.NOT_AT_GOAL: (Act.KEEP, True),
    Reason.LIMITS: (Act.KEEP, True),
    Reason.CANDIDATE_UNSAFE: (Act.KEEP, True),
    Reason.NOT_SAFER: (Act.KEEP, False),
    Reason.RISKIER: (Act.KEEP, False),
    Reason.NOT_BETTER_ENOUGH: (Act.KEEP, False),
}


@pytest.mark.parametrize("reason", list(Reason), ids=lambda r: r.value)
def test_every_reason_is_produced_by_decide(reason):
    """Fails for a reason added to the enum without a case here (and its expected action)."""
    cases = _cases()
    assert reason in cases and reason in EXPECTED, f"no decide() test for {reason}"
    s, memory, cfg = cases[reason]
    action, after = decide(s, memory, cfg)
    assert action.assessment.reason is reason, action.assessment
    assert (action.act, action.kept_out) == EXPECTED[reason]
    assert action.assessment.upload is (action.act is Act.UPLOAD)
    if action.act is Act.UPLOAD:
        assert action.route_km is not None and action.accepted is not None
    else:
        assert action.route_km is None and action.accepted is None
    # the memory always records the decision; what it was accepted with only on upload
    assert after.last_decision == (s.problem.picture_id, reason)
    assert after.picture_planned == s.problem.picture_id
    assert after.accepted == memory.accepted and after.swapped_s == memory.swapped_s


def test_the_table_covers_the_enum_and_nothing_else():
    assert set(_cases()) == set(Reason) == set(EXPECTED)


def test_each_upload_rule_keeps_its_margin_through_decide():
    """A near miss of each uploading rule keeps the flown mission."""
    p, quiet, faint, side = problem(), problem(()), problem((FAINT,)), problem((SIDE,))

    def reason(s, memory, cfg=None):
        action, _ = decide(s, memory, cfg)
        return action.act, action.assessment.reason

    # unsafe: lower by less than unsafe_min_gain is noise, not safety
    nudged = [START, (12.3, 11.7, 2.0), GOAL]  # 0.42 km off the radar's overhead
    assert reason(situation(p, DIRECT, nudged), knowing(p)) == (Act.KEEP, Reason.NOT_SAFER)
    assert reason(situation(p, DIRECT, nudged), knowing(p),
                  DecisionConfig(unsafe_min_gain=0.0)) == (Act.UPLOAD, Reason.CURRENT_UNSAFE)
    # clearly safer: a gain below min_peak_gain is no reason
    gain = route_peak_p_net(faint, DETOUR) - route_peak_p_net(faint, WIDE)
    # (for the picture the flown mission was chosen for: a new one would adopt WIDE)
    assert reason(situation(faint, DETOUR, WIDE), knowing(faint, accepted=accepted(
        faint, 1.0, 999.0)), DecisionConfig(min_improvement=0.99, min_peak_gain=gain + 0.01)) \
        == (Act.KEEP, Reason.NOT_BETTER_ENOUGH)
    # clearly better: 22 % cheaper is not enough at a 30 % margin
    assert reason(situation(quiet, DETOUR, DIRECT), knowing(quiet, accepted=accepted(
        quiet, 0.0, 99.0)), DecisionConfig(min_improvement=0.3)) \
        == (Act.KEEP, Reason.NOT_BETTER_ENOUGH)
    # new picture: the same route is not a new route; a costlier one is worse
    assert reason(situation(quiet, DIRECT, DIRECT), knowing(quiet), COST_NEVER)[0] is Act.KEEP
    assert reason(situation(quiet, DIRECT, DETOUR), knowing(quiet), COST_NEVER)[0] is Act.KEEP
    # new radars: an unsafe flown mission is not re-sent; nor one the vehicle cannot join
    # from where it is (its next waypoint 90 deg off the vehicle's course, eq. 3: 60 deg)
    assert reason(situation(p, DIRECT, DIRECT), DecisionMemory(), COST_NEVER) \
        == (Act.KEEP, Reason.NOT_SAFER)
    aside = [(5.3, 4.7, 2.0), *DETOUR[1:]]
    assert reason(situation(side, aside, DIRECT), DecisionMemory(), COST_NEVER) \
        == (Act.KEEP, Reason.NOT_BETTER_ENOUGH)  # joinable (DETOUR): NEW_THREATS_FLOWN
    # no current mission: an empty one is none
    assert reason(situation(p, np.zeros((0, 3)), DETOUR), knowing(p)) \
        == (Act.UPLOAD, Reason.NO_CURRENT_MISSION)


# -- what is uploaded, and what the memory keeps of it ----------------------------------------

def test_an_upload_sends_the_candidate_and_is_remembered_once_on_the_vehicle():
    p = problem()
    s = situation(p, DIRECT, DETOUR, now_s=100.0)
    action, mem = decide(s, knowing(p))
    assert (action.act, action.assessment.reason) == (Act.UPLOAD, Reason.CURRENT_UNSAFE)
    np.testing.assert_allclose(action.route_km, DETOUR)
    a = action.assessment
    assert action.accepted == Accepted(PID, a.candidate_peak_p_net, a.candidate_cost,
                                       frozenset({"R"}))
    # not yet on the vehicle: the unsafe flown mission is still unanswered (a closed swap
    # window or a failed upload leaves it so), and nothing is accepted
    assert mem.unsafe_unanswered and mem.accepted is None and mem.swapped_s is None
    done = mem.uploaded(action, 101.5)
    assert done.accepted == action.accepted and done.swapped_s == 101.5
    assert not done.unsafe_unanswered
    assert done.start_radar_ids == mem.start_radar_ids
    # a safe flown mission replaced: nothing was unanswered
    quiet = problem(())
    action, mem = decide(situation(quiet, DETOUR, DIRECT), knowing(quiet),
                         DecisionConfig(min_improvement=0.1))
    assert action.act is Act.UPLOAD and not mem.unsafe_unanswered


def test_the_flown_route_resent_for_new_radars_is_accepted_with_its_own_figures():
    side = problem((SIDE,))
    action, _ = decide(situation(side, DETOUR, DIRECT), DecisionMemory(), COST_NEVER)
    a = action.assessment
    assert (action.act, a.reason) == (Act.UPLOAD, Reason.NEW_THREATS_FLOWN)
    np.testing.assert_allclose(action.route_km, DETOUR)  # not the candidate DIRECT
    assert action.accepted == Accepted(PID, a.current_peak_p_net, a.current_cost,
                                       frozenset({"S"}))
    assert a.candidate_peak_p_net > a.current_peak_p_net


def test_decide_is_pure():
    p = problem()
    s, memory = situation(p, DIRECT, DETOUR, now_s=5.0), knowing(p)
    before = (s.candidate.waypoints_km.copy(), s.current_km.copy())
    first = decide(s, memory)
    assert decide(s, memory) == first  # same inputs, same action and memory
    assert memory == knowing(p)  # the memory given is a value, never changed
    np.testing.assert_array_equal(s.candidate.waypoints_km, before[0])
    np.testing.assert_array_equal(s.current_km, before[1])
    with pytest.raises(dataclasses.FrozenInstanceError):
        memory.unsafe_unanswered = True


# -- hysteresis: a mission uploaded for this picture must be beaten by its accepted figures ---

def test_unsafe_hysteresis_holds_until_the_peak_has_grown_by_the_slack():
    p = problem()
    cfg = DecisionConfig(hold_slack_p_net=0.5)  # wide enough for RISKY's gain (0.4)
    flown_peak = route_peak_p_net(p, DIRECT)  # 1.0: unsafe
    candidate_peak = route_peak_p_net(p, RISKY)  # 0.6: lower, unsafe itself
    acc_peak = candidate_peak  # accepted at what the candidate offers now
    assert flown_peak <= acc_peak + cfg.hold_slack_p_net
    s = situation(p, DIRECT, RISKY)
    mem = knowing(p, accepted=accepted(p, acc_peak, 50.0))
    action, after = decide(s, mem, cfg)
    assert (action.act, action.assessment.reason) == (Act.HOLD, Reason.CURRENT_UNSAFE)
    assert action.route_km is None and after.accepted == mem.accepted
    assert not after.unsafe_unanswered  # as before the split: a held swap is not urgent
    # the peak grown by more than the slack since it was accepted: swapped
    grown = knowing(p, accepted=accepted(p, flown_peak - cfg.hold_slack_p_net - 0.01, 50.0))
    assert decide(s, grown, cfg)[0].act is Act.UPLOAD
    # a candidate min_peak_gain below the accepted peak: swapped
    assert route_peak_p_net(p, DETOUR) < acc_peak - cfg.min_peak_gain
    assert decide(situation(p, DIRECT, DETOUR), mem, cfg)[0].act is Act.UPLOAD
    # a new picture always allows the swap
    older = knowing(p, accepted=accepted(p, acc_peak, 50.0, picture_id=PID - 1))
    assert decide(s, older, cfg)[0].act is Act.UPLOAD
    # and the slack is the configured one: at the default 0.15 the same mission is swapped
    assert decide(s, mem, DecisionConfig())[0].act is Act.UPLOAD


def test_clearly_safer_and_clearly_better_are_held_against_the_accepted_figures():
    faint = problem((FAINT,))
    s = situation(faint, DETOUR, WIDE)
    wide_peak = route_peak_p_net(faint, WIDE)
    # accepted at less than min_peak_gain above the candidate: held
    mem = knowing(faint, accepted=accepted(faint, wide_peak + 0.05, 99.0))
    action, _ = decide(s, mem, COST_NEVER)
    assert (action.act, action.assessment.reason) == (Act.HOLD, Reason.CLEARLY_SAFER)
    mem = knowing(faint, accepted=accepted(faint, wide_peak + 0.11, 99.0))
    assert decide(s, mem, COST_NEVER)[0].act is Act.UPLOAD
    quiet = problem(())
    cfg = DecisionConfig(min_improvement=0.1)
    s = situation(quiet, DETOUR, DIRECT)
    direct_cost = route_cost(quiet, DIRECT)
    mem = knowing(quiet, accepted=accepted(quiet, 0.0, direct_cost * 1.05))
    action, _ = decide(s, mem, cfg)
    assert (action.act, action.assessment.reason) == (Act.HOLD, Reason.CLEARLY_BETTER)
    mem = knowing(quiet, accepted=accepted(quiet, 0.0, direct_cost * 1.2))
    assert decide(s, mem, cfg)[0].act is Act.UPLOAD


# -- waiting for the search: once per picture --------------------------------------------------

def test_an_unsafe_interim_answer_is_waited_for_once_per_picture():
    p = problem()
    s = situation(p, DIRECT, RISKY, interim=True)
    action, mem = decide(s, knowing(p))
    assert (action.act, action.assessment.reason) == (Act.WAIT, Reason.CURRENT_UNSAFE)
    assert mem.waited_picture == PID and mem.unsafe_unanswered  # plan again at once
    assert action.route_km is None
    # the next answer for the same picture, interim or not, is taken
    again, mem2 = decide(s, mem)
    assert again.act is Act.UPLOAD and mem2.waited_picture == PID
    # a new picture waits once more
    p4 = p.moved_to(p.start_km, p.start_course_rad, picture_id=PID + 1)
    assert decide(situation(p4, DIRECT, RISKY, interim=True), mem2)[0].act is Act.WAIT
    # a finished search's answer, a safe interim answer, or waiting switched off: at once
    assert decide(situation(p, DIRECT, RISKY), knowing(p))[0].act is Act.UPLOAD
    assert decide(situation(p, DIRECT, DETOUR, interim=True), knowing(p))[0].act is Act.UPLOAD
    off = DecisionConfig(wait_for_search=False)
    assert decide(s, knowing(p), off)[0].act is Act.UPLOAD


# -- the memory of pictures and radars ---------------------------------------------------------

def test_a_new_picture_is_adopted_once():
    quiet = problem(())
    s = situation(quiet, DETOUR, DIRECT)
    action, mem = decide(s, knowing(quiet), COST_NEVER)
    assert (action.act, action.assessment.reason) == (Act.UPLOAD, Reason.NEW_PICTURE)
    mem = mem.uploaded(action, 0.0)
    # the vehicle now flies DIRECT; the route it left is no reason to go back
    back, _ = decide(situation(quiet, DIRECT, DETOUR), mem, COST_NEVER)
    assert (back.act, back.assessment.reason) == (Act.KEEP, Reason.NOT_BETTER_ENOUGH)
    # nor is the same candidate again, for the same picture, against the old route
    again, _ = decide(s, mem, COST_NEVER)
    assert again.act is Act.KEEP
    # a mission accepted for an older picture: the new one is adopted
    older = dataclasses.replace(mem, accepted=dataclasses.replace(mem.accepted,
                                                                   picture_id=PID - 1))
    assert decide(s, older, COST_NEVER)[0].assessment.reason is Reason.NEW_PICTURE


def test_new_radars_are_answered_once_per_set():
    side = problem((SIDE,))
    s = situation(side, DETOUR, DETOUR)
    action, mem = decide(s, DecisionMemory(), COST_NEVER)  # SIDE came after the start
    assert (action.act, action.assessment.reason) == (Act.UPLOAD, Reason.NEW_THREATS)
    assert action.accepted.radar_ids == frozenset({"S"})
    mem = mem.uploaded(action, 0.0)
    # answered: the same radars in a later picture (SIDE moved, say) are not new
    later = side.moved_to(side.start_km, side.start_course_rad, picture_id=PID + 1)
    kept, _ = decide(situation(later, DETOUR, DETOUR), mem, COST_NEVER)
    assert (kept.act, kept.assessment.reason) == (Act.KEEP, Reason.NOT_BETTER_ENOUGH)
    # radars known at the start are not new; and known with the accepted mission, the start
    # list no longer counts
    assert decide(s, knowing(side), COST_NEVER)[0].act is Act.KEEP
    stale_start = dataclasses.replace(mem, start_radar_ids=frozenset())
    assert decide(situation(later, DETOUR, DETOUR), stale_start, COST_NEVER)[0].act \
        is Act.KEEP
    # one more radar: a new set, answered again
    two = problem((SIDE, RadarSite("T", 24.0, 1.0, 0.0, 1.5, 1.0 / 1500.0**4)))
    two = two.moved_to(two.start_km, two.start_course_rad, picture_id=PID + 2)
    action, _ = decide(situation(two, DETOUR, DETOUR), mem, COST_NEVER)
    assert (action.act, action.assessment.reason) == (Act.UPLOAD, Reason.NEW_THREATS)
    assert action.accepted.radar_ids == frozenset({"S", "T"})
    # switched off: kept
    off = dataclasses.replace(COST_NEVER, answer_new_threats=False)
    assert decide(s, DecisionMemory(), off)[0].act is Act.KEEP


def test_settling_follows_the_swap_time_in_vehicle_seconds():
    p = problem()
    off = p.moved_to(np.array([8.0, 6.0, 2.0]), 0.0)  # 1 km off DETOUR's first leg, turning
    acc = accepted(p, 0.123, 45.6)
    s = dict(flown=DETOUR[1:], candidate=[off.start_km, *DETOUR[1:]],
             leg_start_km=np.array(START))
    cfg = DecisionConfig(settle_s=20.0)

    def judged(now_s, time_scale, swapped_s=100.0, memory=None):
        mem = memory or knowing(p, accepted=acc, swapped_s=swapped_s)
        action, _ = decide(situation(off, now_s=now_s, time_scale=time_scale, **s), mem, cfg)
        return action.assessment

    a = judged(110.0, 1.0)  # 10 vehicle s after the swap: by the accepted figures
    assert (a.current_peak_p_net, a.current_cost) == (0.123, 45.6)
    assert a.reason is Reason.NOT_BETTER_ENOUGH  # for safety only, though it looks cheaper
    assert a.candidate_cost < 0.9 * 45.6
    # the same 10 daemon s at x4 are 40 vehicle s: settled, judged from the vehicle
    a = judged(110.0, 4.0)
    assert a.current_cost != pytest.approx(45.6)
    assert judged(121.0, 1.0).current_cost != pytest.approx(45.6)
    # never swapped by us, or a new picture: no settling
    assert judged(110.0, 1.0, swapped_s=None).current_cost != pytest.approx(45.6)
    newer = knowing(p, accepted=accepted(p, 0.123, 45.6, picture_id=PID - 1), swapped_s=100.0)
    assert judged(110.0, 1.0, memory=newer).current_cost != pytest.approx(45.6)


# -- the flags the cycle records from ----------------------------------------------------------

def test_unsafe_unanswered_follows_each_decision():
    p = problem()
    _, mem = decide(situation(p, DIRECT, DIRECT), knowing(p))  # not safer: plan again at once
    assert mem.unsafe_unanswered
    _, mem = decide(situation(p, DETOUR, DIRECT), mem)  # a safe flown mission kept
    assert not mem.unsafe_unanswered
    # a candidate refused before its figures: the flown peak unknown, not urgent
    _, mem = decide(situation(p, DIRECT, [START, (5.0, 5.5, 2.0), GOAL]),
                    dataclasses.replace(mem, unsafe_unanswered=True))
    assert not mem.unsafe_unanswered
    # the configured threshold
    _, mem = decide(situation(p, DIRECT, DIRECT), knowing(p), DecisionConfig(unsafe_p_net=1.0))
    assert not mem.unsafe_unanswered


def test_replan_and_decision_changes_are_marked_once():
    p = problem()
    action, mem = decide(situation(p, DETOUR, DETOUR), knowing(p))
    assert action.replan and action.decision_changed
    action, mem = decide(situation(p, DETOUR, DETOUR), mem)  # the same again: nothing new
    assert not action.replan and not action.decision_changed
    action, mem = decide(situation(p, DETOUR, DIRECT), mem)  # same picture, another reason
    assert not action.replan and action.decision_changed
    assert mem.last_decision == (PID, action.assessment.reason)
    p4 = p.moved_to(p.start_km, p.start_course_rad, picture_id=PID + 1)
    action, mem = decide(situation(p4, DETOUR, DIRECT), mem)  # a new picture
    assert action.replan and action.decision_changed and mem.picture_planned == PID + 1


def test_radar_used_here_is_the_decision_tests_radar():
    # the cases above rely on test_decision's geometry: DIRECT over the radar, DETOUR clear
    p = problem((RADAR,))
    assert route_peak_p_net(p, DIRECT) > 0.9 and route_peak_p_net(p, DETOUR) < 0.4
    assert 0.4 < route_peak_p_net(p, RISKY) < route_peak_p_net(p, DIRECT) - 0.1
    faint = problem((FAINT,))
    assert route_peak_p_net(faint, WIDE) + 0.1 < route_peak_p_net(faint, DETOUR) < 0.4
    assert math.isfinite(route_cost(p, DETOUR))
