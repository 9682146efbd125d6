"""The cycle's planning problem: configuration + threat picture + vehicle state -> problem."""

from __future__ import annotations

import numpy as np

from ..planning.problem import PlanningProblem
from ..planning.weights import CostWeights
from .config import DaemonConfig
from .threat_store import ThreatPicture

__all__ = ["NoGoalError", "problem_for"]


class NoGoalError(ValueError):
    """The configuration has no goal: there is nothing to plan (a state, not a crash)."""


def problem_for(config: DaemonConfig, picture: ThreatPicture, start_km, start_course_rad: float,
                t0_s: float = 0.0, weights: CostWeights | None = None) -> PlanningProblem:
    """The problem of one cycle: from the vehicle's position ``start_km`` (3,) km, local
    frame, and course ``start_course_rad`` (the paper's phi, from east CCW), to the
    configured goal, against every radar of ``picture`` (all active), stamped with its
    ``picture_id``. Raises :class:`NoGoalError` when no goal is configured."""
    if config.goal is None:
        raise NoGoalError(f"{config.source}: no goal configured")
    d = config.detection
    net = picture.net(d.rcs, d.scans, d.fusion)
    return PlanningProblem(
        start_km=np.array(start_km, dtype=float), start_course_rad=float(start_course_rad),
        goal_km=np.array(config.goal.xyz_km, dtype=float), limits=config.limits,
        region=config.region, net=net, active=np.ones(len(net), dtype=bool),
        weights=weights or config.planner.weights, goal_radius_km=config.goal.radius_km,
        t0_s=float(t0_s), picture_id=picture.picture_id)
