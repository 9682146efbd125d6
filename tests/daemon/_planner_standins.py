"""Stand-in planners for the planner-process tests: importable by module name, so a spawned
child process can build them (a factory pickles as a reference to its class)."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.limits import VehicleLimits
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import Region

START = np.array([5.0, 5.0, 2.0])
NET = NettedRadar((RadarSite("r1", 12.0, 12.0, 0.0, 2.0, 1e-17),), ConstantRcs(1.0))


def toy_problem(t0_s: float, picture_id: int = 0) -> PlanningProblem:
    """A problem for :class:`Toy` (its behaviour is chosen by ``t0_s``)."""
    return PlanningProblem(start_km=START, start_course_rad=math.pi / 4,
                           goal_km=np.array([20.0, 20.0, 2.0]), limits=VehicleLimits(),
                           region=Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0)), net=NET,
                           active=np.ones(1, bool), t0_s=t0_s, picture_id=picture_id)


class Toy:
    """Behaviour chosen by the request's ``problem.t0_s`` (so one factory serves a test):

    - ``t0_s == 0``: EXACT at once, the straight line;
    - ``t0_s > 0``: counts expansions until ``termination`` says stop, then APPROXIMATE with
      the termination's reason as its message ("cancelled", "deadline of 170 ms");
    - ``t0_s < 0``: sleeps, never looking at ``termination`` (a hung planner).

    Before planning it writes its pid to ``marker`` (when given), so a test knows the child
    is inside a plan.
    """

    name = "toy"

    def __init__(self, marker: str | None = None):
        self.marker = marker
        self.calls = 0

    def plan(self, problem, termination):
        self.calls += 1
        if self.marker:
            Path(self.marker).write_text(str(os.getpid()))
        if problem.t0_s < 0:
            time.sleep(3600.0)
        if problem.t0_s > 0:
            while not termination:
                termination.count()
                time.sleep(0.001)
            return make_result(problem, self.name, PlannerStatus.APPROXIMATE,
                               [problem.start_km], stats={"calls": self.calls},
                               message=termination.reason)
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, problem.goal_km], stats={"calls": self.calls})

    replan = plan

    def reset(self):
        pass


@dataclass(frozen=True)
class ToyFactory:
    """A picklable factory of :class:`Toy` (with its marker file)."""

    marker: str | None = None

    def __call__(self) -> Toy:
        return Toy(self.marker)


def broken_factory():
    """A factory that cannot build its planner (the child reports it and exits)."""
    raise ValueError("no such planner option: warp")


def slow_factory():
    """A factory that takes ten minutes to build its planner (a start that never ends)."""
    time.sleep(600.0)
    return Toy()


class StandInWorker:
    """The planner worker as a cycle uses it (``submit``, ``poll``, ``stats``), in process:
    each request is planned at once by ``plan(problem) -> PlanResult``, taking 50 ms of the
    request's clock, and its outcome is what the next ``poll`` returns."""

    def __init__(self, plan):
        from types import SimpleNamespace

        self.plan = plan
        self.requests: list = []
        self.stats = SimpleNamespace(restarts=0, over_budget=0, errors=0)
        self.last_restart = ""
        self._outcome = None

    def submit(self, request) -> None:
        from stealth_onboard.daemon.planner_worker import PlanOutcome

        self.requests.append(request)
        self._outcome = PlanOutcome(request, self.plan(request.problem), request.request_s,
                                    request.request_s + 0.05, over_budget=False)

    def ready(self) -> bool:
        return self._outcome is not None

    def poll(self):
        outcome, self._outcome = self._outcome, None
        return outcome
