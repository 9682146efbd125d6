"""Turn geometry at the roll limit (eq. 1-2 and 5): the one home of every turn formula.

A level coordinated turn at bank theta has normal acceleration u = g tan(theta) (eq. 2) and
turns at phi' = u / v (eq. 1), so it flies an arc of radius r = v^2 / (g tan(theta)); at the
roll limit theta_max that is r_min, eq. 5's tightest turn. A waypoint where the course changes
by chi is flown on such an arc tangent to both legs; the arc leaves the incoming leg
r tan(chi / 2) before the waypoint and joins the outgoing one as far after it (the *lead*).
A route's turn is flyable at the roll limit when the lead fits in half of each leg beside it
(the other half belongs to the turn at the leg's other end): :func:`turn_fits` is that
predicate, used by ``limits.check_route`` and by every planner, so a planner's judgement of a
turn is the checker's. The first turn of a route flown from a vehicle's state (a takeover)
starts where the vehicle is: :func:`start_arc` (vectorised over many legs, for the planners)
and :func:`turn_to_point` (one leg, with the arc's geometry, for ``check_route`` and
``sample_route``); tests/physics/test_turns.py holds them equal.

Every function takes scalars or numpy arrays (broadcasting); angles in rad, lengths in km
unless a name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STRAIGHT_ON_RAD = float(np.deg2rad(0.5))
"""A course change at a waypoint smaller than this (0.5 deg) is flown straight on, without a
banked turn. Such kinks come from rounding (a route through lat/lon on the 1e-7 deg grid gets
turns of ~1e-6 rad at collinear waypoints) and from the lattice; a guidance loop corrects them
with a few degrees of bank for a moment. Priced as turns at the bank limit, each one was a
full-bank instant in P_net's peak: the same route read back from the vehicle looked up to 0.25
of P_net worse than as planned."""

FIT_TOL_KM = 1e-9
"""Slack of :func:`turn_fits` (km): a lead equal to half the leg fits."""


def turn_radius_km(speed_m_s, bank_rad, g_m_s2):
    """Radius of a level coordinated turn at ``bank_rad``: v^2 / (g tan(bank)), km (eq. 2, 5)."""
    v = np.asarray(speed_m_s, dtype=float)
    return v * v / (np.asarray(g_m_s2, dtype=float) * np.tan(np.asarray(bank_rad, dtype=float))
                    ) / 1000.0


def bank_for_radius_rad(speed_m_s, radius_km, g_m_s2):
    """Bank a level coordinated turn of radius ``radius_km`` needs: atan(v^2 / (g r)), rad."""
    v = np.asarray(speed_m_s, dtype=float)
    with np.errstate(divide="ignore"):
        return np.arctan(v * v / (np.asarray(g_m_s2, dtype=float)
                                  * np.asarray(radius_km, dtype=float) * 1000.0))


def lead(radius_km, turn_rad):
    """r tan(|turn| / 2), km: the turn lead, written once. Plain numpy on floats or arrays,
    which numba compiles as it is, so the planners' compiled kernels call this too."""
    return radius_km * np.tan(np.abs(turn_rad) / 2.0)


def lead_km(radius_km, turn_rad):
    """Distance before (and after) a waypoint where a turn of ``turn_rad`` on an arc of
    ``radius_km`` leaves (joins) the legs: :func:`lead` of any array-likes, km."""
    return lead(np.asarray(radius_km, dtype=float), np.asarray(turn_rad, dtype=float))


