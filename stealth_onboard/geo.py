"""Local ENU kilometres <-> WGS84 geodetic coordinates, through pymap3d.

The planner works in a local Cartesian frame: x east, y north, z up, in km, tangent to the WGS84
ellipsoid at the scenario's :class:`~stealth_onboard.scenario.Origin`. Ground stations and
autopilots want latitude, longitude and altitude. The conversion is pymap3d's exact
``enu2geodetic`` / ``geodetic2enu`` (through ECEF, on the WGS84 ellipsoid): no flat-earth
approximation and no hand-written ellipsoid formulas here.

Altitude reference: the origin's ``alt_m`` is metres AMSL and is handed to pymap3d as the
origin's height, so every altitude these functions return or take is in the origin's reference
(AMSL), assuming the geoid undulation is the same over the whole region (it changes by well under
a metre over tens of km). Because the frame is a tangent plane, a point at constant ``z`` is
*higher* above the ellipsoid the further it is from the origin: about d^2 / (2 R), i.e. 8 m at
10 km, 49 m at 25 km, 196 m at 50 km. That is geometry, not an error: the radar ranges of the
physics are computed in this same Cartesian frame.

Functions work on scalars (returning Python floats) and on numpy arrays of broadcastable shapes
(returning arrays of the broadcast shape), like pymap3d's.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pymap3d

__all__ = ["GeodeticOrigin", "enu_km_to_geodetic", "geodetic_to_enu_km"]


class GeodeticOrigin(Protocol):
    """Anything with the fields of :class:`stealth_onboard.scenario.Origin`."""

    @property
    def lat_deg(self) -> float: ...  # WGS84 latitude, degrees

    @property
    def lon_deg(self) -> float: ...  # WGS84 longitude, degrees

    @property
    def alt_m(self) -> float: ...  # metres AMSL


def _out(values, scalar: bool):
    if scalar:
        return tuple(float(v) for v in values)
    return tuple(np.asarray(v, dtype=float) for v in values)


def _broadcast(*values) -> list[np.ndarray]:
    # pymap3d wants same-shaped inputs; copies so that it never writes into the caller's arrays.
    return [np.array(v, dtype=float) for v in np.broadcast_arrays(*values)]


def _all_scalar(*values) -> bool:
    return all(np.ndim(v) == 0 for v in values)


def enu_km_to_geodetic(x_km, y_km, z_km, origin: GeodeticOrigin):
    """Local ENU position -> WGS84 geodetic.

    Parameters: ``x_km`` east, ``y_km`` north, ``z_km`` up, kilometres in the local tangent
    frame of ``origin`` (scalars or arrays).

    Returns ``(lat_deg, lon_deg, alt_m)``: WGS84 latitude and longitude in degrees, altitude in
    metres in the origin's reference (AMSL): ``origin.alt_m + 1000 z_km`` at the origin, plus the
    rise of the tangent plane above the ellipsoid away from it.
    """
    scalar = _all_scalar(x_km, y_km, z_km)
    e_m, n_m, u_m = (a * 1000.0 for a in _broadcast(x_km, y_km, z_km))
    lat, lon, alt = pymap3d.enu2geodetic(e_m, n_m, u_m, origin.lat_deg, origin.lon_deg,
                                         origin.alt_m, deg=True)
    return _out((lat, lon, alt), scalar)


def geodetic_to_enu_km(lat_deg, lon_deg, alt_m, origin: GeodeticOrigin):
    """WGS84 geodetic -> local ENU position.

    Parameters: ``lat_deg``, ``lon_deg`` WGS84 degrees; ``alt_m`` metres in the origin's
    reference (AMSL) (scalars or arrays).

    Returns ``(x_km, y_km, z_km)``: east, north, up in kilometres in the local tangent frame of
    ``origin``. Inverse of :func:`enu_km_to_geodetic`.
    """
    scalar = _all_scalar(lat_deg, lon_deg, alt_m)
    lat, lon, alt = _broadcast(lat_deg, lon_deg, alt_m)
    e_m, n_m, u_m = pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg,
                                         origin.alt_m, deg=True)
    return _out((np.asarray(e_m) / 1000.0, np.asarray(n_m) / 1000.0, np.asarray(u_m) / 1000.0),
                scalar)
