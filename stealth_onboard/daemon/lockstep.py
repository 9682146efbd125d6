"""The daemon's planner worker in a lock-step simulation (docs/sim.md, "Lock-step replay").

:class:`LockstepWorker` wraps a planner worker (thread or process) so that planning costs
simulation time, not wall time: a request submitted at simulation time t is handed to the
cycle only at ``t + charge_s`` (the cycle's budget: the time the same work takes on the
machine the work budget is stated for). The simulation moves on while the planner plans, up
to that time: the first step at or after it waits for the planner's answer (:meth:`ready`),
so what the cycle gets, and when, does not depend on the machine. A request submitted while
another is still due waits, as it would behind a running plan.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from .planner_worker import PlanOutcome, PlanRequest

log = logging.getLogger(__name__)

SETTLE_TIMEOUT_S = 600.0
"""Wall seconds :meth:`LockstepWorker.settle` waits for the planner's answer at most (the
process worker answers by then anyway: a lost process ends its request)."""


class LockstepWorker:
    """A worker whose outcomes come due ``charge_s`` of ``clock`` after their request."""

    def __init__(self, inner, clock: Callable[[], float], charge_s: float):
        self.inner = inner
        self._now = clock
        self.charge_s = float(charge_s)
        self._held: PlanOutcome | None = None  # answered, not due yet
        self._due_s = 0.0
        self._in_flight = False  # submitted to the inner worker, not answered yet
        self._waiting: PlanRequest | None = None  # submitted behind one in flight or held

    def __getattr__(self, name):  # stats, stop, start, wait_ready, reset, cancel, ...
        return getattr(self.inner, name)

    def start(self, wait: bool = True):
        self.inner.start(wait=wait)
        return self

    def submit(self, request: PlanRequest) -> None:
        if self._in_flight or self._held is not None:
            self._waiting = request  # replaces one waiting, as the inner worker's slot does
            return
        self._send(request, request.request_s)

    def _send(self, request: PlanRequest, at_s: float) -> None:
        self.inner.submit(request)
        self._in_flight = True
        self._due_s = at_s + self.charge_s

    def settle(self) -> None:
        """Block until the planner has answered what was submitted."""
        if not self._in_flight:
            return
        out = self.inner.wait(SETTLE_TIMEOUT_S)
        if out is None:
            log.error("event=lockstep_planner_silent wall_s=%g", SETTLE_TIMEOUT_S)
            return
        self._in_flight = False
        self._held = out

    def ready(self) -> bool:
        """A plan is due: its time has come, and its answer is in (waited for here if the
        planner is still at it: the simulation never passes a plan's due time unanswered)."""
        if not (self._in_flight or self._held is not None) or self._now() < self._due_s - 1e-9:
            return False
        self.settle()
        return self._held is not None

    def poll(self) -> PlanOutcome | None:
        if not self.ready():
            return None
        out, self._held = self._held, None
        if self._waiting is not None:
            request, self._waiting = self._waiting, None
            self._send(request, self._now())
        return out

    @property
    def busy(self) -> bool:
        return self._in_flight or self._held is not None or self._waiting is not None
