"""PlannerWorker with a stand-in planner: stamps, verdicts, budget, plan/replan, failures."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from stealth_onboard.clock import ManualClock
from stealth_onboard.daemon.planner_worker import (
    PlannerWorker,
    PlanOutcome,
    PlanRequest,
    Verdict,
    copy_problem,
    judge,
)
from stealth_onboard.physics.detection import NettedRadar
from stealth_onboard.physics.limits import VehicleLimits
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import Region

REGION = Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0))


def problem(picture_id: int = 0, start=(5.0, 5.0, 2.0), goal=(20.0, 20.0, 2.0)):
    return PlanningProblem(start_km=np.array(start), start_course_rad=math.pi / 4,
                           goal_km=np.array(goal), limits=VehicleLimits(), region=REGION,
                           net=NettedRadar((), ConstantRcs(1.0)), active=np.zeros(0, bool),
                           picture_id=picture_id)


class StandIn:
    """Counts expansions until ``work`` (EXACT) or until told to stop (APPROXIMATE).

    Each expansion takes ``step_s``: on ``clock`` (a ManualClock it advances, so the
    worker's stamps and deadline are exact figures), or slept (1 ms) without one.
    ``overrun_s`` is spent the same way after the termination says stop (a planner late to
    check it); ``fail`` raises; ``gate`` (an Event the test sets) holds the first call until
    it is set. Records every call and the problems it saw.
    """

    name = "stand-in"

    def __init__(self, work: int = 10, overrun_s: float = 0.0, fail: bool = False, *,
                 clock: ManualClock | None = None, step_s: float = 0.001,
                 gate: threading.Event | None = None):
        self.work, self.overrun_s, self.fail = work, overrun_s, fail
        self.clock, self.step_s, self.gate = clock, step_s, gate
        self.calls: list[str] = []
        self.seen: list[PlanningProblem] = []
        self.started = threading.Event()
        self.stopped_by = ""  # the termination's reason when it stopped the search

    def _spend(self, seconds: float) -> None:
        if self.clock is not None:
            self.clock.advance(seconds)
        else:
            time.sleep(seconds)

    def _solve(self, kind, problem, termination):
        self.calls.append(kind)
        self.seen.append(problem)
        self.started.set()
        if self.gate is not None:
            assert self.gate.wait(60.0), "the test never opened the gate"
            self.gate = None
        if self.fail:
            raise RuntimeError("stand-in failure")
        n = 0
        while not termination:
            termination.count()
            n += 1
            if n >= self.work:
                return make_result(problem, self.name, PlannerStatus.EXACT,
                                   [problem.start_km, problem.goal_km])
            self._spend(self.step_s)
        self.stopped_by = termination.reason
        self._spend(self.overrun_s)
        return make_result(problem, self.name, PlannerStatus.APPROXIMATE, [problem.start_km])

    def plan(self, problem, termination):
        return self._solve("plan", problem, termination)

    def replan(self, problem, termination):
        return self._solve("replan", problem, termination)

    def reset(self):
        self.calls.append("reset")


def test_exact_result_stamped_and_usable():
    clock = ManualClock(100.0)  # the worker stamps with the clock it is given
    planner = StandIn(work=3, clock=clock, step_s=0.125)
    with PlannerWorker(planner, budget_s=0.5, clock=clock) as w:
        req = PlanRequest.of(problem(picture_id=4), request_s=clock.now(), cycle=9)
        w.submit(req)
        out = w.wait(30.0)
    assert isinstance(out, PlanOutcome) and out.request is req
    assert out.picture_id == 4 and out.request.cycle == 9 and out.request_s == req.request_s
    assert out.result.status is PlannerStatus.EXACT and not out.over_budget and not out.error
    # started when asked (nothing else moved the clock), finished after 2 steps of 0.125 s
    assert out.started_s == req.request_s == 100.0 and out.elapsed_s == 0.25
    assert judge(out, current_picture_id=4, now_s=clock.now(), max_age_s=1.0) \
        is Verdict.USABLE


def test_budget_gives_approximate_which_is_never_usable():
    clock = ManualClock()
    planner = StandIn(work=10**9, clock=clock, step_s=1 / 16)
    with PlannerWorker(planner, budget_s=1.0, clock=clock) as w:
        w.submit(PlanRequest.of(problem(), request_s=clock.now()))
        out = w.wait(30.0)
        stats = w.stats
    assert out.result.status is PlannerStatus.APPROXIMATE
    # the planner's deadline is 85 % of the budget: in steps of 1/16 s the first check at or
    # past 0.85 s is at 14/16 (a deadline at 80 % would stop at 13/16, at 90 % at 15/16)
    assert out.elapsed_s == 14 / 16 and planner.stopped_by == "deadline of 850 ms"
    assert not out.over_budget and stats.over_budget == 0  # stopping at the deadline is fine
    assert judge(out, 0, clock.now(), 1.0) is Verdict.APPROXIMATE
    assert stats.finished == 1 and stats.times.count == 1


def test_over_budget_counted_and_cycle_times():
    clock = ManualClock()
    # deadline 0.85 x 0.25 s: stops after 4 steps of 1/16 s (0.25 s), then overruns 0.25 s:
    # 0.5 s is more than the budget + tolerance (0.375 s)
    planner = StandIn(work=10**9, overrun_s=0.25, clock=clock, step_s=1 / 16)
    with PlannerWorker(planner, budget_s=0.25, tolerance_s=0.125, clock=clock) as w:
        for i in range(3):
            w.submit(PlanRequest.of(problem(), request_s=clock.now(), cycle=i))
            assert w.wait(30.0) is not None
        planner.overrun_s, planner.work = 0.0, 1
        w.submit(PlanRequest.of(problem(), request_s=clock.now()))
        fast = w.wait(30.0)
        stats = w.stats
    assert not fast.over_budget and fast.elapsed_s == 0.0
    assert stats.over_budget == 3 and stats.finished == 4
    t = stats.times
    assert t.count == 4 and t.max_s == 0.5 and t.p50_s <= t.p99_s <= t.max_s


def test_judge_drops_stale_and_old_outcomes():
    clock = ManualClock(50.0)  # ages on the worker's clock: no luck in how long it took
    planner = StandIn(work=1, clock=clock)
    with PlannerWorker(planner, budget_s=0.5, clock=clock) as w:
        req = PlanRequest.of(problem(picture_id=1), request_s=clock.now())
        w.submit(req)
        out = w.wait(30.0)
    now = clock.advance(0.5)
    assert judge(out, 1, now, 1.0) is Verdict.USABLE
    assert judge(out, 2, now, 1.0) is Verdict.STALE_PICTURE  # the picture moved on
    assert judge(out, 1, req.request_s + 1.5, 1.0) is Verdict.TOO_OLD  # older than its cycle


def test_failing_planner_is_a_state_and_the_worker_goes_on():
    planner = StandIn(fail=True)
    with PlannerWorker(planner, budget_s=0.2) as w:
        w.submit(PlanRequest.of(problem()))
        out = w.wait(5.0)
        assert out.result is None and "stand-in failure" in out.error
        assert judge(out, 0, time.monotonic(), 1.0) is Verdict.FAILED
        planner.fail, planner.work = False, 1
        w.submit(PlanRequest.of(problem()))
        again = w.wait(5.0)
        assert again.result.status is PlannerStatus.EXACT
        assert w.stats.errors == 1
    assert planner.calls == ["plan", "plan"]  # after a failure it starts from scratch


def test_infeasible_is_failed():
    out = PlanOutcome(PlanRequest.of(problem()), make_result(
        problem(), "x", PlannerStatus.INFEASIBLE, [problem().start_km]), 0.0, 0.1, False)
    assert judge(out, 0, out.request_s, 1.0) is Verdict.FAILED


def test_plan_then_replan_reset_on_new_goal_or_request():
    planner = StandIn(work=1)
    with PlannerWorker(planner, budget_s=0.5) as w:
        for p in (problem(0), problem(1, start=(6, 6, 2)), problem(2, goal=(22, 22, 2)),
                  problem(3)):
            w.submit(PlanRequest.of(p))
            assert w.wait(5.0) is not None
        w.reset()
        w.submit(PlanRequest.of(problem(3)))
        assert w.wait(5.0) is not None
    assert planner.calls == ["plan", "replan", "reset", "plan", "reset", "plan",
                             "reset", "plan"]


def test_a_seed_is_offered_after_any_reset_and_only_to_planners_that_take_offers():
    class Offers(StandIn):
        def offer(self, route):
            self.calls.append(("offer", len(route)))

    seed = np.array([[5.0, 5.0, 2.0], [10.0, 12.0, 2.0], [20.0, 20.0, 2.0]])
    planner = Offers(work=1)
    with PlannerWorker(planner, budget_s=0.5) as w:
        w.submit(PlanRequest.of(problem(0), seed_km=seed))
        assert w.wait(5.0) is not None
        w.submit(PlanRequest.of(problem(1)))  # no seed: nothing offered
        assert w.wait(5.0) is not None
        w.submit(PlanRequest.of(problem(2, goal=(22, 22, 2)), seed_km=seed))  # a new goal
        assert w.wait(5.0) is not None
    assert planner.calls == [("offer", 3), "plan", "replan", "reset", ("offer", 3), "plan"]
    req = PlanRequest.of(problem(0), seed_km=seed)
    seed[:] = 0.0  # the caller reuses its array: the request has its own, read-only
    assert req.seed_km[1, 0] == 10.0 and not req.seed_km.flags.writeable
    plain = StandIn(work=1)  # no offer(): the seed is simply not used
    with PlannerWorker(plain, budget_s=0.5) as w:
        w.submit(req)
        assert w.wait(5.0).result.complete
    assert plain.calls == ["plan"]


def test_request_is_a_copy():
    start = np.array([5.0, 5.0, 2.0])
    p = problem()
    p = PlanningProblem(start_km=start, start_course_rad=0.0, goal_km=p.goal_km,
                        limits=p.limits, region=p.region, net=p.net, active=p.active)
    assert np.shares_memory(p.start_km, start)  # the frozen problem still shares the array
    req = PlanRequest.of(p)
    start[:] = 99.0  # the caller reuses its array
    assert list(req.problem.start_km) == [5.0, 5.0, 2.0]
    with pytest.raises(ValueError):
        req.problem.start_km[0] = 1.0
    assert list(copy_problem(p).active) == []


def test_submit_never_waits_and_newest_request_wins():
    # the planner is held inside its first plan by a gate only this test opens; a loop (its
    # own thread) must go through all its rounds of submit / poll / ready / busy / stats
    # meanwhile: the loop is never held by the planner (a loop that waited would never end)
    gate = threading.Event()
    clock = ManualClock()
    planner = StandIn(work=10**9, clock=clock, step_s=1 / 16, gate=gate)
    rounds = []
    with PlannerWorker(planner, budget_s=0.3, clock=clock) as w:
        w.submit(PlanRequest.of(problem(0), request_s=0.0))
        assert planner.started.wait(30.0)

        def loop():
            for i in (1, 2):
                w.submit(PlanRequest.of(problem(i), request_s=0.0))
                rounds.append((w.poll(), w.ready(), w.busy, w.stats.finished))

        looping = threading.Thread(target=loop, daemon=True)
        looping.start()
        looping.join(30.0)  # generous: only a loop held by the planner takes longer
        assert not looping.is_alive() and not gate.is_set()
        assert rounds == [(None, False, True, 0)] * 2  # all while the planner was held
        gate.set()
        last = w.wait(30.0)
        while last is not None and last.picture_id != 2:  # 0's outcome, if collected in time
            last = w.wait(30.0)
        stats = w.stats
    assert last is not None and [p.picture_id for p in planner.seen] == [0, 2]
    assert stats.superseded == 1 and stats.submitted == 3 and stats.finished == 2


def test_uncollected_outcome_replaced_by_newer():
    planner = StandIn(work=1)
    with PlannerWorker(planner, budget_s=0.5) as w:
        w.submit(PlanRequest.of(problem(0)))
        deadline = time.monotonic() + 5
        while w.stats.finished < 1 and time.monotonic() < deadline:
            time.sleep(0.005)
        w.submit(PlanRequest.of(problem(1)))
        while w.stats.finished < 2 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert w.ready()  # a finished outcome waits, and looking does not take it
        assert w.ready()
        out = w.poll()
        assert w.poll() is None and not w.ready()
        assert out.picture_id == 1 and w.stats.uncollected == 1


def test_stop_is_bounded_and_cancels():
    planner = StandIn(work=10**9)
    w = PlannerWorker(planner, budget_s=30.0).start()
    w.submit(PlanRequest.of(problem()))
    assert planner.started.wait(5.0)
    # joined within a generous bound, far below the 25.5 s deadline: stopped, not waited for
    assert w.stop(timeout_s=20.0)
    assert planner.stopped_by == "cancelled"  # by the cancel (its budget is 30 s)
    with pytest.raises(RuntimeError, match="stopped"):
        w.submit(PlanRequest.of(problem()))


def test_cancel_marks_outcome():
    planner = StandIn(work=10**9)
    with PlannerWorker(planner, budget_s=30.0) as w:
        w.submit(PlanRequest.of(problem()))
        assert planner.started.wait(5.0)
        w.cancel()
        out = w.wait(5.0)
    assert out.cancelled and out.result.status is PlannerStatus.APPROXIMATE


def test_bad_budget():
    with pytest.raises(ValueError):
        PlannerWorker(StandIn(), budget_s=0)
