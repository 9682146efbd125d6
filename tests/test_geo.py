"""stealth_onboard.geo: local ENU km <-> WGS84 through pymap3d."""

import math

import numpy as np
import pytest

from stealth_onboard.geo import enu_km_to_geodetic, geodetic_to_enu_km
from stealth_onboard.scenario import Origin

CMAC = Origin(-35.3632621, 149.1652374, 584.0)  # the scenarios' origin (ArduPilot SITL's CMAC)
ZERMATT = Origin(46.017, 7.750, 1673.0)


def test_origin_maps_to_zero():
    assert enu_km_to_geodetic(0.0, 0.0, 0.0, CMAC) == pytest.approx(
        (CMAC.lat_deg, CMAC.lon_deg, CMAC.alt_m), abs=1e-9)
    assert geodetic_to_enu_km(CMAC.lat_deg, CMAC.lon_deg, CMAC.alt_m, CMAC) == pytest.approx(
        (0.0, 0.0, 0.0), abs=1e-12)


def test_scalars_give_python_floats():
    out = enu_km_to_geodetic(1.0, 2.0, 0.5, CMAC)
    assert all(type(v) is float for v in out)
    back = geodetic_to_enu_km(*out, CMAC)
    assert all(type(v) is float for v in back)


@pytest.mark.parametrize("origin", [CMAC, ZERMATT, Origin(0.0, 0.0, 0.0),
                                    Origin(78.2, 15.6, 10.0), Origin(-33.9, -70.6, 520.0)])
def test_round_trip_arrays(origin):
    rng = np.random.default_rng(7)
    p = rng.uniform([-60, -60, -0.5], [60, 60, 12], size=(200, 3))
    lla = enu_km_to_geodetic(p[:, 0], p[:, 1], p[:, 2], origin)
    assert all(isinstance(v, np.ndarray) and v.shape == (200,) for v in lla)
    back = np.column_stack(geodetic_to_enu_km(*lla, origin))
    np.testing.assert_allclose(back, p, atol=1e-9)  # km: 1 micrometre


def test_round_trip_geodetic_side():
    lat = np.array([-35.30, -35.20, -35.36])
    lon = np.array([149.20, 149.40, 149.17])
    alt = np.array([600.0, 2500.0, 584.0])
    back = enu_km_to_geodetic(*geodetic_to_enu_km(lat, lon, alt, CMAC), CMAC)
    np.testing.assert_allclose(back[0], lat, atol=1e-11)
    np.testing.assert_allclose(back[1], lon, atol=1e-11)
    np.testing.assert_allclose(back[2], alt, atol=1e-6)


def test_broadcasting_and_shapes():
    x = np.array([[1.0, 2.0], [3.0, 4.0]])
    lat, lon, alt = enu_km_to_geodetic(x, 0.0, 2.0, CMAC)
    assert lat.shape == lon.shape == alt.shape == (2, 2)
    x_back, y_back, z_back = geodetic_to_enu_km(lat, lon, alt, CMAC)
    np.testing.assert_allclose(x_back, x, atol=1e-9)
    np.testing.assert_allclose(y_back, 0.0, atol=1e-9)
    np.testing.assert_allclose(z_back, 2.0, atol=1e-9)


def test_inputs_not_modified():
    x = np.array([1.0, 2.0])
    enu_km_to_geodetic(x, x, x, CMAC)
    np.testing.assert_array_equal(x, [1.0, 2.0])


def test_reference_matterhorn_from_zermatt():
    """MathWorks' geodetic2enu example (WGS84, metres): Matterhorn seen from Zermatt is
    (-7134.8, -4556.3, 2852.4) m, printed to 5 significant figures."""
    x, y, z = geodetic_to_enu_km(45.976, 7.658, 4531.0, ZERMATT)
    assert (x * 1000, y * 1000, z * 1000) == pytest.approx((-7134.8, -4556.3, 2852.4), abs=0.06)
    lat, lon, alt = enu_km_to_geodetic(-7.1348, -4.5563, 2.8524, ZERMATT)
    assert (lat, lon) == pytest.approx((45.976, 7.658), abs=1e-6)
    assert alt == pytest.approx(4531.0, abs=0.1)


def _ecef_wgs84(lat_deg, lon_deg, h_m):
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    return np.array([(n + h_m) * math.cos(lat) * math.cos(lon),
                     (n + h_m) * math.cos(lat) * math.sin(lon),
                     (n * (1 - e2) + h_m) * math.sin(lat)])


def test_cross_check_against_independent_ecef_formulas():
    """The textbook WGS84 geodetic -> ECEF -> ENU chain, written out here for the test only."""
    lat, lon, h = -35.20, 149.40, 2500.0
    d = _ecef_wgs84(lat, lon, h) - _ecef_wgs84(CMAC.lat_deg, CMAC.lon_deg, CMAC.alt_m)
    p, q = math.radians(CMAC.lat_deg), math.radians(CMAC.lon_deg)
    rot = np.array([[-math.sin(q), math.cos(q), 0.0],
                    [-math.sin(p) * math.cos(q), -math.sin(p) * math.sin(q), math.cos(p)],
                    [math.cos(p) * math.cos(q), math.cos(p) * math.sin(q), math.sin(p)]])
    expected_km = rot @ d / 1000.0
    assert geodetic_to_enu_km(lat, lon, h, CMAC) == pytest.approx(tuple(expected_km), abs=1e-9)


def test_one_km_north_is_about_a_hundred_and_eleventh_of_a_degree():
    # Meridian arc at 35 deg S: about 110.95 km per degree of latitude.
    lat, lon, _ = enu_km_to_geodetic(0.0, 1.0, 0.0, CMAC)
    assert (lat - CMAC.lat_deg) == pytest.approx(1 / 110.95, rel=1e-3)
    assert lon == pytest.approx(CMAC.lon_deg, abs=1e-12)


def test_tangent_plane_rises_above_the_ellipsoid_away_from_the_origin():
    # Constant z in the local frame is d^2 / (2 R) higher at distance d: ~49 m at 25 km.
    _, _, alt = enu_km_to_geodetic(25.0, 0.0, 0.0, CMAC)
    assert alt - CMAC.alt_m == pytest.approx(25_000.0**2 / (2 * 6_371_000.0), rel=0.01)
