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
    kept = build_mission(route, origin, home_first=True, keep_start=True)
    plain = build_mission(route, origin, home_first=True)
    assert len(kept.waypoints_km) == 3 and len(plain.waypoints_km) == 2
    np.testing.assert_allclose(kept.waypoints_km, route, atol=1e-5)
    assert kept.start_km is None  # its first leg starts wherever the vehicle is
    np.testing.assert_allclose(plain.start_km, route[0])
