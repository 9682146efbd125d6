"""stealth_onboard.mission.items and threat_zones: items from a route and from threats."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from stealth_onboard.geo import enu_km_to_geodetic, geodetic_to_enu_km
from stealth_onboard.mission.items import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MissionItem,
    altitude_reference,
    from_mission_item_int,
    int_frame,
    non_int_frame,
    quantize_deg,
    threat_fence_items,
    to_mission_item_int,
    waypoints_to_items,
)
from stealth_onboard.mission.threat_zones import detection_radius_for, worst_case_rcs_m2
from stealth_onboard.physics.radar import accumulated_detection, instantaneous_detection
from stealth_onboard.physics.rcs import ConstantRcs


def test_mission_item_is_a_frozen_keyword_dataclass():
    item = MissionItem(seq=0, command=16, frame=0, lat_deg=1.0, lon_deg=2.0, alt_m=3.0)
    assert item.autocontinue is True and item.current is False
    assert item.mission_type == MISSION_TYPE_MISSION
    assert item.params == (0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        item.seq = 1
    with pytest.raises(TypeError):
        MissionItem(0, 16, 0)  # keyword only


def test_frame_helpers():
    assert [non_int_frame(f) for f in (0, 3, 5, 6, 2)] == [0, 3, 0, 3, 2]
    assert [int_frame(f) for f in (0, 3, 5, 6, 2)] == [5, 6, 5, 6, 2]
    assert altitude_reference(MAV_FRAME_GLOBAL_INT) == "amsl"
    assert altitude_reference(MAV_FRAME_GLOBAL_RELATIVE_ALT) == "relative"
    assert altitude_reference(2) is None
    assert quantize_deg(45.123456789) == 45.1234568


def test_waypoints_with_home_ardupilot_style(scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin, acceptance_radius_m=120.0)
    assert len(items) == len(route_km) + 1
    assert [it.seq for it in items] == list(range(len(items)))
    home = items[0]
    o = scenario.origin
    assert (home.command, home.frame, home.current) == (MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL,
                                                        True)
    assert (home.lat_deg, home.lon_deg, home.alt_m) == (o.lat_deg, o.lon_deg, o.alt_m)
    for it, p in zip(items[1:], route_km, strict=True):
        assert it.command == MAV_CMD_NAV_WAYPOINT and it.frame == MAV_FRAME_GLOBAL
        assert not it.current and it.autocontinue and it.mission_type == MISSION_TYPE_MISSION
        assert it.param2 == 120.0
        lat, lon, alt = enu_km_to_geodetic(*p, o)
        assert it.lat_deg == pytest.approx(lat, abs=5e-8)
        assert it.lon_deg == pytest.approx(lon, abs=5e-8)
        assert it.alt_m == pytest.approx(alt, abs=1e-9)
        # degE7 rounding moves a point by about a centimetre at most
        back = np.array(geodetic_to_enu_km(it.lat_deg, it.lon_deg, it.alt_m, o))
        assert np.linalg.norm(back - p) < 2e-5  # km


def test_latitudes_are_on_the_degE7_grid(scenario, route_km):
    for it in waypoints_to_items(route_km, scenario.origin):
        assert round(it.lat_deg * 1e7) / 1e7 == it.lat_deg
        assert round(it.lon_deg * 1e7) / 1e7 == it.lon_deg


def test_relative_frame_is_above_home_and_no_home_is_px4_style(scenario, route_km):
    amsl = waypoints_to_items(route_km, scenario.origin)
    rel = waypoints_to_items(route_km, scenario.origin, frame="relative", home=False,
                             int_frames=True)
    assert len(rel) == len(route_km)
    assert rel[0].seq == 0 and rel[0].current and not any(it.current for it in rel[1:])
    assert {it.frame for it in rel} == {MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
    for a, r in zip(amsl[1:], rel, strict=True):
        assert r.alt_m == pytest.approx(a.alt_m - scenario.origin.alt_m)
        assert (r.lat_deg, r.lon_deg) == (a.lat_deg, a.lon_deg)


def test_home_can_be_elsewhere(scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin, frame="relative",
                               home_lla=(-35.30, 149.20, 600.0))
    assert (items[0].lat_deg, items[0].lon_deg, items[0].alt_m) == (-35.30, 149.20, 600.0)
    _, _, alt = enu_km_to_geodetic(*route_km[0], scenario.origin)
    assert items[1].alt_m == pytest.approx(alt - 600.0)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((0, 3)), "shape"), (np.zeros((3, 2)), "shape"),
    (np.array([[0, 0, 1], [1, np.nan, 1]]), r"waypoints_km\[1\]"),
])
def test_bad_routes_are_refused(scenario, bad, match):
    with pytest.raises(ValueError, match=match):
        waypoints_to_items(bad, scenario.origin)


def test_bad_options_are_refused(scenario, route_km):
    with pytest.raises(ValueError, match="frame"):
        waypoints_to_items(route_km, scenario.origin, frame="agl")
    with pytest.raises(ValueError, match="acceptance_radius_m"):
        waypoints_to_items(route_km, scenario.origin, acceptance_radius_m=-1.0)


def test_threat_fence_items(scenario):
    radius_for = detection_radius_for(scenario)
    fence = threat_fence_items(scenario.threats, scenario.origin, radius_for)
    assert len(fence) == len(scenario.threats)
    for i, (f, t) in enumerate(zip(fence, scenario.threats, strict=True)):
        assert f.seq == i and f.command == MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        assert f.mission_type == MISSION_TYPE_FENCE and f.frame == MAV_FRAME_GLOBAL
        assert f.param1 == pytest.approx(radius_for(t))
        lat, lon, _ = enu_km_to_geodetic(t.x_km, t.y_km, t.z_km, scenario.origin)
        assert (f.lat_deg, f.lon_deg) == pytest.approx((lat, lon), abs=5e-8)


def test_fence_radius_must_be_positive(scenario):
    with pytest.raises(ValueError, match="T1"):
        threat_fence_items(scenario.threats[:1], scenario.origin, lambda t: 0.0)


def test_detection_radius_is_where_eq8_gives_p_d(scenario):
    threat = scenario.threats[0]
    sigma = worst_case_rcs_m2(scenario.rcs, scenario.limits.max_roll_rad)
    for p_d in (0.1, 0.5, 0.9):
        r = detection_radius_for(scenario, p_d=p_d)(threat)
        p = accumulated_detection(instantaneous_detection(r, sigma, threat.c1, threat.c2),
                                  scenario.scans)
        assert float(p) == pytest.approx(p_d, rel=1e-9)
    near = detection_radius_for(scenario, p_d=0.9)(threat)
    far = detection_radius_for(scenario, p_d=0.1)(threat)
    assert near < far


def test_worst_case_rcs():
    assert worst_case_rcs_m2(ConstantRcs(2.5), 0.5) == pytest.approx(2.5)
    from stealth_onboard.physics.rcs import EllipsoidRcs

    ell = EllipsoidRcs(0.3172, 0.1784, 1.003)
    roll = np.deg2rad(45.0)
    # the ellipsoid's largest RCS within +-45 deg of roll is broadside at the roll limit
    assert worst_case_rcs_m2(ell, roll) == pytest.approx(float(ell(np.pi / 2, roll)))
    assert worst_case_rcs_m2(ell, roll) > float(ell(np.pi / 2, 0.0))


@pytest.mark.sil  # starts a Python process
def test_items_module_does_not_import_pymavlink():
    code = ("import sys, stealth_onboard.mission, stealth_onboard.mission.export; "
            "sys.exit('pymavlink' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_link_layer_item_int_conversion(scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin, frame="relative")
    fence = threat_fence_items(scenario.threats, scenario.origin, lambda t: 1000.0)
    for it in (*items, *fence):
        msg = to_mission_item_int(it, target_system=1, target_component=1)
        assert msg.frame == int_frame(it.frame) and msg.target_system == 1
        back = from_mission_item_int(msg)
        assert dataclasses.replace(back, frame=it.frame) == it
