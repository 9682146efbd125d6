"""A clock for tests that check "stops at its deadline" without the machine's speed.

:class:`TickingClock` moves on by ``step_s`` at every reading, so time is the number of
times the code looked at it: a ``Deadline(n * step_s, clock=clock)`` made at reading 0 has
passed from reading ``n`` on, whatever the load. A planner that checks its termination before
each expansion has done at most ``n`` expansions when it stops, and a planner that stops at
its first check past the deadline reads the clock only a few more times (for its report).
"""

from __future__ import annotations

from stealth_onboard.clock import ManualClock


class TickingClock(ManualClock):
    """A :class:`ManualClock` that advances ``step_s`` after every :meth:`now`; the k-th
    reading (from 0) returns ``t0_s + k * step_s``. ``readings`` holds what each returned."""

    def __init__(self, step_s: float = 1.0, t0_s: float = 0.0):
        super().__init__(t0_s)
        self.step_s = float(step_s)
        self.readings: list[float] = []

    def now(self) -> float:
        with self._lock:
            t = self._t
            self._t += self.step_s
            self.readings.append(t)
        return t

    def readings_from(self, t_s: float) -> int:
        """How many readings returned ``t_s`` or later (how often the deadline was seen)."""
        return sum(r >= t_s for r in self.readings)
