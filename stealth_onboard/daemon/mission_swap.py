"""The mission on the vehicle, and swapping it for a new one in flight.

ArduPilot writes an upload in place (MISSION_COUNT truncates, items overwrite) while the active
command keeps flying until the current item is set. So a swap is: upload the *whole* new
mission while the vehicle is still well short of its current target, wait for ACCEPTED, set the
current item to the first new waypoint, confirm it (MISSION_CURRENT), and download the mission
back to check it is the one sent. Any failure raises :class:`SwapError`; the daemon keeps
flying what it believes is on the vehicle and retries on a later cycle (re-uploading a whole
mission, so a half-written one never stays). The first waypoint uploaded is placed so that
the vehicle flies the start turn the route was priced with (:func:`entry_corner`), and the
one set current is the first still ahead (:func:`first_ahead`). The flights behind these
choices: docs/operations.md, "Why these rules".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geo import geodetic_to_enu_km
from ..link.messages import MavCmd, MissionItemInt
from ..link.mission_client import MissionClient, MissionError, MissionTimeouts
from ..link.mission_common import normalized
from ..mission.items import to_mission_item_int, waypoints_to_items
from ..physics.kinematics import wrap_pi
from ..physics.turns import STRAIGHT_ON_RAD, lead_km, start_arc


class SwapError(Exception):
    """A mission swap failed at ``step`` (upload, set_current, verify)."""

    def __init__(self, step: str, detail: str):
        self.step, self.detail = step, detail
        super().__init__(f"mission swap failed at {step}: {detail}")


@dataclass(frozen=True)
class VehicleMission:
    """A mission as it is on the vehicle: its items, and the waypoints in local km.

    ``first_seq`` is the seq of the first route waypoint (1 for ArduPilot, whose seq 0 is home;
    0 for PX4). ``waypoints_km[i]`` is item ``first_seq + i``.
    """

    items: tuple[MissionItemInt, ...]
    waypoints_km: np.ndarray
    first_seq: int
    start_km: np.ndarray | None = None  # where the route began (ours: the planned start)

    def remaining_km(self, current_seq: int | None) -> np.ndarray:
        """The waypoints still to fly from the current item on (all if unknown)."""
        i = 0 if current_seq is None else max(current_seq - self.first_seq, 0)
        return self.waypoints_km[i:]

    def leg_start_km(self, current_seq: int | None) -> np.ndarray | None:
        """Where the leg to the current item begins: the waypoint before it, or the route's
        start for the first one (None when that is not known, e.g. a downloaded mission)."""
        if current_seq is None:
            return None
        i = current_seq - self.first_seq
        if i >= 1 and i <= len(self.waypoints_km):
            return self.waypoints_km[i - 1]
        return self.start_km if i == 0 else None

    @property
    def goal_km(self) -> np.ndarray | None:
        return self.waypoints_km[-1] if len(self.waypoints_km) else None


def mission_from_items(items, origin, home_first: bool) -> VehicleMission:
    """The :class:`VehicleMission` of downloaded items (NAV_WAYPOINTs in global frames)."""
    items = tuple(items)
    first = 1 if home_first and items else 0
    wps = [it for it in items[first:] if int(it.command) == MavCmd.NAV_WAYPOINT]
    home_alt = float(items[0].alt_m) if home_first and items else float(origin.alt_m)
    pts = []
    for it in wps:
        alt = float(it.alt_m)
        if int(it.frame) in (3, 6):  # relative to home
            alt += home_alt
        pts.append(geodetic_to_enu_km(float(it.lat_deg), float(it.lon_deg), alt, origin))
    return VehicleMission(items, np.array(pts, dtype=float).reshape(-1, 3), first)


def along_course(point_km, here_km, course_rad: float) -> tuple[float, float]:
    """``(ahead, off)`` km: how far ``point_km`` lies ahead of ``here_km`` along the course
    line, and how far off it (horizontally)."""
    d = (np.asarray(point_km, dtype=float) - np.asarray(here_km, dtype=float))[:2]
    u = np.array([math.cos(course_rad), math.sin(course_rad)])
    return float(d @ u), abs(float(d[0] * u[1] - d[1] * u[0]))


def start_worth_keeping(start_km, here_km, course_rad: float, min_ahead_km: float,
                        max_off_km: float = 0.2) -> bool:
    """Whether a route's start (the vehicle's predicted position it was planned from) should
    be uploaded as its first waypoint: when it lies ahead on the vehicle's course line (within
    ``max_off_km`` of it) by more than ``min_ahead_km``. A route planned from well ahead (a
    resumed plan starts several cycles ahead of the vehicle) is otherwise flown from where the
    vehicle is straight to its second point, cutting the corner the planner placed; one
    planned from just ahead is passed before the upload takes effect."""
    along, off = along_course(start_km, here_km, course_rad)
    return along > min_ahead_km and off <= max_off_km


def entry_corner(route_km, here_km, course_rad: float, limits) -> np.ndarray:
    """The waypoint to upload for a kept start (:func:`start_worth_keeping`): the corner the
    autopilot turns at so that it flies the start turn the route was planned and judged
    with.

    The route's first edge was priced as flown from its start P on ``course_rad``: an arc at
    the bank limit from P, then straight to the second point W (``cost.start_arc``). A
    waypoint is flown with turn anticipation instead: the turn begins r_min tan(theta / 2)
    before it (sim/guidance.py; ArduPilot and PX4 anticipate turns too), so uploading P
    makes the vehicle turn that much earlier than planned. The corner
    C = P + r_min tan(theta / 2) on the course line is where the arc's two tangents meet, so
    the turn anticipated at C is the planned arc from P. When that lead
    does not fit (more than half the leg from the vehicle to C or from C to W, where the
    autopilot shortens it), or there is no turn, P itself is returned. C's altitude is P's
    and W's interpolated by distance."""
    route = np.asarray(route_km, dtype=float).reshape(-1, 3)
    p, w = route[0], route[1]
    d = w - p
    length = float(np.hypot(d[0], d[1]))
    if length <= 1e-9:
        return p.copy()
    r = limits.min_turn_radius_km
    remaining, out = start_arc(p[:2], float(course_rad), [math.atan2(d[1], d[0])], [length], r)
    theta = abs(float(wrap_pi(out[0] - course_rad)))
    if remaining[0] < 0 or theta < STRAIGHT_ON_RAD:
        return p.copy()
    lead = float(lead_km(r, theta))
    u = np.array([math.cos(course_rad), math.sin(course_rad)])
    c = p[:2] + lead * u
    leg_in = float(np.hypot(*(c - np.asarray(here_km, dtype=float)[:2])))
    leg_out = float(np.hypot(*(w[:2] - c)))
    if lead > 0.5 * min(leg_in, leg_out):
        return p.copy()
    z = p[2] + (w[2] - p[2]) * lead / (lead + leg_out)
    return np.array([c[0], c[1], z])


