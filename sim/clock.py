"""Simulation clocks: sim seconds that may run faster than real time.

Every part of the sim (vehicle dynamics, telemetry rates, threat triggers) reads time from one
of these, never from ``time.time()`` directly.

- :class:`SimClock` derives sim time from the monotonic wall clock: ``now() = speedup *
  (wall seconds since the epoch)``. The epoch is ``t0_unix``, the UNIX time that corresponds to
  sim t = 0; two processes given the same ``t0_unix`` and ``speedup`` agree on sim time (to the
  accuracy of their system clocks, read once at start; after that only the monotonic clock is
  used, so a wall-clock step never makes sim time jump).
- :class:`ManualClock` is stepped by hand: for unit tests and for running a loop as fast as the
  CPU allows (``sleep_until`` simply advances it).
- :class:`FollowClock` follows a remote sim clock from timestamps it is fed (the vehicle's
  ``time_boot_ms``), extrapolating between them at ``speedup``.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

from stealth_onboard.clock import MONOTONIC
from stealth_onboard.clock import Clock as WallClock
from stealth_onboard.clock import ManualClock as _ManualClock


class Clock(Protocol):
    """What the sim needs of a clock: sim seconds, and a way to wait for a sim time."""

    @property
    def speedup(self) -> float: ...

    def now(self) -> float:
        """Sim seconds since sim t = 0."""
        ...

    def sleep_until(self, t_sim_s: float) -> None:
        """Return once ``now() >= t_sim_s`` (immediately if it already is)."""
        ...

    def unix_s(self, t_sim_s: float | None = None) -> float:
        """A UNIX-epoch time stamp for sim time ``t_sim_s`` (default now): ``t0 + t_sim``.

        Sim seconds are added to the epoch as seconds, so stamps advance at sim rate.
        """
        ...


class SimClock:
    """Sim time from the monotonic wall clock, ``speedup`` sim seconds per wall second.

    ``t0_unix`` (UNIX seconds) is the wall time of sim t = 0; default: now. Give the same value
    to every process of one simulation. ``wall`` is the monotonic clock it runs on and
    ``unix_now`` the UNIX time read once at start (defaults: the machine's; tests give
    stepped ones).
    """

    def __init__(self, speedup: float = 1.0, t0_unix: float | None = None, *,
                 wall: WallClock = MONOTONIC, unix_now: float | None = None) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self._speedup = float(speedup)
        self._wall = wall
        unix_now = time.time() if unix_now is None else float(unix_now)
        mono_now = wall.now()
        self.t0_unix = unix_now if t0_unix is None else float(t0_unix)
        # monotonic time at which sim t = 0 (may lie in the past or the future)
        self._mono0 = mono_now - (unix_now - self.t0_unix)

    @property
    def speedup(self) -> float:
        return self._speedup

    def now(self) -> float:
        return (self._wall.now() - self._mono0) * self._speedup

    def wall_s_until(self, t_sim_s: float) -> float:
        """Wall seconds until sim time ``t_sim_s`` (negative if it has passed)."""
        return (t_sim_s - self.now()) / self._speedup

    def sleep_until(self, t_sim_s: float) -> None:
        self._wall.sleep_until(self._mono0 + t_sim_s / self._speedup)

    def unix_s(self, t_sim_s: float | None = None) -> float:
        return self.t0_unix + (self.now() if t_sim_s is None else t_sim_s)


class ManualClock(_ManualClock):
    """The project's :class:`stealth_onboard.clock.ManualClock` (moves only when told) with
    the sim clocks' ``speedup`` and UNIX epoch, for the vehicle and the emitter in tests."""

    def __init__(self, t0_s: float = 0.0, speedup: float = 1.0, t0_unix: float = 0.0) -> None:
        super().__init__(t0_s)
        self._speedup = float(speedup)
        self.t0_unix = float(t0_unix)

    @property
    def speedup(self) -> float:
        return self._speedup

    def unix_s(self, t_sim_s: float | None = None) -> float:
        return self.t0_unix + (self._t if t_sim_s is None else t_sim_s)


class FollowClock:
    """Sim time of a remote clock, from time stamps fed with :meth:`observe`.

    Between observations it runs on at ``speedup`` from the last one; it never runs backwards
    (a late, older stamp is ignored). Before the first observation ``now()`` is 0 and
    :attr:`synced` is False. ``wall`` is the monotonic clock it extrapolates on.
    """

    def __init__(self, speedup: float = 1.0, t0_unix: float | None = None, *,
                 wall: WallClock = MONOTONIC) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self._speedup = float(speedup)
        self._wall = wall
        self.t0_unix = time.time() if t0_unix is None else float(t0_unix)
        self._ref_sim: float | None = None
        self._ref_mono = 0.0
        self._last = -math.inf  # remote times may be negative (before an offset epoch)

    @property
    def speedup(self) -> float:
        return self._speedup

    @property
    def synced(self) -> bool:
        return self._ref_sim is not None

    def observe(self, t_sim_s: float) -> None:
        """A remote time stamp (sim seconds), e.g. ``time_boot_ms / 1000``."""
        if self._ref_sim is None or t_sim_s > self.now():
            self._ref_sim = float(t_sim_s)
            self._ref_mono = self._wall.now()

    def now(self) -> float:
        if self._ref_sim is None:
            return 0.0
        t = self._ref_sim + (self._wall.now() - self._ref_mono) * self._speedup
        self._last = max(self._last, t)
        return self._last

    def sleep_until(self, t_sim_s: float) -> None:
        # in short steps, since an observation may move the remote clock meanwhile
        while self.now() < t_sim_s:
            step = min(0.05, max((t_sim_s - self.now()) / self._speedup, 0.001))
            self._wall.sleep_until(self._wall.now() + step)

    def unix_s(self, t_sim_s: float | None = None) -> float:
        return self.t0_unix + (self.now() if t_sim_s is None else t_sim_s)
