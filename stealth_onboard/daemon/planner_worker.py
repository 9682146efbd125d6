"""Planning off the MAVLink loop (ArduPilot's AP_OAPathPlanner pattern).

The loop never waits for the planner. Each cycle it :meth:`~_Worker.submit`s a
:class:`PlanRequest` (a copied, frozen problem with its ``picture_id``, the request time and
the flown route as a seed); the planner runs ``plan`` or ``replan(problem, Deadline(budget) |
Cancelled())`` on the monotonic clock and leaves a :class:`PlanOutcome` stamped with the
request it answers. The loop picks it up with :meth:`~_Worker.poll` and asks :func:`judge`
whether it may use it:

- an outcome for an older picture than the current one is ``STALE_PICTURE`` (thrown away);
- one whose request is older than ``max_age_s`` (one cycle) is ``TOO_OLD``;
- an APPROXIMATE (best-so-far) result is never uploaded: ``APPROXIMATE``; planning simply
  continues next cycle (an incremental planner keeps what it learned);
- a planner that raised, returned INFEASIBLE / INVALID_*, or whose process was lost, is
  ``FAILED`` (a state to report, never an exception in the loop);
- otherwise ``USABLE``: an EXACT route, still to be checked by :mod:`.decision`.

Two workers share this interface. :class:`PlannerWorker` (here) runs the planner in a thread
of the caller's interpreter: tests and ``compare`` use it, and the daemon with
``planner.isolation: thread``. :class:`~.planner_process.ProcessPlannerWorker` runs it in a
child process, so the planner never holds the GIL the link thread needs (the daemon's
default). Both plan one request at a time through a :class:`PlanningSession` (plan after a
reset or a new goal or region, else replan; the seed offered first), so the same requests give
the same routes in either.

At most one request waits: a newer submit replaces a waiting one (``superseded``). Results not
collected before the next one are replaced too (``uncollected``). Planning wall times per
request are kept for p50 / p99 / max; requests whose planning took longer than the budget are
counted (``over_budget``: the planner's own deadline is ``deadline_fraction`` of the budget,
leaving room for its last expansion).

Times are the injected clock's seconds (``stealth_onboard.clock``; default the monotonic
clock, one for every process of the machine): the caller stamps requests with the same clock.
The planner stops at its deadline on that clock, or, with ``work_units``, after that much
P_Net work (:class:`~..planning.termination.WorkBudget`, no deadline: where it stops does not
depend on the machine's speed).
"""

from __future__ import annotations

import logging
import math
import threading
import traceback
from collections import deque
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from ..clock import MONOTONIC, Clock
from ..planning.base import Planner
from ..planning.problem import PlanningProblem
from ..planning.result import PlannerStatus, PlanResult
from ..planning.termination import Cancelled, Deadline, Termination, WorkBudget

__all__ = [
    "CycleTimes",
    "PlanOutcome",
    "PlanRequest",
    "PlannerWorker",
    "PlanningSession",
    "Verdict",
    "WorkerStats",
    "copy_problem",
    "judge",
    "plan_termination",
]

log = logging.getLogger(__name__)


def plan_termination(deadline_s: float, work_units: float | None, start_s: float,
                     clock: Clock = MONOTONIC) -> Termination:
    """When the planner stops: after ``work_units`` of P_Net work when given (no deadline:
    the same request then gives the same answer on any machine), else ``deadline_s`` after
    ``start_s`` on ``clock``. Built in the thread that plans (the work is counted per thread)."""
    if work_units is not None:
        return WorkBudget(work_units)
    return Deadline(deadline_s, start=start_s, clock=clock)


def copy_problem(problem: PlanningProblem) -> PlanningProblem:
    """A copy the caller cannot change under the worker: fresh, read-only arrays."""
    start = np.array(problem.start_km, dtype=float)
    goal = np.array(problem.goal_km, dtype=float)
    start.setflags(write=False)
    goal.setflags(write=False)
    copied = replace(problem, start_km=start, goal_km=goal,
                     active=np.array(problem.active, dtype=bool))
    # __post_init__ re-wraps with asarray (no copy): keep the arrays read-only.
    copied.start_km.setflags(write=False)
    copied.goal_km.setflags(write=False)
    return copied


