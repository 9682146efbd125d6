"""Flight limits of eq. 3-5, checked on routes and tracks.

Two kinds of input:

- a **waypoint route** (what a planner produces and an autopilot flies): eq. 3 at each interior
  waypoint, eq. 4 on each leg, and eq. 5 as *turn flyability*: an autopilot turning at the bank
  limit theta_max flies an arc of radius r_min = v^2 / (g tan theta_max) that starts
  r_min tan(turn / 2) before the waypoint (the lead distance); the turn is flyable within the
  roll limit when that lead fits in half of each leg beside it. Otherwise the bank the turn
  would need to fit is reported.
- a **sampled track** of points (a flown or densely sampled route): eq. 3 between consecutive
  points, eq. 4 between consecutive points and eq. 5 on the roll at each point.

Every breach is a :class:`Violation` naming the kind, where (index, position) and by how much.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from .kinematics import G_M_S2, roll_for_turn_radius, wrap_pi
from .turns import (
    STRAIGHT_ON_RAD,
    lead_km,
    radius_for_lead_km,
    turn_fits,
    turn_radius_km,
    turn_to_point,
)


@dataclass(frozen=True, slots=True)
class VehicleLimits:
    """Speed and the attitude limits of eq. 3-5 (defaults: the paper's section V)."""

    speed_m_s: float = 500.0 / 3.6
    max_heading_change_deg: float = 60.0  # phi_max, eq. 3, per waypoint
    max_pitch_deg: float = 60.0  # beta_max, eq. 4
    max_roll_deg: float = 45.0  # theta_max = atan(U / g), eq. 5
    g_m_s2: float = G_M_S2

    @property
    def max_roll_rad(self) -> float:
        return float(np.deg2rad(self.max_roll_deg))

    @property
    def max_normal_accel_m_s2(self) -> float:
        """U of eq. 5: the normal acceleration at the roll limit, m/s^2."""
        return float(self.g_m_s2 * np.tan(self.max_roll_rad))

    @property
    def min_turn_radius_km(self) -> float:
        """r_min = v^2 / (g tan theta_max), km."""
        return float(turn_radius_km(self.speed_m_s, self.max_roll_rad, self.g_m_s2))

    def lead_distance_km(self, turn_rad) -> np.ndarray:
        """Distance before a waypoint where a turn of ``turn_rad`` at the roll limit starts, km."""
        return lead_km(self.min_turn_radius_km, turn_rad)


@dataclass(frozen=True, slots=True)
class Violation:
    """One breach of a limit: ``kind`` is heading_change, pitch, roll, turn or region."""

    kind: str
    index: int  # waypoint / point index (for a leg: the index of its first point)
    value: float
    limit: float
    excess: float
    x_km: float
    y_km: float
    z_km: float
    message: str

    def to_dict(self) -> dict:
        return asdict(self)


def heading_changes_rad(xy) -> np.ndarray:
    """Eq. 3 at each interior point: the angle between consecutive legs, rad, shape (N - 2,).

    Legs of zero horizontal length have no direction and give 0.
    """
    xy = np.asarray(xy, dtype=float)[:, :2]
    d = np.diff(xy, axis=0)
    a, b = d[:-1], d[1:]
    na = np.hypot(a[:, 0], a[:, 1])
    nb = np.hypot(b[:, 0], b[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("ij,ij->i", a, b) / (na * nb)
    out = np.arccos(np.clip(cos, -1.0, 1.0))
    return np.where((na > 1e-12) & (nb > 1e-12), out, 0.0)


def pitch_angles_rad(xyz) -> np.ndarray:
    """Eq. 4 on each leg: atan(dz / horizontal length), rad, shape (N - 1,), signed."""
    xyz = np.asarray(xyz, dtype=float)
    d = np.diff(xyz, axis=0)
    return np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))


def turn_required_roll_rad(xyz, limits: VehicleLimits) -> np.ndarray:
    """Bank each interior waypoint's turn needs so its lead fits in half of each adjacent leg.

    Returns shape (N - 2,): 0 for a straight-on waypoint; at most theta_max if the turn fits at
    the roll limit, else the larger bank that would make it fit (pi/2 if nothing would).
    """
    xyz = np.asarray(xyz, dtype=float)
    turn = heading_changes_rad(xyz)
    legs = np.hypot(*np.diff(xyz[:, :2], axis=0).T)
    room = np.minimum(legs[:-1], legs[1:]) / 2.0  # km available for the lead on either side
    radius_km = radius_for_lead_km(room, turn)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = roll_for_turn_radius(limits.speed_m_s, radius_km * 1000.0, limits.g_m_s2)
    need = np.where(turn < STRAIGHT_ON_RAD, 0.0, np.where(radius_km > 0, need, np.pi / 2))
    fits = turn_fits(limits.min_turn_radius_km, turn, legs[:-1], legs[1:])
    return np.where(fits, np.minimum(need, limits.max_roll_rad), need)


def _violation(kind, idx, value, limit, xyz, unit, what) -> Violation:
    x, y, z = (float(v) for v in xyz[idx])
    return Violation(kind, int(idx), float(value), float(limit), float(value - limit), x, y, z,
                     f"{what} at point {idx} ({x:.3f}, {y:.3f}, {z:.3f}) km is "
                     f"{value:.2f} {unit}, limit {limit:.2f} {unit}")


def check_route(waypoints_km, limits: VehicleLimits, region=None,
                start_course_rad: float | None = None) -> list[Violation]:
    """Every breach of eq. 3-5 (and of the region) on a waypoint route, in order.

    ``region`` is an object with ``contains(points) -> bool array`` and ``describe()`` or None.
    ``start_course_rad`` is the vehicle's course at the first waypoint (a replanned route
    taking over in flight): the vehicle then turns at the roll limit from that course until it
    points at the second waypoint, as :func:`trajectory.sample_route` flies it. Eq. 3 at
    waypoint 0 is the angle between that course and the first leg (waypoint geometry, as at
    every other waypoint; the arc itself sweeps a little more); the turn must be possible at
    the roll limit (the second waypoint outside its turn circle, eq. 5); and the first leg, as
    flown, starts where the turn ends: the turn at waypoint 1 must fit in what is left of it.
    """
    xyz = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    out: list[Violation] = []
    phi_max = limits.max_heading_change_deg
    legs = xyz  # the route as flown, for the turn checks
    if start_course_rad is not None and len(xyz) >= 2:
        r_min = limits.min_turn_radius_km
        arc = turn_to_point(xyz[0], start_course_rad, xyz[1], r_min,
                            min_turn_rad=STRAIGHT_ON_RAD)
        to = xyz[1, :2] - xyz[0, :2]
        off = abs(float(wrap_pi(np.arctan2(to[1], to[0]) - start_course_rad)))
        if np.rad2deg(off) > phi_max + 1e-9:  # eq. 3 on the waypoint geometry, as elsewhere
            out.append(_violation("heading_change", 0, float(np.rad2deg(off)), phi_max, xyz,
                                  "deg", "heading change at the start (eq. 3)"))
        if arc is not None:
            legs = xyz.copy()
            legs[0, :2] = arc.tangent
            out.extend(_start_turn_outside(arc, xyz[0, 2], region))
        elif off > STRAIGHT_ON_RAD:
            need = float(np.rad2deg(roll_for_turn_radius(
                limits.speed_m_s, max(np.hypot(*to) / 2.0, 1e-6) * 1000.0, limits.g_m_s2)))
            out.append(_violation("turn", 0, max(need, limits.max_roll_deg + 1e-3),
                                  limits.max_roll_deg, xyz, "deg",
                                  "start turn: waypoint 1 inside the turn circle; bank "
                                  "needed (eq. 5)"))
    for i, val in enumerate(np.rad2deg(heading_changes_rad(legs))):
        if val > phi_max + 1e-9:
            out.append(_violation("heading_change", i + 1, val, phi_max, xyz, "deg",
                                  "heading change (eq. 3)"))
    beta_max = limits.max_pitch_deg
    for i, val in enumerate(np.abs(np.rad2deg(pitch_angles_rad(xyz)))):
        if val > beta_max + 1e-9:
            out.append(_violation("pitch", i, val, beta_max, xyz, "deg", "pitch (eq. 4)"))
    if len(xyz) >= 3:
        need = np.rad2deg(turn_required_roll_rad(legs, limits))
        for i, val in enumerate(need):
            if val > limits.max_roll_deg + 1e-9:
                out.append(_violation("turn", i + 1, val, limits.max_roll_deg, xyz, "deg",
                                      "bank needed for the turn (eq. 5)"))
    out.extend(check_region(xyz, region))
    return out


def _start_turn_outside(arc, z_km: float, region, samples: int = 24) -> list[Violation]:
    """A region violation (index 0) when the start turn's arc leaves ``region``: unlike the
    turns at waypoints, which cut inside their corners, it bulges out on the side of the
    start course, beyond the waypoints (a route from near the region's edge to a point behind
    it flew 0.34 km outside)."""
    if region is None:
        return []
    a = arc.start_angle + np.linspace(0.0, arc.sweep, samples + 1)
    pts = np.column_stack([arc.center[0] + arc.radius * np.cos(a),
                           arc.center[1] + arc.radius * np.sin(a), np.full(len(a), z_km)])
    worst = max(check_region(pts, region), key=lambda v: v.value, default=None)
    if worst is None:
        return []
    return [replace(worst, index=0, message=(
        f"the start turn passes ({worst.x_km:.3f}, {worst.y_km:.3f}) km, {worst.value:.3f} km "
        f"outside the region {region.describe()}"))]


def check_track(points_km, roll_rad, limits: VehicleLimits, region=None,
                tol_deg: float = 1e-6, region_tol_km: float = 1e-6) -> list[Violation]:
    """Every breach of eq. 3-5 (and of the region) on a sampled track of points, in order.

    ``tol_deg``: how far above a limit still counts as on it (measured telemetry is float32:
    a roll held at exactly 45 deg reads back as 45.0000025); ``region_tol_km`` likewise for the
    region's bounds (a flown track's positions carry the autopilot's own precision).
    """
    xyz = np.asarray(points_km, dtype=float).reshape(-1, 3)
    out: list[Violation] = []
    for i, val in enumerate(np.rad2deg(heading_changes_rad(xyz))):
        if val > limits.max_heading_change_deg + tol_deg:
            out.append(_violation("heading_change", i + 1, val, limits.max_heading_change_deg,
                                  xyz, "deg", "heading change (eq. 3)"))
    for i, val in enumerate(np.abs(np.rad2deg(pitch_angles_rad(xyz)))):
        if val > limits.max_pitch_deg + tol_deg:
            out.append(_violation("pitch", i, val, limits.max_pitch_deg, xyz, "deg",
                                  "pitch (eq. 4)"))
    for i, val in enumerate(np.abs(np.rad2deg(np.asarray(roll_rad, dtype=float).reshape(-1)))):
        if val > limits.max_roll_deg + tol_deg:
            out.append(_violation("roll", i, val, limits.max_roll_deg, xyz, "deg",
                                  "roll (eq. 5)"))
    out.extend(check_region(xyz, region, region_tol_km))
    return out


def _distance(km: float) -> str:
    """A distance as read: in m below 1 km (a flown track's few cm above the ceiling are not
    "0.000 km"), else in km."""
    return f"{km * 1000.0:.3g} m" if km < 1.0 else f"{km:.3f} km"


def check_region(points_km, region, tol_km: float = 1e-6) -> list[Violation]:
    """A violation for every point more than ``tol_km`` outside ``region`` (None: no check)."""
    if region is None:
        return []
    xyz = np.asarray(points_km, dtype=float).reshape(-1, 3)
    inside = region.contains(xyz, tol_km)
    out = []
    for i in np.flatnonzero(~inside):
        dist = float(region.distance_outside(xyz[i]))
        x, y, z = (float(v) for v in xyz[i])
        out.append(Violation("region", int(i), dist, 0.0, dist, x, y, z,
                             f"point {i} ({x:.3f}, {y:.3f}, {z:.3f}) km is {_distance(dist)} "
                             f"outside the region {region.describe()}"))
    return out