def radius_for_lead_km(lead_room_km, turn_rad):
    """Radius of the arc of a turn of ``turn_rad`` whose lead is ``lead_room_km``:
    room / tan(|turn| / 2), km (inf for no turn)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(lead_room_km, dtype=float) / np.tan(
            np.abs(np.asarray(turn_rad, dtype=float)) / 2.0)


def arc_length_km(radius_km, turn_rad):
    """Length of the arc of a turn of ``turn_rad`` at ``radius_km``: r |turn|, km."""
    return np.asarray(radius_km, dtype=float) * np.abs(np.asarray(turn_rad, dtype=float))


def max_turn_rad(radius_km, leg_in_km, leg_out_km):
    """The largest course change whose lead at ``radius_km`` fits in half of each leg:
    2 atan(min(leg_in, leg_out) / (2 r)), rad (pi for radius 0)."""
    room = np.minimum(np.asarray(leg_in_km, dtype=float), np.asarray(leg_out_km, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * np.arctan(room / (2.0 * np.asarray(radius_km, dtype=float)))


def shortest_leg_km(radius_km, turn_rad):
    """The shortest leg between two turns of ``turn_rad`` that both fit: 2 r tan(|turn| / 2)."""
    return 2.0 * lead_km(radius_km, turn_rad)


def is_straight_on(turn_rad):
    """Course changes flown straight on, without a banked turn (|turn| < STRAIGHT_ON_RAD)."""
    return np.abs(np.asarray(turn_rad, dtype=float)) < STRAIGHT_ON_RAD


def turn_fits(radius_km, turn_rad, leg_in_km, leg_out_km):
    """Eq. 5 at a waypoint: is the turn flyable on an arc of ``radius_km`` (r_min: at the roll
    limit), i.e. is it straight on or does its lead fit in half of each leg beside it? The
    predicate ``check_route`` judges routes by and the planners judge their steps by."""
    half = np.minimum(np.asarray(leg_in_km, dtype=float),
                      np.asarray(leg_out_km, dtype=float)) / 2.0
    turn = np.abs(np.asarray(turn_rad, dtype=float))
    # |turn| clipped to pi: tan(pi / 2) is positive and huge in floats, so a reversal never fits
    return is_straight_on(turn) | (lead_km(radius_km, np.minimum(turn, math.pi))
                                   <= half + FIT_TOL_KM)


def start_arc(p0, course0: float, courses, lengths, r_min: float, geometry: bool = False):
    """The start turn ``trajectory.sample_route`` flies from ``p0`` on ``course0`` onto legs of
    the given courses and horizontal lengths: an arc of radius r_min from p0 to the tangent
    point T, then straight to the leg's end W. Returns (|W - T| horizontally, course of
    T -> W), both (E,); the length is -1 where W lies inside the turn circle (no arc reaches
    it); a leg within STRAIGHT_ON_RAD of the course is flown straight (no arc). With
    ``geometry`` also (centre x, y, start angle, signed sweep), relative to p0, (E,) each."""
    courses = np.asarray(courses, dtype=float)
    L = np.asarray(lengths, dtype=float)
    u0 = np.array([math.cos(course0), math.sin(course0)])
    wx, wy = L * np.cos(courses), L * np.sin(courses)  # W relative to p0
    cross = u0[0] * wy - u0[1] * wx
    ang = np.arctan2(cross, u0[0] * wx + u0[1] * wy)
    left = cross > 0
    sgn = np.where(left, 1.0, -1.0)
    cx, cy = -u0[1] * r_min * sgn, u0[0] * r_min * sgn  # centre relative to p0
    rx, ry = wx - cx, wy - cy
    d = np.hypot(rx, ry)
    inside = d <= r_min * (1 + 1e-9)
    with np.errstate(invalid="ignore"):
        a_t = np.arctan2(ry, rx) - sgn * np.arccos(np.clip(r_min / d, -1.0, 1.0))
        tx, ty = cx + r_min * np.cos(a_t), cy + r_min * np.sin(a_t)
        s = np.where(inside, -1.0, np.hypot(wx - tx, wy - ty))
        c_t = np.arctan2(wy - ty, wx - tx)
    straight = is_straight_on(ang)  # already on the line: no arc is flown
    s = np.where(straight, L, s)
    c_t = np.where(straight, courses, c_t)
    if not geometry:
        return s, c_t
    a0 = np.arctan2(-cy, -cx)
    sweep = np.where(straight | inside, 0.0, sgn * np.mod(sgn * (a_t - a0), 2 * math.pi))
    return s, c_t, cx, cy, a0, sweep


@dataclass(frozen=True, slots=True)
class TurnToPoint:
    """The arc from a point on a course to the tangent line toward a target (km, rad)."""

    center: tuple[float, float]
    radius: float
    start_angle: float  # of the start point about the center
    sweep: float  # signed: positive counter-clockwise (a left turn)
    tangent: tuple[float, float]  # where the arc ends and the straight line to the target begins

    @property
    def left(self) -> bool:
        return self.sweep > 0


def turn_to_point(start_xy, course_rad: float, target_xy, radius: float,
                  min_turn_rad: float = 0.0) -> TurnToPoint | None:
    """The constant-radius turn from ``start_xy`` on ``course_rad`` until the course points at
    ``target_xy`` (then a straight line to it), turning toward the target's side.

    None when no turn is needed (the target is within ``min_turn_rad`` of straight ahead) or
    none of this radius can reach it (the target lies inside the turn circle).
    """
    start = np.asarray(start_xy, dtype=float)[:2]
    target = np.asarray(target_xy, dtype=float)[:2]
    u0 = np.array([np.cos(course_rad), np.sin(course_rad)])
    to = target - start
    if np.hypot(*to) < 1e-12:
        return None
    cross = u0[0] * to[1] - u0[1] * to[0]
    if abs(np.arctan2(cross, np.dot(u0, to))) <= min_turn_rad:
        return None
    left = cross > 0
    normal = np.array([-u0[1], u0[0]]) if left else np.array([u0[1], -u0[0]])
    center = start + normal * radius
    rel = target - center
    d = np.hypot(*rel)
    if d <= radius * (1 + 1e-9):
        return None
    a_start = float(np.arctan2(start[1] - center[1], start[0] - center[0]))
    # the tangent point T: (target - T) is perpendicular to (T - center)
    a_t = np.arctan2(rel[1], rel[0]) + (-1.0 if left else 1.0) * np.arccos(radius / d)
    sweep = float(np.mod(a_t - a_start, 2 * np.pi) if left
                  else -np.mod(a_start - a_t, 2 * np.pi))
    tangent = center + radius * np.array([np.cos(a_start + sweep), np.sin(a_start + sweep)])
    return TurnToPoint((float(center[0]), float(center[1])), float(radius), a_start, sweep,
                       (float(tangent[0]), float(tangent[1])))