@dataclass(frozen=True)
class PlanRequest:
    """What one cycle asks for. ``request_s`` is the monotonic time of the request;
    ``seed_km`` a route offered to a planner that takes offers (``planner.offer``, e.g.
    :class:`~stealth_onboard.planning.refine.RefinedPlanner`): the mission being flown."""

    problem: PlanningProblem
    picture_id: int
    request_s: float
    cycle: int = 0
    seed_km: np.ndarray | None = None

    @classmethod
    def of(cls, problem: PlanningProblem, request_s: float | None = None, cycle: int = 0,
           seed_km=None) -> PlanRequest:
        """A request for a copy of ``problem`` (its ``picture_id``), stamped now by default."""
        seed = None
        if seed_km is not None:
            seed = np.array(seed_km, dtype=float).reshape(-1, 3)
            seed.setflags(write=False)
        return cls(copy_problem(problem), problem.picture_id,
                   MONOTONIC.now() if request_s is None else request_s, cycle, seed)


@dataclass(frozen=True)
class PlanOutcome:
    """A finished request: the result (None if the planner raised), timings, the error."""

    request: PlanRequest
    result: PlanResult | None
    started_s: float
    finished_s: float
    over_budget: bool
    error: str = ""  # "TypeError: ..." when the planner raised, or why its process was lost
    cancelled: bool = False
    lost: bool = False  # the planner process died or stopped answering on this request

    @property
    def picture_id(self) -> int:
        return self.request.picture_id

    @property
    def request_s(self) -> float:
        return self.request.request_s

    @property
    def elapsed_s(self) -> float:
        return self.finished_s - self.started_s


class Verdict(Enum):
    """What the loop may do with an outcome."""

    USABLE = "usable"  # EXACT, current picture, fresh: hand it to decision.should_upload
    APPROXIMATE = "approximate"  # best so far: never uploaded, plan again next cycle
    STALE_PICTURE = "stale_picture"  # computed for an older threat picture
    TOO_OLD = "too_old"  # requested longer ago than a cycle
    FAILED = "failed"  # raised, INFEASIBLE, INVALID_START / INVALID_GOAL


def judge(outcome: PlanOutcome, current_picture_id: int, now_s: float, max_age_s: float
          ) -> Verdict:
    """Whether the loop may use ``outcome`` now (see the module docstring). Pure."""
    if outcome.picture_id != current_picture_id:
        return Verdict.STALE_PICTURE
    if now_s - outcome.request_s > max_age_s:
        return Verdict.TOO_OLD
    result = outcome.result
    if result is None:
        return Verdict.FAILED
    if result.status is PlannerStatus.APPROXIMATE:
        return Verdict.APPROXIMATE
    if result.status is not PlannerStatus.EXACT:
        return Verdict.FAILED
    return Verdict.USABLE


@dataclass(frozen=True)
class CycleTimes:
    """Planning time per request, s: count, p50 and p99 over the last ``window``, max ever."""

    count: int
    p50_s: float
    p99_s: float
    max_s: float

    @classmethod
    def of(cls, recent: list[float], count: int, max_s: float) -> CycleTimes:
        if not recent:
            return cls(count, math.nan, math.nan, max_s if count else math.nan)
        a = np.asarray(recent)
        return cls(count, float(np.percentile(a, 50)), float(np.percentile(a, 99)), max_s)


@dataclass(frozen=True)
class WorkerStats:
    submitted: int
    finished: int
    over_budget: int  # requests whose planning took longer than the budget
    superseded: int  # waiting requests replaced by a newer one before they started
    uncollected: int  # finished outcomes replaced before poll() took them
    errors: int  # planner calls that raised
    times: CycleTimes
    restarts: int = 0  # planner processes started to replace one that died or hung


