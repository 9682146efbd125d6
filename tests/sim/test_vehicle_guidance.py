"""The pure model and guidance: missions flown, waypoints passed within the documented bound,
attitude limits never exceeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.guidance import Guidance, Mode, NavItem, passing_distance_bound_km, turn_angle_rad
from sim.vehicle import AirframeLimits, AirState, FixedWing
from tests.sim._sim_helpers import ROUTE_KM, passing_report

START = (5.0, 5.0, 2.0)
START_COURSE = math.radians(45.0)


def fly(route, limits=None, duration_s=300.0, dt=0.02, start=START, course=START_COURSE,
        on_step=None):
    limits = limits or AirframeLimits()
    fw = FixedWing(AirState(*start, course), limits)
    g = Guidance(limits)
    g.set_mission([NavItem(i + 1, *w) for i, w in enumerate(route)], fw.state)
    xyz, roll, pitch, reached = [], [], [], []
    for k in range(int(duration_s / dt)):
        if on_step is not None:
            on_step(k * dt, fw, g)
        out = g.update(fw.state)
        reached += [(k * dt, s) for s in out.reached]
        fw.roll_cmd_rad, fw.pitch_cmd_rad = out.roll_cmd_rad, out.pitch_cmd_rad
        s = fw.step(dt)
        xyz.append(s.xyz_km)
        roll.append(s.roll_rad)
        pitch.append(s.pitch_rad)
    return np.array(xyz), np.array(roll), np.array(pitch), reached, g


def test_route_flown_in_order_within_the_passing_bound_and_limits():
    limits = AirframeLimits()
    xyz, roll, pitch, reached, g = fly(ROUTE_KM, limits)
    assert [s for _, s in reached] == [1, 2, 3, 4]
    assert g.complete
    for i, d, bound in passing_report(xyz, ROUTE_KM, START, limits):
        assert d <= bound, f"waypoint {i}: passed at {d * 1000:.0f} m, bound {bound * 1000:.0f}"
    assert np.max(np.abs(roll)) <= limits.max_roll_rad + 1e-12
    assert np.max(np.abs(pitch)) <= limits.max_pitch_rad + 1e-12
    # the turns do use the bank limit (the bound assumes it)
    assert np.max(np.abs(roll)) == pytest.approx(limits.max_roll_rad)


@pytest.mark.parametrize("turn_deg", [20, 45, 60, 90, 120])
def test_single_turn_bound_holds_and_is_not_loose(turn_deg):
    limits = AirframeLimits()
    th = math.radians(turn_deg)
    wp = (15.0, 5.0, 2.0)
    nxt = (wp[0] + 8 * math.cos(th), wp[1] + 8 * math.sin(th), 2.0)
    xyz, _roll, *_ = fly([wp, nxt], limits, duration_s=200, course=0.0)
    d = float(np.min(np.linalg.norm(xyz - np.array(wp), axis=1)))
    bound = passing_distance_bound_km(th, limits)
    assert d <= bound
    # within 60 m of the geometric arc distance r (sec - 1): the bound is a tight one
    r = limits.min_turn_radius_km
    assert d >= r * (1 / math.cos(th / 2) - 1) - 0.06


def test_roll_rate_limited():
    limits = AirframeLimits(roll_rate_deg_s=90.0)
    _, roll, *_ = fly(ROUTE_KM, limits, duration_s=120)
    rate = np.abs(np.diff(roll)) / 0.02
    assert np.max(rate) <= math.radians(90.0) + 1e-9


def test_pitch_limit_holds_on_a_steep_climb():
    limits = AirframeLimits(max_pitch_deg=10.0)
    route = [(8.0, 8.0, 2.0), (12.0, 12.0, 3.5), (16.0, 16.0, 1.0)]  # ~15 and ~24 deg legs
    _xyz, _, pitch, reached, _ = fly(route, limits, duration_s=200)
    assert np.max(np.abs(pitch)) <= math.radians(10.0) + 1e-12
    assert np.max(np.abs(pitch)) == pytest.approx(math.radians(10.0))  # it had to saturate
    assert len(reached) == 3


def test_smaller_bank_limit_flies_wider_turns():
    wide = AirframeLimits(max_roll_deg=30.0)
    xyz, roll, *_ = fly(ROUTE_KM, wide)
    assert np.max(np.abs(roll)) <= math.radians(30.0) + 1e-12
    for i, d, bound in passing_report(xyz, ROUTE_KM, START, wide):
        assert d <= bound, i


def test_loiter_at_end_of_mission_circles_the_last_waypoint():
    limits = AirframeLimits()
    xyz, roll, _, _, g = fly(ROUTE_KM[:2], limits, duration_s=400)
    assert g.complete
    last = np.array(ROUTE_KM[1][:2])
    tail = xyz[-5000:, :2]  # the last 100 s
    d = np.linalg.norm(tail - last, axis=1)
    r = g.loiter_radius_km
    assert np.all(np.abs(d - r) < 0.05)
    assert np.max(np.abs(roll)) <= limits.max_roll_rad + 1e-12


def test_loiter_and_rtl_modes():
    limits = AirframeLimits()
    events = {}

    def on_step(t, fw, g):
        if t == pytest.approx(30.0, abs=0.005) and "loiter" not in events:
            events["loiter"] = fw.state.xyz_km
            g.set_mode(Mode.LOITER, fw.state)
        if t == pytest.approx(200.0, abs=0.005) and "rtl" not in events:
            events["rtl"] = fw.state.xyz_km
            g.set_mode(Mode.RTL, fw.state)

    xyz, roll, *_ = fly(ROUTE_KM, limits, duration_s=500, on_step=on_step)
    # loitering: between 100 and 200 s it stays within the loiter circle's diameter
    loiter = xyz[int(100 / 0.02):int(200 / 0.02), :2]
    span = np.linalg.norm(loiter - np.array(events["loiter"][:2]), axis=1)
    assert np.max(span) <= 2 * 1.25 * limits.min_turn_radius_km + 0.05
    # RTL: ends circling home (0, 0)
    tail = np.linalg.norm(xyz[-2500:, :2], axis=1)
    assert np.all(np.abs(tail - 1.25 * limits.min_turn_radius_km) < 0.1)
    assert np.max(np.abs(roll)) <= limits.max_roll_rad + 1e-12


def test_set_index_in_flight_goes_straight_to_the_new_item():
    limits = AirframeLimits()

    def on_step(t, fw, g):
        if t == pytest.approx(10.0, abs=0.005):
            g.set_index(2, fw.state)  # skip to the third waypoint

    _xyz, _, _, reached, _ = fly(ROUTE_KM, limits, duration_s=300, on_step=on_step)
    assert [s for _, s in reached] == [3, 4]


def test_turn_angle():
    assert turn_angle_rad((0, 0), (1, 0), (2, 0)) == pytest.approx(0.0)
    assert turn_angle_rad((0, 0), (1, 0), (1, 1)) == pytest.approx(math.pi / 2)
