"""The paper's models against hand-worked values (eq. 1-8)."""

import math

import numpy as np
import pytest

from stealth_onboard.physics import kinematics as K
from stealth_onboard.physics.radar import (
    accumulated_detection,
    accumulated_detection_over,
    c2_for_r50,
    detection_range_m,
    instantaneous_detection,
    range_for_probability,
)
from stealth_onboard.physics.rcs import ConstantRcs, EllipsoidRcs, TableRcs, ellipsoid_rcs

ABC = (0.3172, 0.1784, 1.003)


def test_compass_and_course_conventions():
    assert K.compass_deg_to_course(0.0) == pytest.approx(math.pi / 2)  # north = +y
    assert K.compass_deg_to_course(90.0) == pytest.approx(0.0)  # east = +x
    assert K.course_to_compass_deg(math.pi) == pytest.approx(270.0)
    assert K.course_to_compass_deg(K.compass_deg_to_course(123.4)) == pytest.approx(123.4)


def test_aspect_nose_on_broadside_tail():
    # radar at the origin, UAV at (10, 0): alpha = 0
    assert K.aspect_angle(10.0, 0.0, math.pi, 0.0, 0.0) == pytest.approx(0.0)  # flying at it
    assert abs(K.aspect_angle(10.0, 0.0, math.pi / 2, 0.0, 0.0)) == pytest.approx(math.pi / 2)
    assert abs(K.aspect_angle(10.0, 0.0, 0.0, 0.0, 0.0)) == pytest.approx(math.pi)  # tail-on


def test_slant_range_and_roll():
    assert K.slant_range(3.0, 4.0, 12.0, 0.0, 0.0) == pytest.approx(13.0)
    assert K.roll_from_normal_accel(K.G_M_S2) == pytest.approx(math.pi / 4)  # U = g: 45 deg
    v = 500 / 3.6
    assert K.min_turn_radius_m(v, math.radians(45)) == pytest.approx(v * v / K.G_M_S2)
    # a turn of radius r needs atan(v^2 / (g r)); at r_min that is the roll limit
    r = K.min_turn_radius_m(v, math.radians(30))
    assert K.roll_for_turn_radius(v, r) == pytest.approx(math.radians(30))
    assert K.normal_accel_for_turn(v, 0.1) == pytest.approx(v * 0.1)


def test_propagate_is_exact_circle():
    v = 500 / 3.6
    u = K.G_M_S2  # 45 deg bank
    s = K.KinematicState(0.0, 0.0, 2.0, 0.0, speed_m_s=v)
    r_km = v * v / u / 1000
    period = 2 * math.pi * v / u
    half = K.propagate(s, u, period / 2)
    assert half.x_km == pytest.approx(0.0, abs=1e-9)
    assert half.y_km == pytest.approx(2 * r_km)  # left turn (CCW) goes to +y
    assert half.roll_rad == pytest.approx(-math.pi / 4)  # a left turn: left wing down
    straight = K.propagate(s, 0.0, 10.0)
    assert straight.x_km == pytest.approx(v * 10 / 1000)


def test_ellipsoid_rcs_hand_values():
    a, b, c = ABC
    # nose-on: pi a^2 b^2 / c^2 = 0.0100 m^2; broadside level: pi b^2 c^2 / a^2 = 1.00 m^2
    assert ellipsoid_rcs(0.0, 0.0, a, b, c) == pytest.approx(math.pi * a**2 * b**2 / c**2)
    assert ellipsoid_rcs(0.0, 0.0, a, b, c) == pytest.approx(0.0100, rel=2e-2)
    assert ellipsoid_rcs(math.pi / 2, 0.0, a, b, c) == pytest.approx(1.00, rel=2e-2)
    # broadside at 90 deg bank: pi a^2 c^2 / b^2
    assert ellipsoid_rcs(math.pi / 2, math.pi / 2, a, b, c) == pytest.approx(
        math.pi * a**2 * c**2 / b**2)
    # a worked mid value: lambda = 30 deg, theta = 20 deg
    lam, th = math.radians(30), math.radians(20)
    den = (a**2 * math.sin(lam) ** 2 * math.cos(th) ** 2
           + b**2 * math.sin(lam) ** 2 * math.sin(th) ** 2 + c**2 * math.cos(lam) ** 2)
    assert ellipsoid_rcs(lam, th, a, b, c) == pytest.approx(math.pi * (a * b * c) ** 2 / den**2)


