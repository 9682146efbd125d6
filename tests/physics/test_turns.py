"""physics/turns.py against the formulas it replaced and against check_route's judgement."""

import math

import numpy as np
import pytest

from stealth_onboard.physics import turns as T
from stealth_onboard.physics.kinematics import G_M_S2, min_turn_radius_m
from stealth_onboard.physics.limits import VehicleLimits, check_route


@pytest.mark.parametrize("speed_km_h,bank_deg", [(400, 30), (500, 45), (700, 30), (700, 45)])
def test_radius_and_bank_are_eq_5_and_its_inverse(speed_km_h, bank_deg):
    v, bank = speed_km_h / 3.6, math.radians(bank_deg)
    r = T.turn_radius_km(v, bank, G_M_S2)
    assert r == pytest.approx(v * v / (G_M_S2 * math.tan(bank)) / 1000.0, rel=1e-12)
    assert min_turn_radius_m(v, bank) == pytest.approx(1000.0 * r, rel=1e-12)
    assert VehicleLimits(speed_m_s=v, max_roll_deg=bank_deg).min_turn_radius_km == \
        pytest.approx(r, rel=1e-12)
    assert T.bank_for_radius_rad(v, r, G_M_S2) == pytest.approx(bank, rel=1e-12)
    # the paper's airframe: 500 km/h at 45 deg, r_min 1.97 km; 700 km/h at 30 deg: 6.68 km
    if (speed_km_h, bank_deg) == (500, 45):
        assert r == pytest.approx(1.967, abs=1e-3)
    if (speed_km_h, bank_deg) == (700, 30):
        assert r == pytest.approx(6.678, abs=1e-3)


def test_lead_max_turn_and_shortest_leg_are_one_relation():
    r = np.array([1.97, 6.68, 3.0])
    turn = np.radians([60.0, 30.0, 45.0])
    lead = T.lead_km(r, turn)
    np.testing.assert_allclose(lead, r * np.tan(turn / 2), rtol=1e-12)
    np.testing.assert_allclose(T.lead_km(r, -turn), lead, rtol=1e-12)  # either side
    np.testing.assert_allclose(T.shortest_leg_km(r, turn), 2 * lead, rtol=1e-12)
    # the largest turn on two legs of the shortest length is the turn itself
    leg = T.shortest_leg_km(r, turn)
    np.testing.assert_allclose(T.max_turn_rad(r, leg, leg + 5.0), turn, rtol=1e-12)
    np.testing.assert_allclose(T.radius_for_lead_km(lead, turn), r, rtol=1e-12)
    np.testing.assert_allclose(T.arc_length_km(r, turn), r * turn, rtol=1e-12)
    assert T.lead_km(2.0, 0.0) == 0.0 and np.isinf(T.radius_for_lead_km(1.0, 0.0))


def test_straight_on_threshold_is_half_a_degree():
    assert math.isclose(T.STRAIGHT_ON_RAD, math.radians(0.5), rel_tol=1e-12)
    assert T.is_straight_on(math.radians(0.49)) and not T.is_straight_on(math.radians(0.51))


def test_turn_fits_is_check_routes_judgement():
    """Random three-waypoint routes: turn_fits on their geometry says 'flyable' exactly when
    check_route finds no roll breach at the middle waypoint."""
    rng = np.random.default_rng(7)
    lim = VehicleLimits(speed_m_s=700 / 3.6, max_roll_deg=30.0, max_heading_change_deg=180.0)
    r = lim.min_turn_radius_km
    agree = fits_seen = 0
    for _ in range(400):
        a, b = rng.uniform(0.5, 15.0, 2)
        turn = rng.uniform(-math.pi + 0.01, math.pi - 0.01)
        wp = np.array([[0.0, 0.0, 1.0], [a, 0.0, 1.0],
                       [a + b * math.cos(turn), b * math.sin(turn), 1.0]])
        bad = any(v.kind == "turn" for v in check_route(wp, lim))
        fits = bool(T.turn_fits(r, turn, a, b))
        # the reference, written out: the arc that fits in half of the shorter leg has radius
        # min(a, b) / 2 / tan(|turn| / 2); flyable when that is r_min or more
        need_r = min(a, b) / 2 / math.tan(abs(turn) / 2)
        assert fits == (need_r >= r - 1e-9), (a, b, math.degrees(turn))
        assert fits == (not bad), (a, b, math.degrees(turn))
        agree += 1
        fits_seen += fits
    assert agree == 400 and 50 < fits_seen < 350  # both answers were exercised


def test_turn_fits_at_the_edge():
    r, turn = 6.0, math.radians(40.0)
    leg = float(T.shortest_leg_km(r, turn))
    assert T.turn_fits(r, turn, leg, leg)
    assert not T.turn_fits(r, turn, leg * 0.999, leg)
    assert not T.turn_fits(r, math.pi, 1e6, 1e6)  # a reversal never fits
    assert T.turn_fits(r, math.radians(0.3), 1e-6, 1e-6)  # straight on: no lead


def test_start_arc_matches_the_scalar_turn_to_point():
    rng = np.random.default_rng(3)
    r = 2.5
    courses = rng.uniform(-math.pi, math.pi, 200)
    lengths = rng.uniform(0.5, 12.0, 200)
    s, c_t = T.start_arc(np.zeros(3), 0.3, courses, lengths, r)
    checked = 0
    for c, L, si, ci in zip(courses, lengths, s, c_t, strict=True):
        w = L * np.array([math.cos(c), math.sin(c)])
        arc = T.turn_to_point((0.0, 0.0), 0.3, w, r, min_turn_rad=T.STRAIGHT_ON_RAD)
        if arc is None:
            assert si < 0 or abs(ci - c) < 1e-12
            continue
        tan_pt = np.asarray(arc.tangent)
        assert si == pytest.approx(float(np.hypot(*(w - tan_pt))), abs=1e-9)
        checked += 1
    assert checked > 100
