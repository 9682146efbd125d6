"""The track a fixed-wing flies along a waypoint route: straight legs joined by turn arcs.

An autopilot with turn anticipation turns onto the next leg before reaching a waypoint. At the
bank limit theta_max the arc has radius r_min = v^2 / (g tan theta_max) and begins
r_min tan(turn / 2) before the waypoint (the lead distance). When the lead does not fit in half
of the shorter adjacent leg the arc is tightened to fit, and the bank it needs (above the
limit) shows up in the track's roll, where :func:`limits.check_track` reports it.

On a turn arc the course changes at the constant rate phi' = v / r (eq. 1) and the roll is
atan(v^2 / (g r)) (eq. 2): this is where turning changes the RCS the radars see. On straight legs
the roll is 0. Altitude changes linearly along each leg, and on a turn arc linearly from where
it leaves the incoming leg to where it joins the outgoing one.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .kinematics import roll_for_turn_radius
from .limits import VehicleLimits, heading_changes_rad
from .turns import STRAIGHT_ON_RAD, lead_km, radius_for_lead_km, turn_radius_km, turn_to_point


@dataclass(frozen=True)
class Track:
    """Samples along a flown route. Arrays of shape (P,) or (P, 3)."""

    xyz_km: np.ndarray
    s_km: np.ndarray  # cumulative 3D distance flown
    t_s: np.ndarray  # time at the speed of the route
    course_rad: np.ndarray  # the paper's phi: from east, CCW
    pitch_rad: np.ndarray
    roll_rad: np.ndarray  # positive: right wing down (a clockwise turn)
    leg: np.ndarray  # index of the leg (waypoint i -> i + 1) each sample belongs to

    def __len__(self) -> int:
        return len(self.s_km)

    @property
    def length_km(self) -> float:
        return float(self.s_km[-1]) if len(self.s_km) else 0.0


def _unit(v):
    n = np.hypot(v[0], v[1])
    return v / n if n > 1e-12 else np.zeros(2)


def sample_route(waypoints_km, limits: VehicleLimits, spacing_km: float = 0.1,
                 turn_roll_deg: float | None = None, t0_s: float = 0.0,
                 start_course_rad: float | None = None) -> Track:
    """Sample the track flown along ``waypoints_km`` (N, 3) every ``spacing_km`` at most.

    ``turn_roll_deg`` is the bank the autopilot turns at (default: the roll limit theta_max).
    Every waypoint's turn point and every arc end is a sample; the spacing between samples never
    exceeds ``spacing_km``. With ``start_course_rad`` (the vehicle's course at the first
    waypoint, e.g. where a replanned route takes over) the track begins with the turn from that
    course onto the line to the second waypoint: an arc at the turn bank from the first
    waypoint to the tangent point, then straight on (when the second waypoint lies inside that
    turn circle no arc can reach it and the course changes at once; ``check_route`` with the
    same start course reports the breach).
    """
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if start_course_rad is not None and len(wp) >= 2:
        arc = _start_turn(wp, start_course_rad, limits, spacing_km, turn_roll_deg)
        if arc is not None:
            pts, course, roll = arc
            step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            s_arc = np.concatenate([[0.0], np.cumsum(step)])
            rest = sample_route(np.vstack([pts[-1], wp[1:]]), limits, spacing_km,
                                turn_roll_deg, t0_s + s_arc[-1] * 1000.0 / limits.speed_m_s)
            n = len(pts) - 1  # the tangent point starts the rest
            return Track(
                np.vstack([pts[:n], rest.xyz_km]),
                np.concatenate([s_arc[:n], rest.s_km + s_arc[-1]]),
                np.concatenate([t0_s + s_arc[:n] * 1000.0 / limits.speed_m_s, rest.t_s]),
                np.concatenate([course[:n], rest.course_rad]),
                np.concatenate([np.zeros(n), rest.pitch_rad]),
                np.concatenate([roll[:n], rest.roll_rad]),
                np.concatenate([np.zeros(n, dtype=int), rest.leg]))
    if len(wp) == 0:
        raise ValueError("a route needs at least one waypoint")
    if len(wp) == 1:
        z = np.zeros(1)
        return Track(wp.copy(), z, z + t0_s, z, z, z, z.astype(int))
    bank = np.deg2rad(limits.max_roll_deg if turn_roll_deg is None else turn_roll_deg)
    r_nominal = float(turn_radius_km(limits.speed_m_s, bank, limits.g_m_s2))
    legs_xy = np.diff(wp[:, :2], axis=0)
    leg_len = np.hypot(legs_xy[:, 0], legs_xy[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        # 3D length per horizontal km on each leg, so the 3D sample spacing stays in bounds
        stretch = np.where(leg_len > 1e-12,
                           np.sqrt(1.0 + (np.diff(wp[:, 2]) / leg_len) ** 2), 1.0)
    turns = np.concatenate([[0.0], heading_changes_rad(wp), [0.0]])  # per waypoint
    lead = np.zeros(len(wp))
    radius = np.full(len(wp), np.inf)
    for i in range(1, len(wp) - 1):
        if turns[i] < STRAIGHT_ON_RAD:
            continue
        room = min(leg_len[i - 1], leg_len[i]) / 2.0
        r = min(r_nominal, float(radius_for_lead_km(room, turns[i])))
        radius[i] = r
        lead[i] = lead_km(r, turns[i])

    # the samples, piece by piece (each a straight or an arc): xy, leg, roll, course, z, pitch
    pieces: list[tuple] = []
    with np.errstate(invalid="ignore", divide="ignore"):
        pitch_leg = np.arctan2(np.diff(wp[:, 2]), leg_len)

    def z_on_leg(i, dist):
        frac = dist / leg_len[i] if leg_len[i] > 1e-12 else np.ones_like(dist)
        return wp[i, 2] + (wp[i + 1, 2] - wp[i, 2]) * np.clip(frac, 0.0, 1.0)

    def add_straight(i, a_dist, b_dist):
        # along leg i from a_dist to b_dist km past waypoint i
        length = b_dist - a_dist
        n = max(int(np.ceil(length * stretch[i] / spacing_km - 1e-9)), 1)
        u = _unit(legs_xy[i])
        crs = (np.arctan2(u[1], u[0]) if leg_len[i] > 1e-12
               else (pieces[-1][3][-1] if pieces else 0.0))
        k = np.arange(1 if pieces else 0, n + 1)
        d = a_dist + length * k / n
        m = len(k)
        pieces.append((wp[i, :2] + u * d[:, None], np.full(m, i), np.zeros(m),
                       np.full(m, crs), z_on_leg(i, d), np.full(m, pitch_leg[i])))

    def add_arc(i):
        # turn at waypoint i from leg i-1 onto leg i
        u_in, u_out = _unit(legs_xy[i - 1]), _unit(legs_xy[i])
        left = (u_in[0] * u_out[1] - u_in[1] * u_out[0]) > 0
        normal = np.array([-u_in[1], u_in[0]]) if left else np.array([u_in[1], -u_in[0]])
        start = wp[i, :2] - u_in * lead[i]
        center = start + normal * radius[i]
        a0 = np.arctan2(start[1] - center[1], start[0] - center[0])
        sweep = turns[i] * (1.0 if left else -1.0)
        # altitude changes linearly along the arc, from where it leaves leg i-1 to where it
        # joins leg i (the waypoint's own altitude lies between the two)
        z_start = z_on_leg(i - 1, leg_len[i - 1] - lead[i])
        z_end = z_on_leg(i, lead[i])
        arc_len = radius[i] * turns[i]
        length = np.hypot(arc_len, z_end - z_start)
        arc_pitch = float(np.arctan2(z_end - z_start, arc_len))
        n = max(int(np.ceil(length / spacing_km - 1e-9)), 1)
        c_in = np.arctan2(u_in[1], u_in[0])
        bank_i = float(roll_for_turn_radius(limits.speed_m_s, radius[i] * 1000.0, limits.g_m_s2))
        f = np.arange(1, n + 1) / n
        ang = a0 + sweep * f
        xy = center + radius[i] * np.column_stack([np.cos(ang), np.sin(ang)])
        pieces.append((xy, np.where(f < 0.5, i - 1, i), np.full(n, -bank_i if left else bank_i),
                       c_in + sweep * f, z_start + (z_end - z_start) * f, np.full(n, arc_pitch)))

    for i in range(len(wp) - 1):
        a = lead[i] if i > 0 else 0.0
        b = leg_len[i] - (lead[i + 1] if i + 1 < len(wp) - 1 else 0.0)
        add_straight(i, a, max(b, a))
        if i + 1 < len(wp) - 1 and lead[i + 1] > 0:
            add_arc(i + 1)
        # roll at the last straight sample before an arc stays 0: the bank is on the arc

    xy, leg_idx, roll, course, zs, pitches = (np.concatenate(c)
                                              for c in zip(*pieces, strict=True))
    leg_idx = leg_idx.astype(int)
    xyz = np.column_stack([xy, zs])
    # drop repeated points (a leg used up by the turns at both of its ends)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xyz, axis=0), axis=1) > 1e-9])
    if not keep[-1] and len(keep) > 2:  # keep the final point itself, not its twin before it
        keep[-1] = True
        twin = np.flatnonzero(keep[:-1])[-1]
        keep[twin] = twin == 0
    xyz = xyz[keep]
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    return Track(xyz, s, t0_s + s * 1000.0 / limits.speed_m_s,
                 course.astype(float)[keep], pitches.astype(float)[keep],
                 roll.astype(float)[keep], leg_idx[keep])


def _start_turn(wp, course0, limits: VehicleLimits, spacing_km, turn_roll_deg):
    """Points, course and roll of the arc from wp[0] on ``course0`` to the tangent to wp[1]."""
    bank = np.deg2rad(limits.max_roll_deg if turn_roll_deg is None else turn_roll_deg)
    r = float(turn_radius_km(limits.speed_m_s, bank, limits.g_m_s2))
    arc = turn_to_point(wp[0, :2], course0, wp[1, :2], r, min_turn_rad=STRAIGHT_ON_RAD)
    if arc is None:
        return None  # on the line already, or the second waypoint inside the turn circle
    n = max(int(np.ceil(abs(arc.sweep) * r / spacing_km - 1e-9)), 1)
    f = np.arange(n + 1) / n
    ang = arc.start_angle + arc.sweep * f
    pts = np.column_stack([arc.center[0] + r * np.cos(ang), arc.center[1] + r * np.sin(ang),
                           np.full(n + 1, wp[0, 2])])
    course = course0 + arc.sweep * f
    roll_mag = float(np.arctan(limits.speed_m_s**2 / (limits.g_m_s2 * r * 1000.0)))
    roll = np.full(n + 1, -roll_mag if arc.left else roll_mag)
    return pts, course, roll


def resample_polyline(points_km, spacing_km: float = 0.1) -> np.ndarray:
    """Points along a polyline (no turn arcs) at most ``spacing_km`` apart, vertices kept."""
    pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(int(np.ceil(np.linalg.norm(b - a) / spacing_km - 1e-9)), 1)
        f = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + (b - a) * f)
    return np.vstack(out)


def distance_to_polyline_km(pts, line) -> np.ndarray:
    """Each point's horizontal distance (km) to a polyline of one or more points (to its only
    point when it has one). ``pts`` (P, 2+), ``line`` (S + 1, 2+) with S + 1 >= 1."""
    p = np.asarray(pts, dtype=float)[:, :2]
    b = np.asarray(line, dtype=float)[:, :2]
    if len(b) == 1:
        return np.hypot(*(p - b[0]).T)
    return feet_on_segments(p, b)[2].min(axis=1)


def feet_on_segments(pts: np.ndarray, line: np.ndarray):
    """Each point's foot on each segment of a polyline, horizontally: ``(u, foot, dist)``
    with u (P, S) the clipped fraction along the segment, foot (P, S, 2), dist (P, S) km.
    ``pts`` (P, 2+), ``line`` (S + 1, 2+); zero-length segments give their start point."""
    p = np.asarray(pts, dtype=float)[:, :2]
    s0 = np.asarray(line, dtype=float)[:-1, :2]
    seg = np.asarray(line, dtype=float)[1:, :2] - s0
    n2 = np.sum(seg * seg, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(n2[None, :] > 1e-12,
                     ((p[:, None, :] - s0[None, :, :]) * seg[None, :, :]).sum(axis=2)
                     / n2[None, :], 0.0)
    u = np.clip(u, 0.0, 1.0)
    foot = s0[None, :, :] + u[:, :, None] * seg[None, :, :]
    return u, foot, np.hypot(*(p[:, None, :] - foot).transpose(2, 0, 1))
