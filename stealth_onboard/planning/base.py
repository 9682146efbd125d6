"""The planner protocol every algorithm implements."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .cost import route_attitudes, route_cost
from .problem import PlanningProblem
from .result import PlannerStatus, PlanResult
from .termination import Termination


class Planner(Protocol):
    """``plan(problem, termination) -> PlanResult``.

    Incremental planners (the improved A*'s learned h, D*'s repair) keep what they learned
    between calls: ``replan(problem, termination)`` is given the same goal and region with a new
    start and/or threat picture and reuses it. ``reset()`` forgets it.

    ``resumes_from_start`` (optional, default False): an unfinished (APPROXIMATE) search goes
    on only when ``replan`` is given the start it began from (the improved A*'s LRTA* trial).
    SAS keeps nothing between calls and D*'s backward search serves any start, so a caller
    gains nothing by asking them again from an old start.
    """

    name: str

    def plan(self, problem: PlanningProblem, termination: Termination) -> PlanResult: ...

    def replan(self, problem: PlanningProblem, termination: Termination) -> PlanResult: ...

    def reset(self) -> None: ...


def make_result(problem: PlanningProblem, algorithm: str, status: PlannerStatus,
                waypoints_km, stats: dict | None = None, message: str = "",
                cost: float | None = None) -> PlanResult:
    """A :class:`PlanResult` with attitudes and cost (eq. 18) computed from the waypoints."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    course, pitch, roll = route_attitudes(wp, problem.start_course_rad, problem.limits)
    return PlanResult(status, algorithm, wp, course, pitch, roll,
                      route_cost(problem, wp) if cost is None else cost, stats or {}, message)


def invalid_result(problem: PlanningProblem, algorithm: str, status: PlannerStatus
                   ) -> PlanResult:
    return make_result(problem, algorithm, status, problem.start_km[None, :], cost=float("inf"),
                       message=f"{status.value}: outside the region {problem.region.describe()}")
