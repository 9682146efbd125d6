"""The detection chain, the limit checks (eq. 3-5) and the flown-track model."""

import math

import numpy as np
import pytest

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.fusion import rank_k_bruteforce
from stealth_onboard.physics.limits import VehicleLimits, check_route, check_track
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import ConstantRcs, EllipsoidRcs
from stealth_onboard.physics.trajectory import sample_route

LIM = VehicleLimits()


def _net(n=5, rcs=None, seed=0):
    rng = np.random.default_rng(seed)
    sites = tuple(RadarSite(f"R{i}", *rng.uniform(0, 25, 2), 0.0, 1.5, c2_for_r50(1.0, 15e3))
                  for i in range(n))
    return NettedRadar(sites, rcs or EllipsoidRcs(0.3172, 0.1784, 1.003), scans=3)


def test_fast_and_detailed_chains_agree():
    net = _net(9)
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(0, 25, (500, 2)), rng.uniform(0, 3, 500)]
    course, roll = rng.uniform(-math.pi, math.pi, 500), rng.uniform(-0.8, 0.8, 500)
    d = net.detail(pts, course, roll)
    np.testing.assert_allclose(net.p_net(pts, course, roll), d.p_net, atol=1e-12)


def test_inactive_radars_neither_detect_nor_count():
    # five radars, the inactive one on top of the point: counted, it would raise K0 from
    # ceil(1.5 sqrt 4) = 3 to ceil(1.5 sqrt 5) = 4; detecting, it would add a sure detection
    sites = (*_net(4, ConstantRcs(1.0)).sites,
             RadarSite("NEAR", 12.0, 12.0, 0.0, 1.5, c2_for_r50(1.0, 15e3)))
    net = NettedRadar(sites, ConstantRcs(1.0), scans=3)
    pt = np.array([[12.0, 12.0, 2.0]])
    active = np.array([True, True, True, True, False])
    d = net.detail(pt, 0.0, 0.0)
    assert d.p_d[0, 4] > 0.99  # it would detect
    assert d.k0[0] == 4 and net.detail(pt, 0.0, 0.0, active).k0[0] == 3
    p = net.p_net(pt, 0.0, 0.0, active)
    assert p[0] == pytest.approx(rank_k_bruteforce(d.p_d[0, :4], 3), rel=1e-12)
    assert p[0] != pytest.approx(rank_k_bruteforce(d.p_d[0, :4], 4), rel=1e-3)
    assert p[0] != pytest.approx(rank_k_bruteforce(d.p_d[0], 3), rel=1e-3)
    assert net.p_net(pt, 0.0, 0.0, np.zeros(5, bool))[0] == 0.0
    # farther off, the inactive radar detects now and then: a mask ignored altogether
    # (it counted and detecting, K0 4 over five) gives another P_Net, which the sure
    # detection above hides (P(>= 4 of 5) = P(>= 3 of 4) when one of the five is certain)
    far = np.array([[12.0, 30.0, 2.0]])
    d = net.detail(far, 0.0, 0.0)
    assert 0.05 < d.p_d[0, 4] < 0.95 and d.k0[0] == 4
    p = net.p_net(far, 0.0, 0.0, active)
    assert p[0] == pytest.approx(rank_k_bruteforce(d.p_d[0, :4], 3), rel=1e-12)
    assert p[0] != pytest.approx(rank_k_bruteforce(d.p_d[0], 4), rel=1e-3)


def test_heading_change_and_pitch_violations_are_located():
    wp = np.array([[0, 0, 2], [5, 0, 2], [5, 5, 2], [10, 5, 2], [10.5, 5, 3]])
    v = check_route(wp, LIM)
    kinds = [(x.kind, x.index) for x in v]
    assert ("heading_change", 1) in kinds and ("heading_change", 2) in kinds
    assert ("pitch", 3) in kinds  # atan(1 / 0.5) = 63.4 deg > 60
    pitch = next(x for x in v if x.kind == "pitch")
    assert pitch.value == pytest.approx(math.degrees(math.atan2(1, 0.5)))
    assert pitch.excess == pytest.approx(pitch.value - 60)


