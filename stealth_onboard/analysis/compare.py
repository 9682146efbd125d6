"""``stealth-onboard compare``: the paper's Tables 5, 7 and 9 for our planners.

For each scenario, situation and algorithm one row: flown distance, P_h, planning time, whether
the goal was reached and the limit breaches. The two situations are the paper's:

- ``original``: one plan on the threats known at the start, flown to its end: the paper's
  static case. P_h is evaluated along that route against the threats it was planned for (the
  known ones), as the paper's "original plan" rows are. What the same route would meet if it
  were flown on without replanning, pop-ups active from their triggers, is ``p_h_unreplanned``
  (shown in the text table): the reason for the replanning situation.
- ``replanning``: :func:`~stealth_onboard.analysis.flights.fly_with_replanning` -- the original
  plan, then a replan at each pop-up trigger along the way; P_h along the route actually flown.

P_h is the peak P_Net (eq. 12) along the flown track, sampled at most every 0.1 km with the
attitude flown there (turn arcs included), threats active from their triggers
(:func:`~stealth_onboard.analysis.evaluate.evaluate_track`). Distance is the length of that
track (turn arcs cut the corners of the waypoint polyline). Run time is planner time only
(every plan and replan call, ``time.perf_counter``), not sampling or evaluation. Details:
docs/compare.md.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..physics.limits import Violation
from ..planning.base import Planner
from ..planning.refine import RefinedPlanner
from ..planning.registry import ALGORITHMS, make_planner
from ..planning.termination import Never, Termination
from ..scenario import Scenario, load_scenario
from .evaluate import Evaluation, evaluate_track
from .flights import FlightOutcome, fly_with_replanning, plan_original

SITUATIONS = ("original", "replanning")

# The paper's figures: Zhang et al., "A Novel Real-Time Penetration Path Planning Algorithm for
# Stealth UAV in 3D Complex Dynamic Environment", IEEE Access 2020, section V, Table 5 (first
# scenario), Table 7 (second) and Table 9 (third): (distance km, P_h, run time s) per situation
# and algorithm. Table 5's situation column is garbled in our copy; its six rows are in the
# order of Tables 7 and 9 (three "Original plan" rows, then three "Replanning" rows). The run
# times are MATLAB 2017 on Windows 10 on an unspecified PC: compare their ratios, not values.
# The paper has one improved A-Star: its figures stand beside both of our variants.
PAPER: dict[str, dict[str, dict[str, tuple[float, float, float]]]] = {
    "scenario1": {
        "original": {"improved-astar": (32.683, 0.410, 6.13), "sas": (32.21, 0.425, 8.94),
                     "dstar": (34.40, 0.439, 9.63)},
        "replanning": {"improved-astar": (33.04, 0.415, 7.96), "sas": (34.79, 0.437, 12.42),
                       "dstar": (35.25, 0.449, 14.58)},
    },
    "scenario2": {
        "original": {"improved-astar": (33.54, 0.427, 7.22), "sas": (36.68, 0.439, 11.49),
                     "dstar": (36.13, 0.464, 14.30)},
        "replanning": {"improved-astar": (36.81, 0.436, 10.37), "sas": (39.35, 0.466, 17.61),
                       "dstar": (36.59, 0.503, 21.94)},
    },
    "scenario3": {
        "original": {"improved-astar": (37.65, 0.455, 10.85), "sas": (37.98, 0.502, 26.69),
                     "dstar": (35.64, 0.574, 38.74)},
        "replanning": {"improved-astar": (39.12, 0.472, 18.48), "sas": (47.20, 0.539, 38.82),
                       "dstar": (44.02, 0.671, 54.06)},
    },
}
REFINED_SUFFIX = "+refine"  # the row name of a planner wrapped in route refinement
PAPER_TABLE = {"scenario1": "Table 5", "scenario2": "Table 7", "scenario3": "Table 9"}
_PAPER_NAME = {"improved-astar": "improved-astar", "improved-astar-paper": "improved-astar",
               "sas": "sas", "dstar": "dstar"}

ROW_KEYS = ("scenario", "situation", "algorithm", "distance_km", "p_h", "runtime_s", "replan_s",
            "reached_goal", "violations", "route")


def paper_figures(scenario: str, situation: str, algorithm: str
                  ) -> tuple[float, float, float] | None:
    """(distance km, P_h, run time s) of the paper for this row, or None."""
    base = algorithm.removesuffix(REFINED_SUFFIX)
    return PAPER.get(scenario, {}).get(situation, {}).get(_PAPER_NAME.get(base, ""))


@dataclass
class CompareRow:
    """One row of the comparison; :meth:`to_dict` is its ``--json`` object."""

    scenario: str
    situation: str
    algorithm: str
    distance_km: float
    p_h: float
    runtime_s: float
    replan_s: float
    reached_goal: bool
    violations: list[Violation]
    route_km: np.ndarray  # the waypoints the vehicle was given
    outcome: FlightOutcome = field(repr=False)
    evaluation: Evaluation = field(repr=False)
    p_h_unreplanned: float | None = None  # original situation: P_h with the pop-ups on

    @property
    def n_replans(self) -> int:
        return self.outcome.n_replans

    @property
    def paper(self) -> tuple[float, float, float] | None:
        return paper_figures(self.scenario, self.situation, self.algorithm)

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "situation": self.situation,
                "algorithm": self.algorithm, "distance_km": self.distance_km, "p_h": self.p_h,
                "runtime_s": self.runtime_s, "replan_s": self.replan_s,
                "reached_goal": self.reached_goal,
                "violations": [v.to_dict() for v in self.violations],
                "route": [[float(c) for c in p] for p in self.route_km]}


def _row(scenario: Scenario, situation: str, algorithm: str,
         outcome: FlightOutcome) -> CompareRow:
    picture = scenario.without_popups() if situation == "original" else scenario
    ev = evaluate_track(picture, outcome.track, all_threats=False,
                        extra_violations=outcome.route_violations)
    unreplanned = None
    if situation == "original":
        unreplanned = evaluate_track(scenario, outcome.track, all_threats=False).p_h
    return CompareRow(scenario.name, situation, algorithm, float(ev.distance_km), ev.p_h,
                      outcome.runtime_s, outcome.replan_s, outcome.reached_goal,
                      list(ev.violations), outcome.route_km, outcome, ev, unreplanned)


def run_one(scenario: Scenario, situation: str, algorithm: str,
            termination: Callable[[], Termination] = Never,
            make: Callable[[str], Planner] | None = None,
            reaction_s: float = 0.0, refine: bool = False) -> CompareRow:
    """One row: a fresh planner ``make(algorithm)`` (default: the registry's) in
    ``situation``; ``reaction_s`` as in :func:`fly_with_replanning`; ``refine`` wraps the
    planner in route refinement (planning/refine.py) and names the row ``algorithm+refine``."""
    planner = (make or make_planner)(algorithm)
    if refine:
        planner = RefinedPlanner(planner)
        algorithm += REFINED_SUFFIX
    if situation == "original":
        outcome = plan_original(scenario, planner, termination=termination)
    elif situation == "replanning":
        outcome = fly_with_replanning(scenario, planner, termination=termination,
                                      reaction_s=reaction_s)
    else:
        raise ValueError(f"unknown situation {situation!r}: expected one of "
                         f"{', '.join(SITUATIONS)}")
    return _row(scenario, situation, algorithm, outcome)


def compare(scenarios: Iterable[Scenario | str | Path], algorithms: Sequence[str] = ALGORITHMS,
            progress: Callable[[CompareRow, int, int], None] | None = None,
            termination: Callable[[], Termination] = Never,
            situations: Sequence[str] = SITUATIONS,
            make: Callable[[str], Planner] | None = None,
            reaction_s: float = 0.0, refine: bool = False) -> list[CompareRow]:
    """Every (scenario, situation, algorithm) row, in that order.

    ``scenarios`` are :class:`Scenario` objects or paths (loaded with :func:`load_scenario`;
    a bad file raises its FieldError). ``progress(row, done, total)`` is called after each row.
    ``termination`` makes the :class:`Termination` of each planner call (default: none).
    ``make(name)`` builds a fresh planner for each row (default: the registry's).
    ``reaction_s``: how long after a pop-up's trigger the replanned route takes over (default
    0, the paper's idealisation; see :func:`fly_with_replanning`). ``refine``: every planner's
    routes refined (planning/refine.py), the rows named ``algorithm+refine``.
    """
    scs = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    if make is None:
        for a in algorithms:
            if a not in ALGORITHMS:
                raise ValueError(f"unknown algorithm {a!r}: expected one of "
                                 f"{', '.join(ALGORITHMS)}")
    total = len(scs) * len(situations) * len(algorithms)
    rows: list[CompareRow] = []
    for sc in scs:
        for situation in situations:
            for algorithm in algorithms:
                rows.append(run_one(sc, situation, algorithm, termination, make, reaction_s,
                                    refine))
                if progress is not None:
                    progress(rows[-1], len(rows), total)
    return rows


# --- output -------------------------------------------------------------------------------


def _fmt(v: float | None, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:>{width}{spec}}"


def progress_line(row: CompareRow, done: int, total: int) -> str:
    o = row.outcome
    note = "" if row.reached_goal else f", goal NOT reached ({o.status.value})"
    return (f"[{done}/{total}] {row.scenario} {row.situation} {row.algorithm}: "
            f"{row.distance_km:.2f} km, P_h {row.p_h:.3f}, {row.runtime_s:.2f} s planning, "
            f"{o.n_replans} replan(s), {len(row.violations)} violation(s){note}")


def print_table(rows: Sequence[CompareRow], scenarios: dict[str, Scenario] | None = None,
                out=None) -> None:
    """A table per scenario, the paper's figures beside ours (on ``out``, default stdout)."""
    out = sys.stdout if out is None else out
    by_scenario: dict[str, list[CompareRow]] = {}
    for r in rows:
        by_scenario.setdefault(r.scenario, []).append(r)
    for name, group in by_scenario.items():
        sc = (scenarios or {}).get(name)
        head = name
        if sc is not None:
            n_pop = int(sc.popup_mask.sum())
            head += f": {len(sc.threats)} radars ({n_pop} pop-up)"
        if name in PAPER_TABLE:
            head += (f"; paper = Zhang et al. {PAPER_TABLE[name]} "
                     "(run times: MATLAB 2017, unspecified PC)")
        print(head, file=out)
        aw = max([21, *(len(r.algorithm) for r in group)])  # "improved-astar-paper+refine"
        print(f"  {'situation':<11} {'algorithm':<{aw}} {'dist_km':>8} {'paper':>7} "
              f"{'P_h':>6} {'paper':>6} {'run_s':>7} {'paper':>6} {'replan_s':>8} "
              f"{'replans':>7} {'goal':>4} {'viol':>4}", file=out)
        for r in group:
            p = r.paper or (None, None, None)
            replan = _fmt(r.replan_s, ".2f", 8) if r.situation == "replanning" else f"{'-':>8}"
            print(f"  {r.situation:<11} {r.algorithm:<{aw}} {r.distance_km:>8.2f} "
                  f"{_fmt(p[0], '.2f', 7)} {r.p_h:>6.3f} {_fmt(p[1], '.3f', 6)} "
                  f"{r.runtime_s:>7.2f} {_fmt(p[2], '.2f', 6)} {replan} {r.n_replans:>7} "
                  f"{'yes' if r.reached_goal else 'NO':>4} {len(r.violations):>4}", file=out)
        for r in group:
            if r.p_h_unreplanned is not None:
                print(f"  note: original {r.algorithm} flown on without replanning meets "
                      f"P_h {r.p_h_unreplanned:.3f} once the pop-ups are on", file=out)
            for rec in r.outcome.replans:
                if rec.message or not rec.status.complete:
                    print(f"  note: {r.situation} {r.algorithm} replan at {rec.t_s:.1f} s: "
                          f"{rec.status.value} {rec.message}".rstrip(), file=out)
            first = r.outcome.results[0]
            if not first.complete or first.message:
                print(f"  note: {r.situation} {r.algorithm} original plan: "
                      f"{first.status.value} {first.message}".rstrip(), file=out)
        print(file=out)
    print("distance: flown track (turn arcs included); P_h: peak P_Net along it every <= 0.1 km "
          "(original: the known threats; replanning: every threat from its trigger on); "
          "run_s: planner time (all plans and replans)", file=out)


def rows_to_json(rows: Sequence[CompareRow]) -> dict:
    return {"rows": [r.to_dict() for r in rows]}