class PlanningSession:
    """One planner and what a worker remembers of it between requests.

    The first request, and the first after ``fresh`` or a change of goal or region, calls
    ``planner.reset()`` (when something was planned before) and ``planner.plan``; later ones
    ``planner.replan``, so incremental planners keep what they learned. A request's seed is
    offered first to a planner that takes offers. A planner that raises is reported, and the
    next request starts from scratch.
    """

    def __init__(self, planner: Planner):
        self.planner = planner
        self._last_frame: tuple | None = None  # (goal, goal radius, region) of the last plan

    def run(self, problem: PlanningProblem, seed_km, termination, fresh: bool = False
            ) -> tuple[PlanResult | None, str, str]:
        """``(result, error, traceback)``: the planner's result, or None and
        ``"TypeError: ..."`` with the traceback's text when it raised."""
        frame = (tuple(problem.goal_km), problem.goal_radius_km, problem.region)
        try:
            anew = fresh or frame != self._last_frame
            if anew and (self._last_frame is not None or fresh):
                self.planner.reset()
            offer = getattr(self.planner, "offer", None)
            if seed_km is not None and offer is not None:
                offer(seed_km)
            call = self.planner.plan if anew else self.planner.replan
            result = call(problem, termination)
            self._last_frame = frame
            return result, "", ""
        except Exception as exc:  # the worker must outlive a failing planner: report it
            self._last_frame = None  # start from scratch next time
            return None, f"{type(exc).__name__}: {exc}", traceback.format_exc()


class _Worker:
    """What both workers share: the request slot, the outcome slot and the counters.

    Subclasses take requests with :meth:`_take` and leave outcomes with :meth:`_finish`.
    """

    def __init__(self, budget_s: float, *, window: int, tolerance_s: float,
                 deadline_fraction: float, work_units: float | None = None,
                 clock: Clock = MONOTONIC):
        if not budget_s > 0:
            raise ValueError(f"budget_s must be > 0, got {budget_s}")
        if not 0 < deadline_fraction <= 1:
            raise ValueError(f"deadline_fraction must be in (0, 1], got {deadline_fraction}")
        self.budget_s = float(budget_s)
        # The planner's deadline is a fraction of the budget: an anytime planner notices the
        # deadline only after its current expansion (and the route check follows), so the
        # margin keeps the whole request inside the budget. Over budget means a request took
        # longer than budget + tolerance (default: no tolerance).
        self.deadline_s = self.budget_s * float(deadline_fraction)
        if work_units is not None and not work_units > 0:
            raise ValueError(f"work_units must be > 0, got {work_units}")
        self.work_units = None if work_units is None else float(work_units)
        self.clock = clock
        self.tolerance_s = float(tolerance_s)
        self._cond = threading.Condition()
        self._pending: PlanRequest | None = None
        self._outcome: PlanOutcome | None = None
        self._stop = False
        self._reset_wanted = False
        self._times: deque[float] = deque(maxlen=window)
        self._max_s = 0.0
        self._n = {"submitted": 0, "finished": 0, "over_budget": 0, "superseded": 0,
                   "uncollected": 0, "errors": 0, "restarts": 0}
        self.last_restart = ""  # why the last planner process was replaced ("" if never)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, wait: bool = True):  # pragma: no cover - overridden
        raise NotImplementedError

    def stop(self, timeout_s: float = 2.0) -> bool:  # pragma: no cover - overridden
        raise NotImplementedError

    # -- the loop's side (never blocks for long) --------------------------------------------

    def submit(self, request: PlanRequest) -> None:
        """Queue ``request`` (replacing one still waiting). Returns at once."""
        with self._cond:
            if self._stop:
                raise RuntimeError("the planner worker is stopped")
            if self._pending is not None:
                self._n["superseded"] += 1
            self._pending = request
            self._n["submitted"] += 1
            self._cond.notify_all()

    def poll(self) -> PlanOutcome | None:
        """The newest finished outcome not collected yet, or None. Never blocks."""
        with self._cond:
            out, self._outcome = self._outcome, None
            return out

    def wait(self, timeout_s: float) -> PlanOutcome | None:
        """Like :meth:`poll` but waits up to ``timeout_s`` for an outcome (tests, shutdown)."""
        deadline = MONOTONIC.now() + timeout_s  # a wall wait (tests, shutdown)
        with self._cond:
            while self._outcome is None:
                left = deadline - MONOTONIC.now()
                if left <= 0:
                    return None
                self._cond.wait(left)
            out, self._outcome = self._outcome, None
            return out

    def reset(self) -> None:
        """Make the next request start from scratch (``planner.reset()``, then ``plan``)."""
        with self._cond:
            self._reset_wanted = True

    def ready(self) -> bool:
        """A finished outcome is waiting to be collected (:meth:`poll`). Never blocks."""
        with self._cond:
            return self._outcome is not None

    def wait_ready(self, timeout_s: float | None = None,
                   abort: threading.Event | None = None) -> None:
        """Block until the worker can plan (a process worker's child is up). Nothing to wait
        for in a thread."""

    def ready_now(self) -> bool:
        """Whether :meth:`wait_ready` would return at once (never blocks)."""
        return True

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._running_now() or self._pending is not None

    @property
    def stats(self) -> WorkerStats:
        with self._cond:
            n = dict(self._n)
            restarts = n.pop("restarts")
            return WorkerStats(**n, times=CycleTimes.of(list(self._times), n["finished"],
                                                        self._max_s), restarts=restarts)

    # -- the planning side ------------------------------------------------------------------

    def _running_now(self) -> bool:  # pragma: no cover - overridden
        raise NotImplementedError

    def _take(self) -> tuple[PlanRequest, bool] | None:
        """Under the lock: the waiting request and whether to plan afresh, or None."""
        if self._pending is None:
            return None
        request, self._pending = self._pending, None
        fresh, self._reset_wanted = self._reset_wanted, False
        return request, fresh

    def _finish(self, outcome: PlanOutcome) -> None:
        """Under the lock: leave ``outcome`` for :meth:`poll` and count it."""
        if self._outcome is not None:
            self._n["uncollected"] += 1
        self._outcome = outcome
        self._n["finished"] += 1
        self._n["over_budget"] += outcome.over_budget
        self._n["errors"] += bool(outcome.error) and not outcome.lost
        self._times.append(outcome.elapsed_s)
        self._max_s = max(self._max_s, outcome.elapsed_s)
        self._cond.notify_all()

    def _over(self, started_s: float, finished_s: float) -> bool:
        return finished_s - started_s > self.budget_s + self.tolerance_s


