"""When a planner must stop: a deadline, a work budget, an expansion cap, a cancellation, or
any combination.

Planners loop ``while not termination:`` and call :meth:`Termination.count` once per
expansion. The deadline reads an injected clock (``stealth_onboard.clock``; default the
monotonic one), never wall time. A :class:`WorkBudget` counts the P_Net work the planning
thread has done (``physics.work``: point-radar pairs priced), so where it stops a search does
not depend on the machine's speed or load; ``stealth-onboard calibrate`` says how many units a
millisecond is on a given machine. :func:`share` gives a part of what is left of either.
"""

from __future__ import annotations

import math
import threading

from ..clock import MONOTONIC, Clock
from ..physics import work


class Termination:
    """Base: never stops by itself. Combine conditions with ``|`` (stop when any says stop)."""

    def __init__(self):
        self.expansions = 0

    def count(self, n: int = 1) -> None:
        """Record ``n`` expansions (node expansions, look-ahead evaluations...)."""
        self.expansions += n

    def should_stop(self) -> bool:
        return False

    def __bool__(self) -> bool:
        return self.should_stop()

    def __or__(self, other: Termination) -> Termination:
        return AnyOf(self, other)

    @property
    def reason(self) -> str:
        return ""


class Never(Termination):
    """Run to completion."""


class Deadline(Termination):
    """Stop ``seconds`` after creation (or after ``start``), on ``clock`` (default: the
    monotonic clock)."""

    def __init__(self, seconds: float, start: float | None = None, clock: Clock = MONOTONIC):
        super().__init__()
        self.seconds = seconds
        self.clock = clock
        self.deadline = (clock.now() if start is None else start) + seconds

    def should_stop(self) -> bool:
        return self.clock.now() >= self.deadline

    def remaining(self) -> float:
        return self.deadline - self.clock.now()

    @property
    def reason(self) -> str:
        return f"deadline of {self.seconds * 1000:.0f} ms" if self.should_stop() else ""


class WorkBudget(Termination):
    """Stop once this thread has priced ``units`` point-radar pairs of P_Net since creation
    (``physics.work``). Create it in the thread that plans."""

    def __init__(self, units: float):
        super().__init__()
        if not units > 0:
            raise ValueError(f"a work budget must be > 0 units, got {units}")
        self.units = float(units)
        self._start = work.done()

    @property
    def used(self) -> int:
        return work.done() - self._start

    def should_stop(self) -> bool:
        return self.used >= self.units

    def remaining_units(self) -> float:
        return self.units - self.used

    @property
    def reason(self) -> str:
        return f"work budget of {self.units:.0f} units" if self.should_stop() else ""


class ExpansionCap(Termination):
    """Stop after ``limit`` counted expansions."""

    def __init__(self, limit: int):
        super().__init__()
        self.limit = limit

    def should_stop(self) -> bool:
        return self.expansions >= self.limit

    @property
    def reason(self) -> str:
        return f"expansion cap of {self.limit}" if self.should_stop() else ""


class Cancelled(Termination):
    """Stop when :meth:`cancel` is called (from any thread)."""

    def __init__(self, event: threading.Event | None = None):
        super().__init__()
        self.event = event or threading.Event()

    def cancel(self) -> None:
        self.event.set()

    def should_stop(self) -> bool:
        return self.event.is_set()

    @property
    def reason(self) -> str:
        return "cancelled" if self.should_stop() else ""


class AnyOf(Termination):
    """Stop when any of the parts says stop; counts go to every part."""

    def __init__(self, *parts: Termination):
        super().__init__()
        self.parts = parts

    def count(self, n: int = 1) -> None:
        super().count(n)
        for p in self.parts:
            p.count(n)

    def should_stop(self) -> bool:
        return any(p.should_stop() for p in self.parts)

    @property
    def reason(self) -> str:
        return "; ".join(r for r in (p.reason for p in self.parts) if r)


def share(termination: Termination | None, fraction: float) -> Termination | None:
    """A termination that stops when ``fraction`` of what is left of ``termination``'s
    deadlines and work budgets is used (the tightest of each kind), or None when it has
    neither: how a planner hands part of its budget to a stage (the refinement's search)."""
    seconds, units = left(termination)
    parts: list[Termination] = []
    if math.isfinite(seconds):
        clock = _clock_of(termination)
        parts.append(Deadline(fraction * max(seconds, 0.0), clock=clock))
    if math.isfinite(units):
        parts.append(WorkBudget(max(fraction * units, 1.0)))
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else AnyOf(*parts)


def left(t: Termination | None) -> tuple[float, float]:
    """(seconds, units) left before the earliest deadline and the smallest work budget
    (inf where there is none): what a planner checks before a stage it cannot interrupt."""
    if isinstance(t, Deadline):
        return t.remaining(), math.inf
    if isinstance(t, WorkBudget):
        return math.inf, t.remaining_units()
    if isinstance(t, AnyOf):
        both = [left(p) for p in t.parts] or [(math.inf, math.inf)]
        return min(b[0] for b in both), min(b[1] for b in both)
    return math.inf, math.inf


def wall_seconds_left(t: Termination | None) -> float:
    """Seconds left before the earliest deadline on the monotonic clock (inf if none): what
    an estimate in wall time can be held against. A deadline on another clock (a sim's, a
    manual one) is left out: wall-time estimates would make its runs depend on the machine."""
    if isinstance(t, Deadline):
        return t.remaining() if t.clock is MONOTONIC else math.inf
    if isinstance(t, AnyOf):
        return min((wall_seconds_left(p) for p in t.parts), default=math.inf)
    return math.inf


def _clock_of(t: Termination | None) -> Clock:
    if isinstance(t, Deadline):
        return t.clock
    if isinstance(t, AnyOf):
        for p in t.parts:
            c = _clock_of(p)
            if c is not MONOTONIC:
                return c
    return MONOTONIC
