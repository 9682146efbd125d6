"""Sim clocks: speed-up, a shared epoch, manual stepping, following a remote clock.

The wall-clock based clocks run here on a stepped wall clock (the project's ManualClock as
their monotonic source), so every figure is exact and no assert depends on the machine."""

from __future__ import annotations

import pytest

from sim.clock import FollowClock, ManualClock, SimClock
from stealth_onboard.clock import ManualClock as Wall

UNIX = 1_800_000_000.0  # the UNIX time at the tests' start


def test_sim_clock_runs_at_speedup():
    wall = Wall(500.0)
    clock = SimClock(speedup=20.0, wall=wall, unix_now=UNIX)
    t0 = clock.now()
    wall.advance(0.2)
    assert clock.now() - t0 == pytest.approx(4.0, abs=1e-9)


def test_two_clocks_with_the_same_epoch_agree():
    """Two processes (two monotonic clocks with different origins, UNIX time read at
    different moments) given one epoch read the same sim time."""
    t0 = UNIX - 3.0
    wall_a, wall_b = Wall(100.0), Wall(7000.0)
    a = SimClock(10.0, t0_unix=t0, wall=wall_a, unix_now=UNIX)
    wall_b.advance(0.5)
    b = SimClock(10.0, t0_unix=t0, wall=wall_b, unix_now=UNIX + 0.5)
    assert a.now() == pytest.approx(30.0, abs=1e-9)
    assert b.now() == pytest.approx(35.0, abs=1e-9)
    wall_a.advance(0.5)
    assert a.now() == pytest.approx(b.now(), abs=1e-9)
    assert a.unix_s(5.0) == pytest.approx(t0 + 5.0)
    assert a.unix_s() == pytest.approx(t0 + a.now())


def test_sleep_until_waits_in_sim_time():
    wall = Wall(0.0)
    clock = SimClock(speedup=50.0, wall=wall, unix_now=UNIX)
    target = clock.now() + 5.0  # 0.1 s of wall time
    clock.sleep_until(target)
    assert clock.now() == pytest.approx(target, abs=1e-9)
    assert wall.now() == pytest.approx(0.1, abs=1e-12)
    clock.sleep_until(target - 1.0)  # in the past: returns at once
    assert wall.now() == pytest.approx(0.1, abs=1e-12)


def test_manual_clock_moves_only_when_told():
    clock = ManualClock()
    assert clock.now() == 0.0
    clock.advance(0.5)
    clock.sleep_until(2.0)
    assert clock.now() == 2.0
    clock.sleep_until(1.0)  # in the past: no change
    assert clock.now() == 2.0
    with pytest.raises(ValueError):
        clock.advance(-1.0)


def test_follow_clock_tracks_observations_and_never_runs_back():
    wall = Wall(10.0)
    clock = FollowClock(speedup=10.0, wall=wall)
    assert not clock.synced and clock.now() == 0.0
    clock.observe(100.0)
    assert clock.synced
    wall.advance(0.05)
    assert clock.now() == pytest.approx(100.5, abs=1e-9)
    before = clock.now()
    clock.observe(50.0)  # stale: ignored, the clock runs on from where it was
    assert clock.now() == pytest.approx(before, abs=1e-9)
    wall.advance(0.01)
    before += 0.1
    assert clock.now() == pytest.approx(before, abs=1e-9)
    clock.observe(100.2)  # older than the extrapolation: never runs back
    assert clock.now() == pytest.approx(before, abs=1e-9)
    clock.observe(103.0)  # ahead: followed
    assert clock.now() == pytest.approx(103.0, abs=1e-9)
    clock.sleep_until(104.0)
    assert clock.now() >= 104.0 and wall.now() == pytest.approx(10.16, abs=0.002)


def test_follow_clock_runs_before_an_offset_epoch():
    """The emitter follows ArduPlane's time_boot minus the boot time of scenario t = 0:
    before it the clock reads negative (known threats are then sent every wall second)."""
    wall = Wall(0.0)
    clock = FollowClock(speedup=1.0, wall=wall)
    clock.observe(-30.0)
    assert clock.now() == -30.0
    wall.advance(1.0)
    clock.observe(-29.0)
    assert clock.now() == pytest.approx(-29.0, abs=1e-9)


def test_bad_speedup_is_refused():
    with pytest.raises(ValueError):
        SimClock(0.0)
