"""UAV kinematics, eq. 1-2 of the paper.

Angles are radians unless a name ends in ``_deg``. The local frame is x east, y north,
z up. The paper's heading angle ``phi`` is a *mathematical* course: measured from +x (east)
counter-clockwise, so that ``x' = v cos(phi)``, ``y' = v sin(phi)`` (eq. 1). Ground-station
headings are *compass* courses (0 = north, 90 = east, clockwise); use
:func:`compass_deg_to_course` and :func:`course_to_compass_deg` at the boundary.

Lengths: every function here is unit-agnostic (km in, km out) unless its argument names a unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .turns import (  # noqa: F401 (STRAIGHT_ON_RAD, TurnToPoint, turn_to_point: their home is turns)
    STRAIGHT_ON_RAD,
    TurnToPoint,
    bank_for_radius_rad,
    turn_radius_km,
    turn_to_point,
)

G_M_S2 = 9.80665
"""Standard gravity, m/s^2 (g of eq. 2 and 5)."""


def compass_deg_to_course(heading_deg):
    """Compass heading (deg, 0 = north, clockwise) -> the paper's course phi (rad, east, CCW)."""
    return np.deg2rad(90.0 - np.asarray(heading_deg, dtype=float))


def course_to_compass_deg(course_rad):
    """The paper's course phi (rad, from east, CCW) -> compass heading in [0, 360) deg."""
    return np.mod(90.0 - np.rad2deg(np.asarray(course_rad, dtype=float)), 360.0)


def wrap_pi(angle_rad):
    """Wrap an angle (rad) to [-pi, pi)."""
    return np.mod(np.asarray(angle_rad, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


@dataclass(frozen=True, slots=True)
class KinematicState:
    """The vehicle state of eq. 1-2.

    Position in km in the local frame; ``course_rad`` is the paper's phi (from east, CCW);
    ``flight_path_rad`` the climb angle (eq. 4's beta, positive up); ``roll_rad`` the bank
    angle (eq. 2's theta, positive right wing down); ``speed_m_s`` the constant speed v.
    """

    x_km: float
    y_km: float
    z_km: float
    course_rad: float
    flight_path_rad: float = 0.0
    roll_rad: float = 0.0
    speed_m_s: float = 500.0 / 3.6

    @property
    def position_km(self) -> np.ndarray:
        return np.array([self.x_km, self.y_km, self.z_km])


def propagate(state: KinematicState, normal_accel_m_s2: float, dt_s: float,
              climb_rate_m_s: float = 0.0, g: float = G_M_S2) -> KinematicState:
    """Integrate eq. 1 exactly over ``dt_s`` for a constant normal acceleration u.

    ``phi' = u / v`` (eq. 1), so the horizontal path is a circular arc of radius v^2 / u;
    positive u turns counter-clockwise (left), with the left wing down: the roll of the result
    is eq. 2's ``atan(u / g)`` in magnitude, negative for a left turn (roll is positive
    right-wing-down, as in MAVLink). ``climb_rate_m_s`` is the vertical speed (the paper's
    model is planar; this adds z).
    """
    v = state.speed_m_s
    vz = float(np.clip(climb_rate_m_s, -v, v))
    vh = np.sqrt(max(v * v - vz * vz, 0.0))
    rate = normal_accel_m_s2 / v
    phi0 = state.course_rad
    if abs(rate) < 1e-12:
        dx = vh * dt_s * np.cos(phi0)
        dy = vh * dt_s * np.sin(phi0)
    else:
        phi1 = phi0 + rate * dt_s
        dx = vh / rate * (np.sin(phi1) - np.sin(phi0))
        dy = -vh / rate * (np.cos(phi1) - np.cos(phi0))
    return KinematicState(
        x_km=state.x_km + dx / 1000.0,
        y_km=state.y_km + dy / 1000.0,
        z_km=state.z_km + vz * dt_s / 1000.0,
        course_rad=float(wrap_pi(phi0 + rate * dt_s)),
        flight_path_rad=float(np.arcsin(vz / v)),
        roll_rad=-float(roll_from_normal_accel(normal_accel_m_s2, g)),
        speed_m_s=v,
    )


def slant_range(x, y, z, radar_x, radar_y, radar_z=0.0):
    """Range R_k from radar k to the UAV (eq. 1), same length unit as the inputs.

    Broadcasts: points of shape (P, 1) against radars of shape (M,) give (P, M). The paper puts
    every radar on the ground (z_k = 0); ``radar_z`` generalises that.
    """
    dx = np.asarray(x) - radar_x
    dy = np.asarray(y) - radar_y
    dz = np.asarray(z) - radar_z
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def azimuth(x, y, radar_x, radar_y):
    """Azimuth alpha_k of the UAV seen from radar k (eq. 2), rad from east, CCW."""
    return np.arctan2(np.asarray(y) - radar_y, np.asarray(x) - radar_x)


def aspect_angle(x, y, course_rad, radar_x, radar_y):
    """Aspect lambda_k = alpha_k - phi + pi (eq. 2), wrapped to [-pi, pi), rad.

    lambda = 0 is nose-on (flying straight at the radar), +-pi/2 broadside, pi tail-on.
    """
    return wrap_pi(azimuth(x, y, radar_x, radar_y) - np.asarray(course_rad) + np.pi)


def roll_from_normal_accel(normal_accel_m_s2, g: float = G_M_S2):
    """Roll theta = atan(u / g) (eq. 2) of a coordinated turn, rad."""
    return np.arctan(np.asarray(normal_accel_m_s2, dtype=float) / g)


def normal_accel_from_roll(roll_rad, g: float = G_M_S2):
    """Normal acceleration u = g tan(theta) (inverse of eq. 2), m/s^2."""
    return g * np.tan(np.asarray(roll_rad, dtype=float))


def normal_accel_for_turn(speed_m_s, turn_rate_rad_s):
    """Normal acceleration of a turn at rate phi' (eq. 1: phi' = u / v): u = v phi', m/s^2."""
    return np.asarray(speed_m_s, dtype=float) * np.asarray(turn_rate_rad_s, dtype=float)


def roll_for_turn_radius(speed_m_s, radius_m, g: float = G_M_S2):
    """Roll a level coordinated turn of radius r needs: atan(v^2 / (g r)), rad."""
    return bank_for_radius_rad(speed_m_s, np.asarray(radius_m, dtype=float) / 1000.0, g)


def min_turn_radius_m(speed_m_s, max_roll_rad, g: float = G_M_S2):
    """Minimum turn radius from the roll limit (eq. 5): r_min = v^2 / (g tan(theta_max)), m."""
    return turn_radius_km(speed_m_s, max_roll_rad, g) * 1000.0
