"""A frozen planning problem: start state, goal, vehicle limits, the threat picture at a moment."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..physics.detection import NettedRadar
from ..physics.limits import VehicleLimits
from ..physics.region import Region
from .result import PlannerStatus
from .weights import CostWeights


@dataclass(frozen=True)
class PlanningProblem:
    """What every planner is given.

    ``start_km``/``goal_km`` are (3,) km in the local frame; ``start_course_rad`` the vehicle's
    course (the paper's phi, from east CCW). ``net`` holds every radar the daemon knows of and
    ``active`` (M,) which of them are on now: planners plan against this snapshot only.
    ``picture_id`` changes whenever the threat picture does (stale results are recognised by it).
    """

    start_km: np.ndarray
    start_course_rad: float
    goal_km: np.ndarray
    limits: VehicleLimits
    region: Region
    net: NettedRadar
    active: np.ndarray
    weights: CostWeights = field(default_factory=CostWeights)
    goal_radius_km: float = 0.5
    t0_s: float = 0.0
    picture_id: int = 0

    def __post_init__(self):
        object.__setattr__(self, "start_km", np.asarray(self.start_km, dtype=float).reshape(3))
        object.__setattr__(self, "goal_km", np.asarray(self.goal_km, dtype=float).reshape(3))
        act = np.asarray(self.active, dtype=bool).reshape(-1)
        if act.size != len(self.net):
            raise ValueError(f"active has {act.size} entries for {len(self.net)} radars")
        act.setflags(write=False)
        object.__setattr__(self, "active", act)

    def moved_to(self, start_km, start_course_rad: float, t0_s: float | None = None,
                 active=None, picture_id: int | None = None) -> PlanningProblem:
        """The same problem from another vehicle state (and optionally another picture)."""
        return replace(self, start_km=np.asarray(start_km, float),
                       start_course_rad=float(start_course_rad),
                       t0_s=self.t0_s if t0_s is None else t0_s,
                       active=self.active if active is None else active,
                       picture_id=self.picture_id if picture_id is None else picture_id)

    def validate(self) -> PlannerStatus | None:
        """INVALID_START / INVALID_GOAL when start or goal is outside the region, else None."""
        if not self.region.contains(self.start_km)[0]:
            return PlannerStatus.INVALID_START
        if not self.region.contains(self.goal_km)[0]:
            return PlannerStatus.INVALID_GOAL
        return None

    def at_goal(self, xyz_km) -> np.ndarray:
        p = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
        return np.linalg.norm(p - self.goal_km, axis=1) <= self.goal_radius_km + 1e-9

    def p_net(self, points_km, course_rad, roll_rad) -> np.ndarray:
        """P_Net as planners price it, at points flown with the given attitude: eq. 12 on the
        current picture plus the pop-up margin of the weights (``CostWeights.popup_margin``,
        up to ``popup_margin_cap``; 0: eq. 12 itself)."""
        w = self.weights
        return self.net.p_net(points_km, course_rad, roll_rad, self.active,
                              margin=w.popup_margin, margin_cap=w.popup_margin_cap)
