"""When a planner must stop: a deadline, an expansion cap, a cancellation, or any combination.

Planners loop ``while not termination:`` and call :meth:`Termination.count` once per
expansion. The deadline uses the monotonic clock (``time.monotonic``), never wall time.
"""

from __future__ import annotations

import threading
import time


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
    """Stop ``seconds`` after creation (or after ``start``), on the monotonic clock."""

    def __init__(self, seconds: float, start: float | None = None):
        super().__init__()
        self.seconds = seconds
        self.deadline = (time.monotonic() if start is None else start) + seconds

    def should_stop(self) -> bool:
        return time.monotonic() >= self.deadline

    def remaining(self) -> float:
        return self.deadline - time.monotonic()

    @property
    def reason(self) -> str:
        return f"deadline of {self.seconds * 1000:.0f} ms" if self.should_stop() else ""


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