def build_mission(route_km, origin, home_first: bool, home_lla=None,
                  target_system: int = 1, target_component: int = 1,
                  entry_km=None, here_km=None) -> VehicleMission:
    """Items for a planned route: every waypoint after the first (the vehicle's own position),
    in MAV_FRAME_GLOBAL_INT (altitude AMSL), with ArduPilot's home item at seq 0 if asked.
    ``entry_km``: a waypoint flown first, in place of the route's start (a kept start, as
    :func:`entry_corner` places it); its leg begins at ``here_km``, the vehicle's position."""
    route = np.asarray(route_km, dtype=float).reshape(-1, 3)
    wp = route[1:] if entry_km is None else np.vstack(
        [np.asarray(entry_km, dtype=float).reshape(1, 3), route[1:]])
    items = waypoints_to_items(wp, origin, frame="amsl", home=home_first, home_lla=home_lla,
                               int_frames=True)
    msgs = tuple(to_mission_item_int(it, target_system, target_component) for it in items)
    # the waypoints as they will read back (lat/lon on the 1e-7 deg grid)
    back = np.array([geodetic_to_enu_km(m.lat_deg, m.lon_deg, m.alt_m, origin)
                     for m in msgs[1 if home_first else 0:]], dtype=float).reshape(-1, 3)
    leg_from = route[0] if entry_km is None else here_km
    return VehicleMission(msgs, back, 1 if home_first else 0,
                          None if leg_from is None else np.array(leg_from, dtype=float))


