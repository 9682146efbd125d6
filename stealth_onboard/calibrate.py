"""``stealth-onboard calibrate``: how much planning work this machine does per millisecond.

The daemon's default planner (the improved A* with route refinement, ``refined_planner``)
plans generated layouts (``layouts.generate``) under a deadline, from the start and then
replanning from points further along its own route, as the daemon's cycles do; each call's
work (P_Net point-radar pairs, ``physics.work``, what a ``WorkBudget`` counts) is divided by
its wall time. The median of the calls is the machine's rate: ``cycle.budget_work`` /
``cycle.work_units_per_ms`` is then "the budget on this machine" (docs/configuration.md).
Wall time here is measured to be reported (``clock.wall_s``), never to decide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clock import wall_s
from .daemon.config import refined_planner
from .layouts import generate
from .physics import kernel, work
from .planning.improved_astar import ImprovedAStar
from .planning.problem import PlanningProblem
from .planning.termination import Deadline


@dataclass(frozen=True)
class Calibration:
    family: str
    layouts: int
    seed: int
    budget_ms: float
    rates: tuple[float, ...]  # units per ms, one per planning call

    @property
    def median(self) -> float:
        return float(np.median(self.rates))

    def to_dict(self) -> dict:
        r = np.asarray(self.rates)
        return {"work_units_per_ms": round(self.median, 1),
                "p10": round(float(np.percentile(r, 10)), 1),
                "p90": round(float(np.percentile(r, 90)), 1),
                "min": round(float(r.min()), 1), "max": round(float(r.max()), 1),
                "spread_pct": round(100.0 * float(np.percentile(r, 90) - np.percentile(r, 10))
                                    / self.median, 1),
                "calls": len(r), "family": self.family, "layouts": self.layouts,
                "seed": self.seed, "budget_ms": self.budget_ms}


def _problem(sc, start_km, course_rad) -> PlanningProblem:
    return PlanningProblem(np.asarray(start_km, dtype=float), float(course_rad),
                           np.asarray(sc.goal_km, dtype=float), sc.limits, sc.region, sc.net,
                           np.array([not t.popup for t in sc.threats]))


def calibrate(family: str = "paper", layouts: int = 4, seed: int = 1, budget_ms: float = 140.0,
              replans: int = 3) -> Calibration:
    """Plan ``layouts`` generated layouts (each from its start, then ``replans`` times from
    further along the route found) under ``budget_ms``; the units/ms of every call."""
    kernel.warm_up()
    rates = []
    for sc in generate(family, layouts, seed):
        planner = refined_planner(ImprovedAStar())
        start, course = np.asarray(sc.start_km, dtype=float), sc.start_course_rad
        for call in range(replans + 1):
            problem = _problem(sc, start, course)
            before, t0 = work.done(), wall_s()
            res = (planner.plan if call == 0 else planner.replan)(
                problem, Deadline(budget_ms / 1000.0))
            ms = (wall_s() - t0) * 1000.0
            units = work.done() - before
            if ms > 0 and units > 0:
                rates.append(units / ms)
            wp = np.asarray(res.waypoints_km, dtype=float).reshape(-1, 3)
            if len(wp) < 2:
                continue  # unfinished from here: the next call goes on from the same start
            d = wp[1] - wp[0]  # on along the first leg: 1 km, or the leg's middle
            step = min(1.0, 0.5 * float(np.linalg.norm(d[:2])))
            if step <= 0:
                continue
            u = d / np.linalg.norm(d)
            start, course = wp[0] + step * u, float(np.arctan2(d[1], d[0]))
    if not rates:
        raise RuntimeError("no planning call did any counted work")
    return Calibration(family, layouts, seed, budget_ms, tuple(rates))
