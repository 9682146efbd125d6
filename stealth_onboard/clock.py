"""The one clock: what every timed decision reads, injected where it is made.

A :class:`Clock` gives seconds on a monotonic scale (``now``) and waits on that scale
(``sleep_until``, ``wait``). Production uses :data:`MONOTONIC` (the machine's monotonic clock);
the lock-step replay gives the daemon, the vehicle and the emitter a :class:`SteppedClock`
whose time is set by the lock-step messages (docs/protocol.md, "Lock-step"); tests use
:class:`ManualClock`. Nothing outside this module and ``sim/clock.py`` reads ``time.*`` for a
decision (``tests/test_clock_scan.py`` checks the source). Two helpers name the wall time
that is read only to be reported: :func:`wall_s` (how long something took) and
:func:`unix_s` (a record's time stamp).
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

__all__ = [
    "MONOTONIC",
    "Clock",
    "ClockStopped",
    "ManualClock",
    "MonotonicClock",
    "SteppedClock",
    "unix_s",
    "wall_s",
]


class ClockStopped(Exception):
    """A :class:`SteppedClock` was stopped while something waited on it."""


class Clock(Protocol):
    """Seconds on one monotonic scale, and waits on that scale."""

    def now(self) -> float:
        """Seconds (monotonic; the origin is the clock's own)."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return once ``now() >= t_s`` (at once if it already is)."""
        ...

    def wait(self, event: threading.Event, until_s: float) -> bool:
        """Wait until ``event`` is set or ``now() >= until_s``; True if the event is set."""
        ...


class MonotonicClock:
    """The machine's monotonic clock (``time.monotonic``): production's clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - time.monotonic()
            if left <= 0:
                return
            time.sleep(left)

    def wait(self, event: threading.Event, until_s: float) -> bool:
        return event.wait(max(0.0, until_s - time.monotonic()))


MONOTONIC = MonotonicClock()
"""The production clock, shared (it has no state)."""


class ManualClock:
    """Moves only when told (``advance``, ``set``); ``sleep_until`` moves it there at once."""

    def __init__(self, t0_s: float = 0.0):
        self._t = float(t0_s)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> float:
        if dt_s < 0:
            raise ValueError("a clock does not run backwards")
        with self._lock:
            self._t += dt_s
            return self._t

    def set(self, t_s: float) -> None:
        with self._lock:
            if t_s < self._t:
                raise ValueError("a clock does not run backwards")
            self._t = float(t_s)

    def sleep_until(self, t_s: float) -> None:
        with self._lock:
            self._t = max(self._t, float(t_s))

    def wait(self, event: threading.Event, until_s: float) -> bool:
        if not event.is_set():
            self.sleep_until(until_s)
        return event.is_set()


class SteppedClock:
    """Time set from outside, step by step (the lock-step protocol's simulation time).

    :meth:`set` moves it on (never back) and wakes the waiters; ``sleep_until`` and ``wait``
    block until a later :meth:`set` reaches their time (or :meth:`stop`: then
    :class:`ClockStopped`). ``started`` is False until the first :meth:`set`.
    """

    def __init__(self, t0_s: float = 0.0):
        self._t = float(t0_s)
        self._cond = threading.Condition()
        self._stopped = False
        self.started = False

    def now(self) -> float:
        return self._t

    def set(self, t_s: float) -> None:
        with self._cond:
            if t_s < self._t and self.started:
                raise ValueError(f"a clock does not run backwards ({t_s} < {self._t})")
            self._t = float(t_s)
            self.started = True
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    def sleep_until(self, t_s: float) -> None:
        with self._cond:
            while self._t < t_s:
                if self._stopped:
                    raise ClockStopped
                self._cond.wait(0.1)

    def wait(self, event: threading.Event, until_s: float) -> bool:
        with self._cond:
            while not event.is_set() and self._t < until_s:
                if self._stopped:
                    raise ClockStopped
                self._cond.wait(0.05)  # an Event does not notify this condition
        return event.is_set()


def wall_s() -> float:
    """Wall seconds (``time.perf_counter``) to report how long something took: the
    difference of two readings goes into statistics and logs, never into a decision."""
    return time.perf_counter()


def unix_s() -> float:
    """The UNIX time now (``time.time``), to stamp a record (a log, a telemetry file, a
    simulation's epoch); never used to decide anything."""
    return time.time()