def _same(a: MissionItemInt, b: MissionItemInt) -> bool:
    a, b = normalized(a), normalized(b)
    return (int(a.seq) == int(b.seq) and int(a.command) == int(b.command)
            and int(a.frame) % 5 == int(b.frame) % 5  # GLOBAL(0) ~ GLOBAL_INT(5), 3 ~ 6
            and abs(a.lat_deg - b.lat_deg) < 2e-7 and abs(a.lon_deg - b.lon_deg) < 2e-7
            and abs(a.alt_m - b.alt_m) < 0.05)


def first_ahead(waypoints_km, here_km, course_rad: float) -> int:
    """Index of the waypoint the vehicle should fly to first: past the leading waypoints that
    now lie behind it (along its course), never past the last one.

    An upload on a lossy link can take seconds while the vehicle flies on: a route's first
    waypoint can be behind it by the time the mission is set current, and flying back to it
    is a U-turn. A planned first waypoint is never behind (eq. 3 bounds the start turn at
    phi_max), so one behind is one that was passed."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    i = 0
    while i < len(wp) - 1 and along_course(wp[i], here_km, course_rad)[0] <= 0.0:
        i += 1
    return i


def swap_mission(client: MissionClient, mission: VehicleMission, first_new_seq,
                 timeouts: MissionTimeouts | None = None, verify: bool = True,
                 skip_seq0: bool = False, restart_leg: bool = False) -> int:
    """Upload ``mission``, set the current item to ``first_new_seq``, confirm, verify; the
    seq set current.

    ``first_new_seq``: a seq, or a function giving it, called once the upload is accepted
    (the vehicle has moved on meanwhile: :func:`first_ahead`). ``skip_seq0``: do not compare
    item 0 in the check (ArduPilot rewrites its home item).

    ``restart_leg``: set it current a second time. ArduPlane (4.5.6) flies the leg to an item
    set current by MAV_CMD_DO_SET_MISSION_CURRENT along the line from its previous target
    when it has reached a waypoint since the last set-current (the handler clears its
    cross-track flag only after starting the item): after a swap, a line from the old
    mission's target, kilometres from the vehicle. The second set-current, the flag clear,
    starts the leg at the vehicle, as the route was priced (docs/operations.md, "ArduPilot
    Plane").
    """
    try:
        client.upload(mission.items, timeouts=timeouts)
    except MissionError as exc:
        raise SwapError("upload", str(exc)) from exc
    if callable(first_new_seq):
        first_new_seq = first_new_seq()
    try:
        client.set_current(first_new_seq, timeouts=timeouts)
        if restart_leg:
            client.set_current(first_new_seq, timeouts=timeouts)
    except MissionError as exc:
        raise SwapError("set_current", str(exc)) from exc
    if not verify:
        return first_new_seq
    try:
        got = client.download(timeouts=timeouts)
    except MissionError as exc:
        raise SwapError("verify", f"download: {exc}") from exc
    if len(got) != len(mission.items):
        raise SwapError("verify", f"{len(got)} items on the vehicle, {len(mission.items)} sent")
    start = 1 if skip_seq0 else 0
    for a, b in zip(got[start:], mission.items[start:], strict=True):
        if not _same(a, b):
            raise SwapError("verify", f"item {b.seq} on the vehicle differs from the one sent")
    return first_new_seq
