"""Budgets that count work (planning.termination.WorkBudget) and deadlines on an injected
clock: where they stop a search does not depend on the machine."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.clock import ManualClock
from stealth_onboard.physics import work
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.refine import RefinedPlanner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import AnyOf, Deadline, ExpansionCap, WorkBudget, share
from stealth_onboard.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


@pytest.fixture(scope="module")
def scen3():
    return load_scenario(MISSIONS / "scenario3.yaml")


def _problem(sc) -> PlanningProblem:
    course = float(np.arctan2(*(np.subtract(sc.goal_km, sc.start_km)[1::-1])))
    return PlanningProblem(np.array(sc.start_km), course, np.array(sc.goal_km), sc.limits,
                           sc.region, sc.net, np.array([not t.popup for t in sc.threats]))


def test_p_net_counts_pairs_in_this_thread_only(scen3):
    net = scen3.net
    pts = np.zeros((7, 3)) + [5.0, 5.0, 2.0]
    before = work.done()
    net.p_net(pts, 0.0, 0.0)
    assert work.done() - before == 7 * len(net)
    other = []
    t = threading.Thread(target=lambda: (net.p_net(pts, 0.0, 0.0), other.append(work.done())))
    t.start()
    t.join()
    assert other == [7 * len(net)]  # the other thread's own count
    assert work.done() - before == 7 * len(net)  # ours unchanged by it


def test_work_budget_stops_at_its_units(scen3):
    b = WorkBudget(100)
    assert not b
    scen3.net.p_net(np.zeros((99, 3)) + 3.0, 0.0, 0.0)
    assert (b.used >= 100) == bool(b)
    scen3.net.p_net(np.zeros((100, 3)) + 3.0, 0.0, 0.0)
    assert b and "work budget of 100" in b.reason
    with pytest.raises(ValueError, match="> 0"):
        WorkBudget(0)


def test_deadline_on_an_injected_clock():
    clock = ManualClock(10.0)
    d = Deadline(0.5, clock=clock)
    assert not d and d.remaining() == pytest.approx(0.5)
    clock.advance(0.49)
    assert not d
    clock.advance(0.02)
    assert d and d.reason == "deadline of 500 ms"


def test_share_of_work_and_of_time():
    clock = ManualClock()
    part = share(AnyOf(WorkBudget(1000), Deadline(2.0, clock=clock)), 0.25)
    parts = {type(p): p for p in part.parts}
    assert parts[WorkBudget].units == pytest.approx(250)
    assert parts[Deadline].seconds == pytest.approx(0.5)
    assert parts[Deadline].clock is clock
    assert share(None, 0.5) is None


def test_a_work_budget_gives_the_same_route_twice(scen3):
    """Two fresh planners under one work budget stop at the same point of the search: the
    same status, route and work done (a deadline would stop where the machine got to)."""
    runs = []
    for _ in range(2):
        planner = RefinedPlanner(ImprovedAStar())
        before = work.done()
        res = planner.plan(_problem(scen3), WorkBudget(400_000))
        runs.append((res.status, np.asarray(res.waypoints_km), work.done() - before))
    (s1, w1, u1), (s2, w2, u2) = runs
    assert s1 == s2 and s1 in (PlannerStatus.EXACT, PlannerStatus.APPROXIMATE)
    np.testing.assert_array_equal(w1, w2)
    assert u1 == u2
    # the budget bounds the work, up to what runs between two checks: at most the search's
    # first step (the picture's initial h and one look-ahead, which no check interrupts)
    before = work.done()
    ImprovedAStar().plan(_problem(scen3), ExpansionCap(1))
    first_step = work.done() - before
    assert 400_000 <= u1 < 400_000 + first_step, (u1, first_step)
