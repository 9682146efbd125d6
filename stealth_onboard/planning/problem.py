"""A frozen planning problem: start state, goal, vehicle limits, the threat picture at a moment."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..physics.detection import NettedRadar
from ..physics.limits import VehicleLimits
from ..physics.region import Region
from ..scenario import Scenario
from .cost import CostWeights
from .result import PlannerStatus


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

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, at_time_s: float = 0.0,
                      all_threats: bool = False, start_km=None, start_course_rad=None,
                      active=None, weights: CostWeights | None = None,
                      picture_id: int = 0) -> PlanningProblem:
        """The problem of ``scenario`` at mission time ``at_time_s``.

        By default the threats known then are active: known ones, and pop-ups whose time
        trigger has passed (range triggers need a track: pass ``active`` explicitly).
        """
        if active is None:
            if all_threats:
                active = np.ones(len(scenario.threats), dtype=bool)
            else:
                active = np.array([(not t.popup) or (t.trigger.at_time_s is not None
                                                      and t.trigger.at_time_s <= at_time_s)
                                   for t in scenario.threats], dtype=bool)
        return cls(
            start_km=np.asarray(scenario.start_km if start_km is None else start_km, float),
            start_course_rad=float(scenario.start_course_rad if start_course_rad is None
                                   else start_course_rad),
            goal_km=np.asarray(scenario.goal_km, float),
            limits=scenario.limits, region=scenario.region, net=scenario.net, active=active,
            weights=weights or CostWeights(), goal_radius_km=scenario.goal_radius_km,
            t0_s=at_time_s, picture_id=picture_id)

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
        """P_Net of the current picture at points flown with the given attitude."""
        return self.net.p_net(points_km, course_rad, roll_rad, self.active)
