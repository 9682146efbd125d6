"""Waypoint-following guidance with turn anticipation, loiter and RTL (pure: no I/O, no clock).

Lateral guidance is a *vector-field* path follower (Nelson, Barber, McLain & Beard, "Vector
field path following for miniature air vehicles", IEEE T-RO 2007), a standard alternative to
L1 that gives a clean bound on how close the track passes each waypoint:

- **Straight leg** A -> B: desired course ``chi_l - chi_inf * (2 / pi) * atan(e / L_e)`` with
  ``e`` the signed cross-track error (left positive), ``chi_inf`` the approach angle (60 deg)
  and ``L_e = r_min`` the field's length scale.
- **Orbit** (loiter, RTL) of radius R about a centre: ``chi = angle + lambda * (pi / 2 +
  atan(k (d - R) / R))`` plus the feed-forward turn rate ``v / R``; clockwise by default.
- The course error becomes a turn-rate command ``omega = err / tau_chi`` and the roll command
  ``roll = -atan(v * omega / g)``, clipped to the bank limit (positive roll = right turn).

**Turn anticipation.** On leg A -> B with next waypoint C and a turn of theta at B, the leg is
switched to B -> C when the along-track distance left to B falls to the lead distance
``r_min tan(theta / 2)`` (capped at half of the shorter adjacent leg), r_min being the minimum
turn radius at the bank limit in force. That is the point where the arc of radius r_min tangent
to both legs begins, the same turn model as :mod:`stealth_onboard.physics.trajectory`. The turn
then saturates at the bank limit, so the vehicle flies that arc, late by the roll-in time
``T = max_roll / roll_rate`` at most. MISSION_ITEM_REACHED for B is reported at the switch.
The last waypoint (no turn after it) is reached when it is abeam (along-track distance <= 0) or
within its acceptance radius.

**Passing-distance bound.** For a waypoint B whose incoming leg has been flown long enough to
converge onto it and whose lead fits (the flyability condition of ``physics.limits``), the
track's closest approach to B (3D) is at most::

    d_pass(theta) = r_min * (1 / cos(theta / 2) - 1) + v * T / 2 + 20 m

the first term is the distance from a corner to the inscribed arc, the second the delay of the
arc by the roll-in (the bank grows linearly over T), the last a margin for integration and
altitude tracking. :func:`passing_distance_bound_km` computes it; tests check it on flown tracks
(typically the track passes well inside it).

**Altitude.** On a leg the reference altitude is interpolated along the leg; the flight-path
command is ``atan(slope + (z_ref - z) / (v * tau_z))``, clipped to the pitch limit.

Modes: AUTO (the mission, then a loiter about the last waypoint), LOITER (a circle through the
current position, tangent to the current course), RTL (a loiter about home at the altitude
RTL began, reached by the orbit field from wherever the vehicle is). Loiters use radius
``loiter_radius_factor * r_min`` (default 1.25): an orbit at exactly r_min would need the whole
bank limit as feed-forward and leave no authority to correct any error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from sim.vehicle import AirframeLimits, AirState, wrap_pi
from stealth_onboard.physics.turns import lead_km


class Mode(Enum):
    AUTO = "AUTO"
    LOITER = "LOITER"
    RTL = "RTL"


@dataclass(frozen=True, slots=True)
class NavItem:
    """One navigation target of a mission: ``seq`` is its mission item number.

    ``kind`` is ``"waypoint"`` (fly to it, go on), ``"loiter"`` (fly to it and circle there) or
    ``"rtl"`` (return to launch). ``acceptance_km`` 0: reached when abeam or at the turn point.
    """

    seq: int
    x_km: float
    y_km: float
    z_km: float
    kind: str = "waypoint"
    acceptance_km: float = 0.0

    @property
    def xyz_km(self) -> tuple[float, float, float]:
        return (self.x_km, self.y_km, self.z_km)


@dataclass(frozen=True, slots=True)
class GuidanceParams:
    approach_angle_deg: float = 60.0  # chi_inf of the straight-line field
    course_time_constant_s: float = 1.0  # tau_chi
    cross_track_scale: float = 1.0  # L_e = cross_track_scale * r_min
    orbit_gain: float = 2.0  # k of the orbit field
    altitude_time_constant_s: float = 6.0  # tau_z
    loiter_radius_factor: float = 1.25  # loiter radius / r_min
    loiter_clockwise: bool = True


@dataclass(frozen=True, slots=True)
class GuidanceOutput:
    roll_cmd_rad: float
    pitch_cmd_rad: float
    reached: tuple[int, ...] = ()  # seqs reached in this update, in order
    current_seq: int | None = None
    mission_complete: bool = False


def passing_distance_bound_km(turn_rad: float, limits: AirframeLimits) -> float:
    """The documented bound on the closest approach to a waypoint with a turn of ``turn_rad``.

    ``r_min (sec(theta/2) - 1) + v T / 2 + 20 m``, km (see the module docstring).
    """
    r = limits.min_turn_radius_km
    th = min(abs(turn_rad), math.radians(179.0))
    return (r * (1.0 / math.cos(th / 2.0) - 1.0)
            + limits.speed_m_s * limits.roll_in_time_s / 2.0 / 1000.0 + 0.020)


def turn_angle_rad(a, b, c) -> float:
    """Horizontal heading change at ``b`` of the route a -> b -> c, rad in [0, pi]."""
    ux, uy = b[0] - a[0], b[1] - a[1]
    vx, vy = c[0] - b[0], c[1] - b[1]
    nu, nv = math.hypot(ux, uy), math.hypot(vx, vy)
    if nu < 1e-9 or nv < 1e-9:
        return 0.0
    return math.acos(max(-1.0, min(1.0, (ux * vx + uy * vy) / (nu * nv))))


@dataclass
class _Orbit:
    cx_km: float
    cy_km: float
    z_km: float
    radius_km: float
    clockwise: bool


@dataclass
class Guidance:
    """Mission-following guidance. Feed it the state each step: :meth:`update`.

    ``items`` is the navigation part of the mission (non-navigation items are the autopilot's
    business); ``home_km`` the RTL point.
    """

    limits: AirframeLimits
    home_km: tuple[float, float, float] = (0.0, 0.0, 0.0)
    params: GuidanceParams = field(default_factory=GuidanceParams)
    mode: Mode = Mode.AUTO
    items: list[NavItem] = field(default_factory=list)
    index: int = 0  # active item in ``items``
    complete: bool = False
    _leg_from: tuple[float, float, float] | None = None
    _orbit: _Orbit | None = None

    # -- commands ------------------------------------------------------------------------

    def set_mission(self, items: list[NavItem], state: AirState, index: int = 0) -> None:
        """A new mission, flown from item ``index``; the first leg starts where the vehicle is."""
        self.items = list(items)
        self.set_index(index, state)

    def keep_leg(self, items: list[NavItem], state: AirState) -> None:
        """Replace the mission but keep flying the current leg: ``items[0]`` is the target
        being flown (kept with its leg origin), the rest follow it (ArduPilot's behaviour when
        a mission is uploaded in flight)."""
        frm = self._leg()[0] if (self.items and not self.complete) else state.xyz_km
        self.items, self.index = list(items), 0
        self._leg_from = frm
        self.complete = not self.items

    def set_index(self, index: int, state: AirState) -> None:
        """Fly straight to item ``index`` from the current position (set-current in flight)."""
        self.index = max(0, min(index, len(self.items)))
        self._leg_from = state.xyz_km
        self.complete = self.index >= len(self.items)
        if self.mode is Mode.AUTO:
            self._orbit = None
            if self.complete:
                self._end_of_mission(state)

    def set_mode(self, mode: Mode, state: AirState) -> None:
        if mode is self.mode and mode is not Mode.AUTO:
            return
        self.mode = mode
        if mode is Mode.LOITER:
            self._orbit = self._tangent_orbit(state)
        elif mode is Mode.RTL:
            self._orbit = _Orbit(self.home_km[0], self.home_km[1], state.z_km,
                                 self.loiter_radius_km, self.params.loiter_clockwise)
        else:
            self._orbit = None
            self._leg_from = state.xyz_km
            if self.complete:
                self._end_of_mission(state)

    @property
    def loiter_radius_km(self) -> float:
        return self.params.loiter_radius_factor * self.limits.min_turn_radius_km

    @property
    def current_seq(self) -> int | None:
        if 0 <= self.index < len(self.items):
            return self.items[self.index].seq
        return self.items[-1].seq if self.items else None

    # -- the control law -----------------------------------------------------------------

    def update(self, state: AirState) -> GuidanceOutput:
        reached: list[int] = []
        if not self.items:
            self.complete = True  # nothing to fly: circle where we are
        if self.mode is Mode.AUTO and not self.complete and self._orbit is None:
            self._advance(state, reached)
        if self._orbit is not None or self.mode is not Mode.AUTO or self.complete:
            if self._orbit is None:
                self._orbit = self._tangent_orbit(state)
            roll, pitch = self._fly_orbit(state, self._orbit)
        else:
            roll, pitch = self._fly_leg(state)
        return GuidanceOutput(roll, pitch, tuple(reached), self.current_seq, self.complete)

    def _leg(self) -> tuple[tuple[float, float, float], NavItem]:
        frm = self._leg_from
        if self.index > 0 and frm is None:
            frm = self.items[self.index - 1].xyz_km
        assert frm is not None
        return frm, self.items[self.index]

    def _lead_km(self, a, b: NavItem) -> float:
        if self.index + 1 >= len(self.items) or b.kind != "waypoint":
            return 0.0
        c = self.items[self.index + 1]
        if c.kind == "rtl":
            return 0.0
        th = turn_angle_rad(a, b.xyz_km, c.xyz_km)
        leg_in = math.hypot(b.x_km - a[0], b.y_km - a[1])
        leg_out = math.hypot(c.x_km - b.x_km, c.y_km - b.y_km)
        lead = float(lead_km(self.limits.min_turn_radius_km, th))
        return min(lead, 0.5 * min(leg_in, leg_out))

    def _advance(self, state: AirState, reached: list[int]) -> None:
        # At most a few switches per update (a zero-length leg is passed at once).
        for _ in range(4):
            if self.index >= len(self.items):
                return
            b = self.items[self.index]
            if b.kind == "rtl":
                reached.append(b.seq)
                self.complete = True
                self.set_mode(Mode.RTL, state)
                return
            a, _ = self._leg()
            ux, uy = b.x_km - a[0], b.y_km - a[1]
            n = math.hypot(ux, uy)
            dx, dy = b.x_km - state.x_km, b.y_km - state.y_km
            along = (ux * dx + uy * dy) / n if n > 1e-9 else 0.0
            dist = math.hypot(dx, dy)
            lead = self._lead_km(a, b)
            if not (along <= lead or dist <= b.acceptance_km):
                return
            reached.append(b.seq)
            if b.kind == "loiter":
                self.complete = self.index + 1 >= len(self.items)
                self._orbit = _Orbit(b.x_km, b.y_km, b.z_km, self.loiter_radius_km,
                                     self.params.loiter_clockwise)
                return
            self._leg_from = None
            self.index += 1
            if self.index >= len(self.items):
                self.index = len(self.items) - 1
                self.complete = True
                self._end_of_mission(state)
                return

    def _end_of_mission(self, state: AirState) -> None:
        if self.items:
            last = self.items[-1]
            self._orbit = _Orbit(last.x_km, last.y_km, last.z_km, self.loiter_radius_km,
                                 self.params.loiter_clockwise)
        else:
            self._orbit = self._tangent_orbit(state)

    def _tangent_orbit(self, state: AirState) -> _Orbit:
        r = self.loiter_radius_km
        cw = self.params.loiter_clockwise
        # centre to the right of the course for a clockwise orbit, to the left otherwise
        side = -math.pi / 2 if cw else math.pi / 2
        a = state.course_rad + side
        return _Orbit(state.x_km + r * math.cos(a), state.y_km + r * math.sin(a), state.z_km,
                      r, cw)

    def _roll_for(self, state: AirState, course_err: float, ff_rate: float = 0.0) -> float:
        lim = self.limits
        omega = ff_rate + wrap_pi(course_err) / self.params.course_time_constant_s
        roll = -math.atan(lim.speed_m_s * omega / lim.g_m_s2)
        return max(-lim.max_roll_rad, min(lim.max_roll_rad, roll))

    def _pitch_for(self, state: AirState, z_ref_km: float, slope: float = 0.0) -> float:
        lim = self.limits
        tau = self.params.altitude_time_constant_s
        g = math.atan(slope + (z_ref_km - state.z_km) * 1000.0 / (lim.speed_m_s * tau))
        return max(-lim.max_pitch_rad, min(lim.max_pitch_rad, g))

    def _fly_leg(self, state: AirState) -> tuple[float, float]:
        a, b = self._leg()
        ux, uy = b.x_km - a[0], b.y_km - a[1]
        n = math.hypot(ux, uy)
        if n < 1e-9:
            chi_d = math.atan2(b.y_km - state.y_km, b.x_km - state.x_km)
            return self._roll_for(state, chi_d - state.course_rad), self._pitch_for(
                state, b.z_km)
        ux, uy = ux / n, uy / n
        px, py = state.x_km - a[0], state.y_km - a[1]
        e = ux * py - uy * px  # km, left of the track positive
        chi_l = math.atan2(uy, ux)
        le = self.params.cross_track_scale * self.limits.min_turn_radius_km
        chi_inf = math.radians(self.params.approach_angle_deg)
        chi_d = chi_l - chi_inf * (2.0 / math.pi) * math.atan(e / le)
        frac = max(0.0, min(1.0, (ux * px + uy * py) / n))
        z_ref = a[2] + (b.z_km - a[2]) * frac
        slope = (b.z_km - a[2]) / n if 0.0 < frac < 1.0 else 0.0
        return self._roll_for(state, chi_d - state.course_rad), self._pitch_for(
            state, z_ref, slope)

    def _fly_orbit(self, state: AirState, o: _Orbit) -> tuple[float, float]:
        dx, dy = state.x_km - o.cx_km, state.y_km - o.cy_km
        d = math.hypot(dx, dy)
        ang = math.atan2(dy, dx)
        lam = -1.0 if o.clockwise else 1.0
        chi_d = ang + lam * (math.pi / 2 + math.atan(self.params.orbit_gain * (d - o.radius_km)
                                                      / o.radius_km))
        ff = lam * self.limits.speed_m_s / (o.radius_km * 1000.0) if d < 2 * o.radius_km else 0.0
        return self._roll_for(state, chi_d - state.course_rad, ff), self._pitch_for(state, o.z_km)
