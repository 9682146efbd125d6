"""Mission items in the project's own terms, and builders from a planned route and threats.

A :class:`MissionItem` is one mission item as the project handles it (the fields of
MISSION_ITEM_INT, with units in the names and latitude / longitude in degrees, not degE7). It is
not a wire message: :func:`to_mission_item_int` and :func:`from_mission_item_int` convert to and
from the link layer's :class:`~stealth_onboard.link.messages.MissionItemInt`. The builders turn a
route planned in the local frame (km, x east, y north, z up) into NAV_WAYPOINT items, and threats
into fence circle-exclusion items; the file formats (:mod:`.qgc_plan`, :mod:`.qgc_wpl`) read and
write these items. Nothing here imports pymavlink.

Latitudes and longitudes built here are rounded to 1e-7 degree (about 1.1 cm): that is what
MISSION_ITEM_INT carries and what the autopilot stores, so every format and every upload gives
back exactly the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..geo import GeodeticOrigin, enu_km_to_geodetic
from ..link.messages import MavCmd, MavFrame, MavMissionType, MissionItemInt
from ..link.mission_common import INT_FRAME

__all__ = [
    "ALTITUDE_FRAMES",
    "MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION",
    "MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL",
    "MAV_FRAME_GLOBAL_INT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT",
    "MISSION_TYPE_FENCE",
    "MISSION_TYPE_MISSION",
    "MissionItem",
    "altitude_reference",
    "from_mission_item_int",
    "int_frame",
    "non_int_frame",
    "quantize_deg",
    "renumbered",
    "threat_fence_items",
    "to_mission_item_int",
    "waypoints_to_items",
]

MAV_CMD_NAV_WAYPOINT = int(MavCmd.NAV_WAYPOINT)  # 16
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_INCLUSION)  # 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_EXCLUSION)  # 5004
MAV_FRAME_GLOBAL = int(MavFrame.GLOBAL)  # 0: altitude AMSL
MAV_FRAME_GLOBAL_RELATIVE_ALT = int(MavFrame.GLOBAL_RELATIVE_ALT)  # 3: altitude above home
MAV_FRAME_GLOBAL_INT = int(MavFrame.GLOBAL_INT)  # 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = int(MavFrame.GLOBAL_RELATIVE_ALT_INT)  # 6
MISSION_TYPE_MISSION = int(MavMissionType.MISSION)  # 0
MISSION_TYPE_FENCE = int(MavMissionType.FENCE)  # 1

#: ``frame=`` names of :func:`waypoints_to_items` -> (frame, its _INT variant).
ALTITUDE_FRAMES: dict[str, tuple[int, int]] = {
    "amsl": (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT),
    "relative": (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
}

_INT = {int(k): int(v) for k, v in INT_FRAME.items()}
_NON_INT = {v: k for k, v in _INT.items()}
_REFERENCE = {
    int(MavFrame.GLOBAL): "amsl",
    int(MavFrame.GLOBAL_RELATIVE_ALT): "relative",
    int(MavFrame.GLOBAL_TERRAIN_ALT): "terrain",
}


@dataclass(frozen=True, kw_only=True, slots=True)
class MissionItem:
    """One mission item in the project's terms (MISSION_ITEM_INT's fields, lat/lon in degrees).

    ``seq`` is the index in its list (mission or fence), ``command`` a MAV_CMD, ``frame`` a
    MAV_FRAME. For NAV_WAYPOINT: ``param1`` hold time (s), ``param2`` acceptance radius (m, 0 =
    the autopilot's default), ``param3`` pass radius (m), ``param4`` yaw (deg). For the fence
    circle commands: ``param1`` radius (m). ``lat_deg`` / ``lon_deg`` WGS84 degrees; ``alt_m``
    metres, AMSL or above home according to ``frame``. ``mission_type`` 0 MISSION, 1 FENCE,
    2 RALLY.
    """

    seq: int
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    autocontinue: bool = True
    current: bool = False
    mission_type: int = MISSION_TYPE_MISSION

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """The seven MAVLink params: param1..4, x (lat), y (lon), z (alt)."""
        return (self.param1, self.param2, self.param3, self.param4,
                self.lat_deg, self.lon_deg, self.alt_m)


def non_int_frame(frame: int) -> int:
    """The MISSION_ITEM frame for a MISSION_ITEM_INT one (5 -> 0, 6 -> 3, 11 -> 10)."""
    return _NON_INT.get(int(frame), int(frame))


def int_frame(frame: int) -> int:
    """The MISSION_ITEM_INT frame for a MISSION_ITEM one (0 -> 5, 3 -> 6, 10 -> 11)."""
    return _INT.get(int(frame), int(frame))


def altitude_reference(frame: int) -> str | None:
    """``"amsl"``, ``"relative"`` (above home) or ``"terrain"`` for a global frame, else None."""
    return _REFERENCE.get(non_int_frame(frame))


def quantize_deg(value):
    """Round degrees to 1e-7 (the degE7 resolution of MISSION_ITEM_INT); scalar or array."""
    q = np.round(np.asarray(value, dtype=float) * 1e7) / 1e7
    return float(q) if np.ndim(q) == 0 else q


def waypoints_to_items(
    waypoints_km,
    origin: GeodeticOrigin,
    *,
    frame: str = "amsl",
    acceptance_radius_m: float = 0.0,
    pass_radius_m: float = 0.0,
    hold_s: float = 0.0,
    home: bool = True,
    home_lla: tuple[float, float, float] | None = None,
    int_frames: bool = False,
) -> tuple[MissionItem, ...]:
    """NAV_WAYPOINT items for a route.

    ``waypoints_km``: (N, 3) x east, y north, z up, km in the local frame of ``origin``.
    ``frame``: ``"amsl"`` (MAV_FRAME_GLOBAL, altitude metres AMSL) or ``"relative"``
    (MAV_FRAME_GLOBAL_RELATIVE_ALT, metres above home); ``int_frames`` gives the _INT variants
    (5 / 6) instead. ``acceptance_radius_m`` (param2; 0 leaves it to the autopilot, e.g.
    ArduPilot's WP_RADIUS), ``pass_radius_m`` (param3) and ``hold_s`` (param1) apply to every
    waypoint.

    ``home=True`` puts a home item at seq 0, ArduPilot style (NAV_WAYPOINT, absolute frame,
    altitude AMSL, ``current`` set); the route then starts at seq 1. ``home_lla`` is that home
    (lat deg, lon deg, alt m AMSL); by default the frame origin. Relative altitudes are relative
    to this home in either case. With ``home=False`` (PX4 style) the first waypoint is seq 0 and
    ``current``.
    """
    if frame not in ALTITUDE_FRAMES:
        raise ValueError(f"frame must be one of {sorted(ALTITUDE_FRAMES)}, got {frame!r}")
    wp = np.asarray(waypoints_km, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) == 0:
        raise ValueError(f"waypoints_km must have shape (N, 3) with N >= 1, got {wp.shape}")
    if not np.all(np.isfinite(wp)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(wp), axis=1))[0])
        raise ValueError(f"waypoints_km[{bad}] is not finite: {wp[bad].tolist()}")
    for name, value in (("acceptance_radius_m", acceptance_radius_m),
                        ("pass_radius_m", pass_radius_m), ("hold_s", hold_s)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if home_lla is None:
        home_lla = (origin.lat_deg, origin.lon_deg, origin.alt_m)
    home_lat, home_lon, home_alt = (float(v) for v in home_lla)
    wp_frame = ALTITUDE_FRAMES[frame][1 if int_frames else 0]
    lat, lon, alt = enu_km_to_geodetic(wp[:, 0], wp[:, 1], wp[:, 2], origin)
    lat, lon = quantize_deg(lat), quantize_deg(lon)
    if frame == "relative":
        alt = alt - home_alt
    items: list[MissionItem] = []
    if home:
        items.append(MissionItem(
            seq=0, command=MAV_CMD_NAV_WAYPOINT,
            frame=MAV_FRAME_GLOBAL_INT if int_frames else MAV_FRAME_GLOBAL,
            lat_deg=quantize_deg(home_lat), lon_deg=quantize_deg(home_lon), alt_m=home_alt,
            current=True))
    for i in range(len(wp)):
        items.append(MissionItem(
            seq=len(items), command=MAV_CMD_NAV_WAYPOINT, frame=wp_frame,
            param1=float(hold_s), param2=float(acceptance_radius_m),
            param3=float(pass_radius_m), param4=0.0,
            lat_deg=float(lat[i]), lon_deg=float(lon[i]), alt_m=float(alt[i]),
            current=not items))
    return tuple(items)


def threat_fence_items(
    threats: Iterable,
    origin: GeodeticOrigin,
    radius_m_for: Callable[[object], float],
    *,
    int_frames: bool = False,
) -> tuple[MissionItem, ...]:
    """One NAV_FENCE_CIRCLE_EXCLUSION item (mission_type FENCE) per threat.

    ``threats``: objects with ``x_km``, ``y_km``, ``z_km`` (local frame) and ``id``, such as
    :class:`stealth_onboard.scenario.Threat`. ``radius_m_for(threat)``: the circle's radius in
    metres (see :func:`stealth_onboard.mission.threat_zones.detection_radius_for`). The centre
    is the threat's position; ``alt_m`` is 0 (unused by the command); ``frame`` is
    MAV_FRAME_GLOBAL (or GLOBAL_INT), as QGroundControl and MAVSDK use for fence items.
    """
    items = []
    for threat in threats:
        radius = float(radius_m_for(threat))
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"threat {getattr(threat, 'id', threat)!r}: fence radius must be a "
                             f"positive number of metres, got {radius!r}")
        lat, lon, _ = enu_km_to_geodetic(threat.x_km, threat.y_km, threat.z_km, origin)
        items.append(MissionItem(
            seq=len(items), command=MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            frame=MAV_FRAME_GLOBAL_INT if int_frames else MAV_FRAME_GLOBAL,
            param1=radius, lat_deg=quantize_deg(lat), lon_deg=quantize_deg(lon), alt_m=0.0,
            autocontinue=False, mission_type=MISSION_TYPE_FENCE))
    return tuple(items)


def renumbered(items: Sequence[MissionItem], start: int = 0) -> tuple[MissionItem, ...]:
    """The same items with ``seq`` = start, start + 1, ..."""
    return tuple(replace(it, seq=start + i) for i, it in enumerate(items))


def to_mission_item_int(item: MissionItem, target_system: int = 0,
                        target_component: int = 0) -> MissionItemInt:
    """The link layer's MISSION_ITEM_INT for ``item`` (global frames in their _INT form)."""
    return MissionItemInt(
        target_system=target_system, target_component=target_component, seq=item.seq,
        frame=int_frame(item.frame), command=item.command, current=int(item.current),
        autocontinue=int(item.autocontinue), param1=item.param1, param2=item.param2,
        param3=item.param3, param4=item.param4, lat_deg=item.lat_deg, lon_deg=item.lon_deg,
        alt_m=item.alt_m, mission_type=int(item.mission_type))


def from_mission_item_int(msg: MissionItemInt) -> MissionItem:
    """A :class:`MissionItem` from the link layer's MISSION_ITEM_INT (frame kept as sent)."""
    return MissionItem(
        seq=int(msg.seq), command=int(msg.command), frame=int(msg.frame),
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
        param4=float(msg.param4), lat_deg=float(msg.lat_deg), lon_deg=float(msg.lon_deg),
        alt_m=float(msg.alt_m), autocontinue=bool(msg.autocontinue), current=bool(msg.current),
        mission_type=int(msg.mission_type))
