"""Work done by this thread's detection pricing: point-radar pairs of P_Net evaluated.

:meth:`..detection.NettedRadar.p_net` and the P_D cache add ``points x radars`` for every
evaluation. A planner's :class:`~stealth_onboard.planning.termination.WorkBudget` reads the
count of the thread it plans in, so a budget of work stops a search at the same point on any
machine and at any load (a deadline stops it where the clock says). Per thread: the daemon's
decision prices routes in its own thread while the planner plans in another.
"""

from __future__ import annotations

import threading

__all__ = ["add", "done"]

_local = threading.local()


def add(pairs: int) -> None:
    """Count ``pairs`` point-radar evaluations done by this thread."""
    _local.pairs = getattr(_local, "pairs", 0) + int(pairs)


def done() -> int:
    """Point-radar evaluations done by this thread so far."""
    return getattr(_local, "pairs", 0)
