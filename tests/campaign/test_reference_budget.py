"""The reference's work budget in a campaign: one count per state expanded, and a default
cap of its lattice's size on each layout (so the cap never stops it), with a long guard."""

import numpy as np

from stealth_onboard.campaign.tasks import (
    DEFAULT_DEADLINE_S,
    DEFAULT_DEADLINES,
    make_tasks,
    reference_budget,
)
from stealth_onboard.layouts import generate, write_layouts
from stealth_onboard.planning.reference import ReferencePlanner
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.planning.termination import ExpansionCap, Termination
from stealth_onboard.scenario import load_scenario, problem_from_scenario


def test_the_count_is_one_per_state_expanded_not_per_duplicate_popped():
    sc = generate("fast", 1, seed=2)[0]
    pr = problem_from_scenario(sc)
    counter = Termination()  # never stops, counts what the planner reports
    res = ReferencePlanner(altitudes_km=(2.0,)).plan(pr, counter)
    assert res.status is PlannerStatus.EXACT
    assert counter.expansions == res.stats["expansions"] - 1  # the start is not counted
    # a cap of one more (the goal is popped after it) finds the same route
    again = ReferencePlanner(altitudes_km=(2.0,)).plan(pr, ExpansionCap(counter.expansions + 1))
    assert again.status is PlannerStatus.EXACT
    assert np.array_equal(again.waypoints_km, res.waypoints_km)


def test_the_default_budget_is_the_lattice_size_and_the_guard_long(tmp_path):
    write_layouts(tmp_path, generate("dense", 1, seed=1) + generate("wide", 1, seed=1))
    tasks = make_tasks([tmp_path], ["sas"], situations=["original"], reference=True)
    ref = {t.layout: t for t in tasks if t.algorithm == "reference"}
    sas = [t for t in tasks if t.algorithm == "sas"]
    budgets = set()
    for path in sorted(tmp_path.glob("*.yaml")):
        sc = load_scenario(path)
        n = ReferencePlanner().lattice_states(sc.limits, sc.region, float(sc.goal_km[2]))
        assert ref[sc.name].budget == n == reference_budget(sc)
        budgets.add(n)
    assert len(budgets) == 2  # it follows the layout: the wide one's lattice is larger
    assert {t.deadline_s for t in ref.values()} == {DEFAULT_DEADLINES["reference"]}
    assert {t.deadline_s for t in sas} == {DEFAULT_DEADLINE_S}
    # asked for: --budget reference=N and --deadline S
    mine = make_tasks([tmp_path], [], situations=["original"], reference=True,
                      budgets={"reference": 5000}, deadline_s=30.0)
    assert {(t.budget, t.deadline_s) for t in mine} == {(5000, 30.0)}
