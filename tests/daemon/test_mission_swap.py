"""build_mission / VehicleMission: the items a planned route becomes, and where each leg starts."""

from __future__ import annotations

import numpy as np
import pytest

from stealth_onboard.daemon.mission_swap import build_mission, mission_from_items
from stealth_onboard.scenario import Origin

ORIGIN = Origin(-35.3632621, 149.1652374, 584.0)
ROUTE = np.array([[5.0, 5.0, 2.0], [8.0, 6.0, 2.5], [11.0, 6.0, 3.0], [25.0, 25.0, 2.0]])


@pytest.mark.parametrize("home_first", [True, False])
def test_route_becomes_items_after_the_vehicles_own_position(home_first):
    m = build_mission(ROUTE, ORIGIN, home_first, home_lla=(-35.3632621, 149.1652374, 584.0))
    first = 1 if home_first else 0
    assert m.first_seq == first and len(m.items) == len(ROUTE) - 1 + first
    np.testing.assert_allclose(m.waypoints_km, ROUTE[1:], atol=2e-5)  # the 1e-7 deg grid
    # read back from the items, the same waypoints
    back = mission_from_items(m.items, ORIGIN, home_first)
    np.testing.assert_allclose(back.waypoints_km, m.waypoints_km, atol=1e-9)
    # legs: the first starts at the planned start, later ones at the waypoint before
    np.testing.assert_allclose(m.leg_start_km(first), ROUTE[0])
    np.testing.assert_allclose(m.leg_start_km(first + 2), m.waypoints_km[1])
    assert m.leg_start_km(None) is None and back.leg_start_km(first) is None
    np.testing.assert_allclose(m.remaining_km(first + 1), m.waypoints_km[1:])


def test_a_route_start_well_ahead_on_the_course_is_kept_as_its_first_waypoint():
    import math

    from stealth_onboard.daemon.mission_swap import build_mission, start_worth_keeping
    from stealth_onboard.scenario import Origin

    here, course = np.array([10.0, 10.0, 2.0]), math.radians(45.0)
    ahead = here + np.array([1.0, 1.0, 0.0])  # 1.41 km ahead on the course line
    assert start_worth_keeping(ahead, here, course, min_ahead_km=0.42)
    assert not start_worth_keeping(here + np.array([0.2, 0.2, 0]), here, course, 0.42)  # soon past
    assert not start_worth_keeping(here - np.array([1.0, 1.0, 0]), here, course, 0.42)  # behind
    assert not start_worth_keeping(ahead + np.array([0.5, -0.5, 0]), here, course, 0.42)  # off
    origin = Origin(-35.36, 149.16, 584.0)
    route = np.array([ahead, [14.0, 12.0, 2.5], [20.0, 20.0, 2.0]])
    kept = build_mission(route, origin, home_first=True, entry_km=ahead, here_km=here)
    plain = build_mission(route, origin, home_first=True)
    assert len(kept.waypoints_km) == 3 and len(plain.waypoints_km) == 2
    np.testing.assert_allclose(kept.waypoints_km, route, atol=1e-5)
    np.testing.assert_allclose(kept.start_km, here)  # its first leg starts at the vehicle
    np.testing.assert_allclose(plain.start_km, route[0])


def _flown(route, here, course, limits):
    """The track the SITL guidance flies on ``route`` from ``here`` on ``course``."""
    from sim.guidance import Guidance, NavItem
    from sim.vehicle import AirframeLimits, AirState, FixedWing

    air = AirframeLimits.from_vehicle_limits(limits)
    fw = FixedWing(AirState(*here, course), air)
    g = Guidance(air)
    g.set_mission([NavItem(i + 1, *w) for i, w in enumerate(route)], fw.state)
    xyz = []
    for _ in range(int(120.0 / 0.05)):
        out = g.update(fw.state)
        fw.roll_cmd_rad, fw.pitch_cmd_rad = out.roll_cmd_rad, out.pitch_cmd_rad
        xyz.append(fw.step(0.05).xyz_km)
    return np.array(xyz)


@pytest.mark.parametrize("turn_deg", [-50, -20, 35, 60])
def test_a_kept_start_is_uploaded_as_the_corner_of_the_planned_start_turn(turn_deg):
    import math

    from stealth_onboard.daemon.mission_swap import entry_corner
    from stealth_onboard.physics.limits import VehicleLimits
    from stealth_onboard.physics.trajectory import sample_route

    limits = VehicleLimits()
    here, course = np.array([5.0, 5.0, 2.0]), 0.0
    start = here + np.array([1.5, 0.0, 0.0])  # a resumed plan's start, 1.5 km ahead
    th = math.radians(turn_deg)
    w = start + np.array([9.0 * math.cos(th), 9.0 * math.sin(th), 0.5])
    planned = sample_route(np.array([start, w]), limits, 0.05, start_course_rad=course)
    corner = entry_corner(np.array([start, w]), here, course, limits)
    assert np.linalg.norm(corner[:2] - start[:2]) > 0.3  # ahead of the start, on the course
    assert abs(corner[1] - start[1]) < 1e-9
    assert start[2] < corner[2] < w[2]

    def off_km(route):  # how far the flown track strays from the planned one
        flown = _flown(route, here, course, limits)[:, :2]
        pts = planned.xyz_km[:, :2]
        return float(np.max(np.min(np.hypot(*(pts[:, None, :] - flown[None]).T), axis=0)))

    # flown through the corner, the track is the planned arc (late by the roll-in only);
    # flown through the start itself, the turn begins a lead early
    assert off_km([corner, w]) < 0.06
    assert off_km([start, w]) > 2 * off_km([corner, w]) + 0.03


def test_no_corner_without_a_turn_or_room_for_its_lead():
    from stealth_onboard.daemon.mission_swap import entry_corner
    from stealth_onboard.physics.limits import VehicleLimits

    limits = VehicleLimits()
    here = np.array([5.0, 5.0, 2.0])
    start = here + np.array([1.5, 0.0, 0.0])
    straight = np.array([start, start + np.array([9.0, 0.0, 0.0])])
    np.testing.assert_allclose(entry_corner(straight, here, 0.0, limits), start)
    # a 60 deg start turn onto a point 2.5 km away: its 1.14 km lead does not fit the
    # 1.73 km left from the corner (more than half of it)
    short = np.array([start, start + np.array([2.0, 1.5, 0.0])])
    np.testing.assert_allclose(entry_corner(short, here, 0.0, limits), start)


def test_the_first_waypoint_flown_to_is_the_first_not_yet_passed():
    import math

    from stealth_onboard.daemon.mission_swap import first_ahead

    route = np.array([[10.0, 10.0, 2.0], [13.0, 12.0, 2.0], [16.0, 16.0, 2.0]])
    east = 0.0
    assert first_ahead(route, (8.0, 10.0, 2.0), east) == 0  # short of it: as planned
    assert first_ahead(route, (11.0, 10.5, 2.0), east) == 1  # the upload took long: passed
    assert first_ahead(route, (17.0, 16.0, 2.0), east) == 2  # never past the last one
    # a first waypoint well to the side (a 60 deg start turn) is not "behind"
    side = np.array([[10.0 + 3 * math.cos(1.0), 10.0 + 3 * math.sin(1.0), 2.0],
                     [20.0, 20.0, 2.0]])
    assert first_ahead(side, (10.0, 10.0, 2.0), east) == 0