def test_turn_flyability_uses_lead_distance():
    r_min = LIM.min_turn_radius_km
    lead_60 = r_min * math.tan(math.radians(30))
    turn = [[0, 0, 2], [3, 0, 2], [3 + 3 * math.cos(math.radians(60)),
                                   3 * math.sin(math.radians(60)), 2]]
    assert 2 * lead_60 <= 3.0 and not check_route(turn, LIM)  # fits in half of a 3 km leg
    short = [[0, 0, 2], [2, 0, 2], [2 + 2 * math.cos(math.radians(60)),
                                    2 * math.sin(math.radians(60)), 2]]
    v = check_route(short, LIM)
    assert [x.kind for x in v] == ["turn"] and v[0].value > 45.0


def test_start_course_adds_the_first_turn():
    wp = [[0, 0, 2], [0, 5, 2]]  # due north
    assert check_route(wp, LIM, start_course_rad=math.pi / 2) == []
    v = check_route(wp, LIM, start_course_rad=0.0)  # facing east: a 90 deg turn at the start
    assert v and v[0].kind == "heading_change" and v[0].index == 0


def test_track_roll_check():
    xyz = np.array([[0, 0, 2], [0.1, 0, 2], [0.2, 0, 2]])
    v = check_track(xyz, np.radians([0, 50, 0]), LIM)
    assert [x.kind for x in v] == ["roll"] and v[0].index == 1


def test_sampled_track_spacing_roll_and_waypoints():
    wp = np.array([[5, 5, 2], [8, 5, 2], [10, 8, 2.5], [10, 12, 2.5], [14, 12, 2]])
    tr = sample_route(wp, LIM, spacing_km=0.1)
    assert np.linalg.norm(np.diff(tr.xyz_km, axis=0), axis=1).max() <= 0.1 + 1e-9
    assert np.abs(tr.roll_rad).max() == pytest.approx(math.radians(45))
    assert tr.xyz_km[0] == pytest.approx(wp[0]) and tr.xyz_km[-1] == pytest.approx(wp[-1])
    # the track cuts each corner by at most r_min (1 / cos(turn / 2) - 1)
    for i in range(1, len(wp) - 1):
        a, b = wp[i] - wp[i - 1], wp[i + 1] - wp[i]
        turn = math.acos(np.dot(a[:2], b[:2]) / np.linalg.norm(a[:2]) / np.linalg.norm(b[:2]))
        bound = LIM.min_turn_radius_km * (1 / math.cos(turn / 2) - 1)
        dmin = np.min(np.linalg.norm(tr.xyz_km[:, :2] - wp[i, :2], axis=1))
        assert dmin <= bound + 0.06
    assert tr.t_s[-1] == pytest.approx(tr.s_km[-1] * 1000 / LIM.speed_m_s)


