"""The real planners flown through scenario 1 once per test run, and the bounds flown tracks
are held to (planning/test_sas.py uses SAMPLED_PEAK_TOL too).

tests/test_compare.py checks these compare rows, planning/test_replan.py the flights behind
them: both would fly the same 2 x 4 flights, which take most of either file's time.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from stealth_onboard.analysis.compare import CompareRow, compare
from stealth_onboard.analysis.evaluate import evaluate_track
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.planning.termination import ExpansionCap
from stealth_onboard.planning.weights import CostWeights
from stealth_onboard.scenario import Scenario, load_scenario

SCENARIO1 = Path(__file__).resolve().parents[1] / "missions" / "scenario1.yaml"

#: The planners whose routes keep eq. 3-5 (D*'s grid moves ignore the turn limits).
FLYABLE = ("improved-astar", "improved-astar-paper", "sas")
#: The breaches a D* flight may have: turn limits only, on its route (heading change, room for
#: the turn) and on the flown track (the bank those corners take); never region or pitch.
DSTAR_KINDS = {"heading_change", "turn", "roll"}
#: The planners that price P_Net above the soft limit P_c and find a route below it here. The
#: paper variant does not keep off P_c (docs/planners.md, "The paper variant"), and D*'s flown
#: track is not its plan: its grid corners are flown as banked turns (docs/baselines.md).
BELOW_P_C = ("improved-astar", "sas")
#: How far above P_c a flown track's peak may be: the soft limit is priced on the cost
#: model's samples (3 per km, 4 per turn), the track is sampled every 0.1 km and finds peaks
#: between them (0.005 at most measured on the paper scenarios).
SAMPLED_PEAK_TOL = 0.05
P_C = CostWeights().p_limit


def budget() -> ExpansionCap:
    """Each planner call's budget: keeps the flights short; whatever a planner answers within
    it is flown and judged."""
    return ExpansionCap(200_000)


@functools.cache
def scenario1() -> Scenario:
    return load_scenario(SCENARIO1)


@functools.cache
def scenario1_rows() -> dict[tuple[str, str], CompareRow]:
    """(situation, algorithm) -> the compare row of every registered planner on scenario 1."""
    rows = compare([scenario1()], ALGORITHMS, termination=budget)
    return {(r.situation, r.algorithm): r for r in rows}


@functools.cache
def straight_line_p_h(situation: str) -> float:
    """P_h of flying straight from the start to the goal, not planning at all: against the
    known threats ("original") or with the pop-up on from its trigger ("replanning")."""
    sc = scenario1()
    track = sample_route(np.array([sc.start_km, sc.goal_km]), sc.limits, 0.1,
                         start_course_rad=sc.start_course_rad)
    picture = sc.without_popups() if situation == "original" else sc
    return float(evaluate_track(picture, track).p_h)
