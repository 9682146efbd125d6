"""What a planner returns: a status, the route with its attitude at each waypoint, cost, stats."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class PlannerStatus(Enum):
    EXACT = "exact"  # a complete route to the goal
    APPROXIMATE = "best_so_far"  # stopped early: the best partial route found so far
    INFEASIBLE = "infeasible"  # proven: no route to the goal exists in the search space
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"

    @property
    def complete(self) -> bool:
        return self is PlannerStatus.EXACT


@dataclass
class PlanResult:
    """A planner's answer.

    ``waypoints_km`` is (N, 3) and starts at the problem's start. ``course_rad`` (the paper's
    phi, from east CCW) and ``pitch_rad`` are those of the leg leaving each waypoint (the last
    repeats the final leg's); ``roll_rad`` is the bank of the turn at each waypoint.
    ``stats`` holds search statistics (expansions, edges evaluated, elapsed_s, ...).
    ``interim``: a complete route that answers for a search still under way (a planner that
    resumes it in its next calls, planning/refine.py): a better route may follow shortly.
    """

    status: PlannerStatus
    algorithm: str
    waypoints_km: np.ndarray
    course_rad: np.ndarray
    pitch_rad: np.ndarray
    roll_rad: np.ndarray
    cost: float
    stats: dict = field(default_factory=dict)
    message: str = ""
    interim: bool = False

    @property
    def complete(self) -> bool:
        return self.status.complete

    @property
    def length_km(self) -> float:
        wp = self.waypoints_km
        return float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum()) if len(wp) > 1 else 0.0