class PlannerWorker(_Worker):
    """A thread that plans one :class:`PlanRequest` at a time with ``planner``.

    ``budget_s`` is the planning time per request; see :class:`PlanningSession` for when
    ``plan`` or ``replan`` is called. Use as a context manager, or :meth:`start` /
    :meth:`stop`.
    """

    def __init__(self, planner: Planner, budget_s: float, *, window: int = 1000,
                 tolerance_s: float = 0.0, deadline_fraction: float = 0.85,
                 name: str = "planner-worker", work_units: float | None = None,
                 clock: Clock = MONOTONIC):
        super().__init__(budget_s, window=window, tolerance_s=tolerance_s,
                         deadline_fraction=deadline_fraction, work_units=work_units,
                         clock=clock)
        self.planner = planner
        self._session = PlanningSession(planner)
        self._running: Cancelled | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    # -- lifetime ---------------------------------------------------------------------------

    def start(self, wait: bool = True) -> PlannerWorker:
        """Start the thread (``wait``: nothing to wait for, see :meth:`wait_ready`)."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Cancel the running request, stop the thread; True if it ended within the time."""
        with self._cond:
            self._stop = True
            self._pending = None
            if self._running is not None:
                self._running.cancel()
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def cancel(self) -> None:
        """Stop the running request early (its outcome still arrives, marked cancelled)."""
        with self._cond:
            if self._running is not None:
                self._running.cancel()

    def _running_now(self) -> bool:
        return self._running is not None

    # -- the worker thread ------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                request, fresh = self._take()
                cancel = Cancelled()
                self._running = cancel
            started = self.clock.now()
            termination = plan_termination(self.deadline_s, self.work_units, started,
                                           self.clock) | cancel
            result, error, trace = self._session.run(request.problem, request.seed_km,
                                                     termination, fresh)
            finished = self.clock.now()
            if error:
                log.error("planner %s raised on picture %d\n%s",
                          getattr(self.planner, "name", "?"), request.picture_id, trace)
            outcome = PlanOutcome(request, result, started, finished,
                                  over_budget=self._over(started, finished), error=error,
                                  cancelled=cancel.should_stop())
            with self._cond:
                self._running = None
                self._finish(outcome)