def test_ellipsoid_fast_path_matches_eq6():
    model = EllipsoidRcs(*ABC)
    lam = np.linspace(-math.pi, math.pi, 37)
    roll = np.linspace(-0.8, 0.8, 37)
    direct = model(lam, roll)
    fast = np.exp(model.log_rcs_from_cos2(np.cos(lam) ** 2, roll))
    np.testing.assert_allclose(fast, direct, rtol=1e-12)


def test_constant_and_table_rcs(tmp_path):
    assert ConstantRcs(0.5)(np.zeros(3), 0.0).tolist() == [0.5, 0.5, 0.5]
    path = tmp_path / "rcs.csv"
    rows = ["aspect_deg,roll_deg,rcs_m2"]
    for asp in (0, 90, 180):
        for roll in (-45, 0, 45):
            rows.append(f"{asp},{roll},{0.01 if asp != 90 else 1.0}")
    path.write_text("\n".join(rows) + "\n")
    table = TableRcs.from_csv(path)
    assert table(0.0, 0.0) == pytest.approx(0.01)
    assert table(math.pi / 2, 0.0) == pytest.approx(1.0)
    # halfway in aspect: linear in dB between -20 dBsm and 0 dBsm gives -10 dBsm
    assert table(math.radians(45), 0.0) == pytest.approx(0.1)
    # a half-turn table is mirrored: sigma(-90) = sigma(90)
    assert table(-math.pi / 2, 0.0) == pytest.approx(1.0)
    # roll outside the table is clamped
    assert table(math.pi / 2, math.radians(80)) == pytest.approx(1.0)


def test_table_rcs_rejects_incomplete_grid(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("aspect_deg,roll_deg,rcs_m2\n0,0,1\n90,0,1\n0,10,1\n")
    with pytest.raises(ValueError, match="full aspect x roll grid"):
        TableRcs.from_csv(path)


def test_eq7_instantaneous_detection():
    c1, r50 = 1.5, 20_000.0
    c2 = c2_for_r50(1.0, r50)
    assert instantaneous_detection(r50, 1.0, c1, c2) == pytest.approx(0.5)
    # hand value: R = 10 km, sigma = 0.5: x = c2 R^4 / sigma = (1/16) / 0.5 = 0.125
    expected = 1 / (1 + 0.125**c1)
    assert instantaneous_detection(10_000.0, 0.5, c1, c2) == pytest.approx(expected)
    assert instantaneous_detection(0.0, 1.0, c1, c2) == pytest.approx(1.0)
    assert instantaneous_detection(1e9, 1.0, c1, c2) == pytest.approx(0.0, abs=1e-20)
    assert range_for_probability(expected, 0.5, c1, c2) == pytest.approx(10_000.0)


def test_eq8_accumulated_detection():
    assert accumulated_detection(0.5, 3) == pytest.approx(1 - 0.5**3)
    assert accumulated_detection(0.2, 1) == pytest.approx(0.2)
    assert accumulated_detection(1.0, 3) == pytest.approx(1.0)
    p = np.array([0.1, 0.3, 0.5])
    assert accumulated_detection_over(p) == pytest.approx(1 - 0.9 * 0.7 * 0.5)
    with pytest.raises(ValueError):
        accumulated_detection(0.5, 0)
    c2 = c2_for_r50(1.0, 20_000.0)
    r = detection_range_m(1.0, 1.5, c2, scans=3, p_d=0.5)
    assert accumulated_detection(instantaneous_detection(r, 1.0, 1.5, c2), 3) == pytest.approx(0.5)