@pytest.mark.parametrize("course_deg", [90.0, -90.0, 45.0, 150.0])
def test_track_starts_with_the_turn_from_the_vehicle_course(course_deg):
    wp = np.array([[0, 0, 2], [6, 0, 2], [9, 4, 2]])
    c0 = math.radians(course_deg)
    tr = sample_route(wp, LIM, spacing_km=0.1, start_course_rad=c0)
    assert tr.course_rad[0] == pytest.approx(c0)
    assert tr.xyz_km[0] == pytest.approx(wp[0]) and tr.xyz_km[-1] == pytest.approx(wp[-1])
    assert np.linalg.norm(np.diff(tr.xyz_km, axis=0), axis=1).max() <= 0.1 + 1e-9
    # the first samples are on the arc: banked at the roll limit
    assert abs(tr.roll_rad[1]) == pytest.approx(LIM.max_roll_rad)
    # the flown direction never jumps by more than the arc's step angle
    d = np.diff(tr.xyz_km[:, :2], axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    step_angle = 0.1 / LIM.min_turn_radius_km
    jumps = np.abs(np.diff(heading))
    assert jumps[: len(jumps) // 3].max() <= step_angle * 1.5 + 1e-6
    assert np.all(np.diff(tr.t_s) > 0)


def test_track_spacing_bound_holds_on_random_3d_routes():
    rng = np.random.default_rng(3)
    for _ in range(200):
        wp = np.c_[rng.uniform(0, 25, (5, 2)), rng.uniform(0, 3, 5)]
        for c0 in (None, rng.uniform(-math.pi, math.pi)):
            tr = sample_route(wp, LIM, spacing_km=0.1, start_course_rad=c0)
            assert np.linalg.norm(np.diff(tr.xyz_km, axis=0), axis=1).max() <= 0.1 + 1e-9
            assert tr.xyz_km[-1] == pytest.approx(wp[-1])
            assert np.all(np.diff(tr.t_s) > 0)


def test_check_route_with_start_course_agrees_with_the_flown_track():
    """Whenever check_route (with the vehicle's start course) finds nothing, the track
    sample_route flies never banks past the limit: the start turn shortens the first leg, and
    the next turn must fit what is left (a breach check_route once missed)."""
    rng = np.random.default_rng(11)
    clean = 0
    for _ in range(400):
        wp = np.c_[np.cumsum(rng.uniform(-1, 4, (4, 2)), axis=0), np.full(4, 2.0)]
        c0 = float(np.arctan2(*(wp[1, :2] - wp[0, :2])[::-1]) + rng.uniform(-1.0, 1.0))
        if check_route(wp, LIM, start_course_rad=c0):
            continue
        clean += 1
        tr = sample_route(wp, LIM, start_course_rad=c0)
        assert np.degrees(np.abs(tr.roll_rad)).max() <= LIM.max_roll_deg + 1e-6
    assert clean > 40  # the property was exercised


def test_start_turn_that_leaves_no_room_for_the_next_turn_is_reported():
    # first leg 3 km due east, then a 52 deg left turn; the vehicle arrives on a course 45 deg
    # right of the first leg: its start turn eats into the first leg and steepens the next turn
    wp = np.array([[0, 0, 2], [3, 0, 2], [3 + 3 * math.cos(math.radians(52)),
                                          3 * math.sin(math.radians(52)), 2]])
    assert check_route(wp, LIM, start_course_rad=0.0) == []
    v = check_route(wp, LIM, start_course_rad=math.radians(-45))
    turn = [x for x in v if x.kind == "turn"]
    assert turn and turn[0].index == 1
    flown = sample_route(wp, LIM, start_course_rad=math.radians(-45))
    assert np.degrees(np.abs(flown.roll_rad)).max() == pytest.approx(turn[0].value, abs=0.5)
    # a second waypoint inside the turn circle cannot be reached by a turn at the limit
    v = check_route(wp, LIM, start_course_rad=math.radians(-120))
    assert any(x.kind == "turn" and x.index == 0 for x in v)


def test_a_start_turn_that_leaves_the_region_is_reported():
    # the replay's case: near the east edge on a course of 44 deg, straight for a goal
    # 12 km north; the start turn swings 0.4 km past x = 25 before heading north, though
    # both waypoints are inside
    from stealth_onboard.scenario import Region

    region = Region((0.0, 25.0), (0.0, 25.0), (0.0, 3.0))
    wp = np.array([[24.81, 13.14, 3.0], [25.0, 25.0, 2.0]])
    v = check_route(wp, LIM, region, start_course_rad=math.radians(44.0))
    assert [x.kind for x in v] == ["region"] and v[0].index == 0
    flown = sample_route(wp, LIM, spacing_km=0.05, start_course_rad=math.radians(44.0))
    assert v[0].value == pytest.approx(flown.xyz_km[:, 0].max() - 25.0, abs=0.01)
    assert v[0].value > 0.3
    # turning away from the edge, or no turn at all: inside
    assert check_route(wp, LIM, region, start_course_rad=math.radians(100.0)) == []
    assert check_route([[24.0, 13.0, 3.0], [24.0, 20.0, 3.0]], LIM, region,
                       start_course_rad=math.pi / 2) == []
