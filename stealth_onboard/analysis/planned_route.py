"""One planning job: a scenario, an algorithm, a termination -> a result and its evaluation."""

from __future__ import annotations

from dataclasses import dataclass

from ..clock import wall_s
from ..planning.base import Planner
from ..planning.registry import make_planner
from ..planning.result import PlanResult
from ..planning.termination import Never, Termination
from ..scenario import Scenario, problem_from_scenario
from .evaluate import Evaluation, evaluate_route


@dataclass
class PlannedRoute:
    result: PlanResult
    evaluation: Evaluation
    runtime_s: float
    algorithm: str = ""  # the search's name (result.algorithm may carry "+refine")

    @property
    def refinement(self) -> dict | None:
        """What route refinement did (planning/refine.py: ``search_s``, ``elapsed_s`` of the
        refinement, peaks and costs before and after...), None when the route was not refined
        (no refinement asked, or the search found no complete route to refine)."""
        info = self.result.stats.get("refine")
        return dict(info) if isinstance(info, dict) else None

    @property
    def rescue(self) -> dict | None:
        """What the improved A*'s rescue search did (``status``: SKIPPED when the budget left
        too little, else the search's; ``elapsed_s``, ``units``, ``expansions``, ``level``, the
        trials' flown peak ``before``, its complete route's ``flown_peak`` and
        ``violations``, ``taken``), None when it was not due (planning/improved_astar.py,
        ``rescue_above``)."""
        info = self.result.stats.get("rescue")
        return dict(info) if isinstance(info, dict) else None

    def to_dict(self) -> dict:
        from ..physics.kinematics import course_to_compass_deg

        r = self.result
        heading = course_to_compass_deg(r.course_rad)
        refine = self.refinement
        plan = {
            "algorithm": self.algorithm or r.algorithm, "status": r.status.value,
            "runtime_s": self.runtime_s, "refined": refine is not None, "refine": refine,
            "rescue": self.rescue,
            "cost": r.cost if r.cost != float("inf") else None, "message": r.message,
            "stats": {k: v for k, v in r.stats.items() if isinstance(v, (int, float, str))},
            "waypoints": [{"x_km": float(p[0]), "y_km": float(p[1]), "z_km": float(p[2]),
                           "heading_deg": float(heading[i]),
                           "pitch_deg": float(r.pitch_rad[i] * 57.29577951308232),
                           "roll_deg": float(r.roll_rad[i] * 57.29577951308232)}
                          for i, p in enumerate(r.waypoints_km)],
        }
        return {"plan": plan, **self.evaluation.to_dict()}


def plan_scenario(scenario: Scenario, algorithm: str, *, all_threats: bool = False,
                  termination: Termination | None = None, spacing_km: float = 0.1,
                  planner: Planner | None = None, **planner_options) -> PlannedRoute:
    """Plan ``scenario`` with the named algorithm from its start, against the threats known at
    the start (every threat with ``all_threats``), and evaluate the flown track.

    ``planner``: a planner built by the caller (for example the named one wrapped in route
    refinement, as the daemon builds it); default ``make_planner(algorithm, **options)``.
    The evaluation counts each pop-up from its trigger on along the route (every threat from the
    start with ``all_threats``), like ``evaluate``.
    """
    problem = problem_from_scenario(scenario, all_threats=all_threats)
    if planner is None:
        planner = make_planner(algorithm, **planner_options)
    t0 = wall_s()
    result = planner.plan(problem, Never() if termination is None else termination)
    runtime = wall_s() - t0
    evaluation = evaluate_route(scenario, result.waypoints_km, all_threats=all_threats,
                                spacing_km=spacing_km,
                                start_course_rad=problem.start_course_rad)
    return PlannedRoute(result, evaluation, runtime, algorithm)
