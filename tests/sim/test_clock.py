"""Sim clocks: speed-up, a shared epoch, manual stepping, following a remote clock."""

from __future__ import annotations

import time

import pytest

from sim.clock import FollowClock, ManualClock, SimClock


def test_sim_clock_runs_at_speedup():
    clock = SimClock(speedup=20.0)
    t0 = clock.now()
    time.sleep(0.2)
    assert clock.now() - t0 == pytest.approx(4.0, abs=0.6)


def test_two_clocks_with_the_same_epoch_agree():
    t0 = time.time() - 3.0
    a, b = SimClock(10.0, t0_unix=t0), SimClock(10.0, t0_unix=t0)
    assert a.now() == pytest.approx(30.0, abs=0.5)
    assert a.now() == pytest.approx(b.now(), abs=0.05)
    assert a.unix_s(5.0) == pytest.approx(t0 + 5.0)


def test_sleep_until_waits_in_sim_time():
    clock = SimClock(speedup=50.0)
    target = clock.now() + 5.0  # 0.1 s of wall time
    start = time.monotonic()
    clock.sleep_until(target)
    assert clock.now() >= target
    assert time.monotonic() - start == pytest.approx(0.1, abs=0.08)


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
    clock = FollowClock(speedup=10.0)
    assert not clock.synced and clock.now() == 0.0
    clock.observe(100.0)
    assert clock.synced
    time.sleep(0.05)
    assert clock.now() == pytest.approx(100.5, abs=0.3)
    before = clock.now()
    clock.observe(50.0)  # stale: ignored
    assert clock.now() >= before


def test_follow_clock_runs_before_an_offset_epoch():
    """The emitter follows ArduPlane's time_boot minus the boot time of scenario t = 0:
    before it the clock reads negative (known threats are then sent every wall second)."""
    clock = FollowClock(speedup=1.0)
    clock.observe(-30.0)
    assert clock.now() == pytest.approx(-30.0, abs=0.2)
    clock.observe(-29.0)
    assert clock.now() == pytest.approx(-29.0, abs=0.2)


def test_bad_speedup_is_refused():
    with pytest.raises(ValueError):
        SimClock(0.0)
