"""QGroundControl ``.plan`` files (JSON): a mission, a geofence and rally points.

Layout (QGC dev guide, file_formats/plan.md)::

    {"fileType": "Plan", "version": 1, "groundStation": "stealth-onboard",
     "mission": {"version": 2, "firmwareType", "vehicleType", "globalPlanAltitudeMode",
                 "cruiseSpeed", "hoverSpeed", "plannedHomePosition": [lat, lon, alt AMSL],
                 "items": [{"type": "SimpleItem", "command", "frame", "params": [7],
                            "autoContinue", "doJumpId", "Altitude", "AltitudeMode",
                            "AMSLAltAboveTerrain"}, ...]},
     "geoFence": {"version": 2, "polygons": [],
                  "circles": [{"version": 1, "inclusion": false,
                               "circle": {"center": [lat, lon], "radius": m}}, ...]},
     "rallyPoints": {"version": 2, "points": []}}

Home is not an item of a plan: it is ``plannedHomePosition``. An ArduPilot vehicle wants it as
mission item 0, so :meth:`QgcPlan.upload_items` puts it there for firmware type ArduPilot, as
MAVSDK's ``import_qgroundcontrol_mission`` and QGroundControl do. Frames are written in their
MISSION_ITEM form (0 / 3, not 5 / 6), as QGroundControl writes them; a NaN param is ``null``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .files import MissionFileError, atomic_write_text, read_text_file
from .items import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MissionItem,
    altitude_reference,
    non_int_frame,
)

__all__ = [
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_GENERIC",
    "MAV_AUTOPILOT_PX4",
    "MAV_TYPE_FIXED_WING",
    "QgcPlan",
    "format_plan",
    "parse_plan",
    "plan_to_json",
    "read_plan",
    "write_plan",
]

MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1

# QGroundControlQmlGlobal::AltMode
ALT_MODE_MIXED = 0
ALT_MODE_RELATIVE = 1
ALT_MODE_ABSOLUTE = 2
ALT_MODE_TERRAIN_FRAME = 4
_ALT_MODE = {"relative": ALT_MODE_RELATIVE, "amsl": ALT_MODE_ABSOLUTE,
             "terrain": ALT_MODE_TERRAIN_FRAME}
_CIRCLES = (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)


@dataclass(frozen=True, kw_only=True)
class QgcPlan:
    """The content of a ``.plan`` file.

    ``mission``: the plan's items, without home, numbered as they will be uploaded (from 1 for
    ArduPilot, whose item 0 is home; from 0 otherwise). ``planned_home_lla``: home, (lat deg,
    lon deg, alt m AMSL). ``fence``: circle inclusion / exclusion items (mission_type FENCE,
    ``param1`` radius m). ``firmware_type`` a MAV_AUTOPILOT, ``vehicle_type`` a MAV_TYPE;
    ``cruise_speed_m_s`` and ``hover_speed_m_s`` QGC's planning speeds (the latter unused by a
    fixed wing).
    """

    mission: tuple[MissionItem, ...]
    planned_home_lla: tuple[float, float, float]
    fence: tuple[MissionItem, ...] = ()
    firmware_type: int = MAV_AUTOPILOT_ARDUPILOTMEGA
    vehicle_type: int = MAV_TYPE_FIXED_WING
    cruise_speed_m_s: float = 15.0
    hover_speed_m_s: float = 5.0
    ground_station: str = "stealth-onboard"

    @property
    def home_is_item_zero(self) -> bool:
        return self.firmware_type == MAV_AUTOPILOT_ARDUPILOTMEGA

    def home_item(self) -> MissionItem:
        lat, lon, alt = self.planned_home_lla
        return MissionItem(seq=0, command=MAV_CMD_NAV_WAYPOINT, frame=MAV_FRAME_GLOBAL,
                           lat_deg=lat, lon_deg=lon, alt_m=alt, current=True)

    def upload_items(self) -> tuple[MissionItem, ...]:
        """The mission as uploaded to the vehicle: home first for ArduPilot."""
        if self.home_is_item_zero:
            return (self.home_item(), *self.mission)
        return self.mission

    @classmethod
    def from_items(cls, items: Sequence[MissionItem], *, fence: Sequence[MissionItem] = (),
                   firmware_type: int = MAV_AUTOPILOT_ARDUPILOTMEGA,
                   home_first: bool | None = None,
                   planned_home_lla: tuple[float, float, float] | None = None,
                   **kwargs) -> QgcPlan:
        """A plan from a list of items (the inverse of :meth:`upload_items`).

        ``home_first`` (default: firmware is ArduPilot) says that ``items[0]`` is home (a
        NAV_WAYPOINT in an AMSL frame, as in a QGC WPL file); it becomes ``planned_home_lla``
        unless that is given. Otherwise ``planned_home_lla`` must be given. The remaining items
        are renumbered as they will be uploaded to ``firmware_type``; ``current`` is kept for
        ArduPilot (home is current) and set on the first item for other firmware.
        """
        items = tuple(items)
        ardupilot = firmware_type == MAV_AUTOPILOT_ARDUPILOTMEGA
        if home_first is None:
            home_first = ardupilot
        if home_first:
            if not items:
                raise ValueError("no items: the first item should be home")
            home = items[0]
            if home.command != MAV_CMD_NAV_WAYPOINT or altitude_reference(home.frame) != "amsl":
                raise ValueError("item 0 must be home: a NAV_WAYPOINT in an AMSL frame, got "
                                 f"command {home.command} frame {home.frame}")
            if planned_home_lla is None:
                planned_home_lla = (home.lat_deg, home.lon_deg, home.alt_m)
            items = items[1:]
        elif planned_home_lla is None:
            raise ValueError("planned_home_lla is needed when items[0] is not home")
        first = 1 if ardupilot else 0
        mission = tuple(replace(it, seq=first + i, current=(it.current if ardupilot else i == 0))
                        for i, it in enumerate(items))
        return cls(mission=mission, fence=tuple(fence), firmware_type=firmware_type,
                   planned_home_lla=tuple(float(v) for v in planned_home_lla), **kwargs)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _param(x: float) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _simple_item(item: MissionItem, jump_id: int) -> dict[str, Any]:
    frame = non_int_frame(item.frame)
    out: dict[str, Any] = {
        "type": "SimpleItem",
        "command": int(item.command),
        "frame": frame,
        "params": [_param(p) for p in item.params],
        "autoContinue": bool(item.autocontinue),
        "doJumpId": jump_id,
    }
    ref = altitude_reference(frame)
    if ref is not None:
        out["Altitude"] = _param(item.alt_m)
        out["AltitudeMode"] = _ALT_MODE[ref]
        out["AMSLAltAboveTerrain"] = None
    return out


def _circle(item: MissionItem) -> dict[str, Any]:
    if item.command not in _CIRCLES or altitude_reference(item.frame) is None:
        raise ValueError(f"fence item {item.seq}: only circle inclusion / exclusion items in a "
                         f"global frame can be written to a plan, got command {item.command} "
                         f"frame {item.frame}")
    if not (math.isfinite(item.param1) and item.param1 > 0):
        raise ValueError(f"fence item {item.seq}: radius (param1) must be positive, "
                         f"got {item.param1!r}")
    return {"version": 1, "inclusion": item.command == MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
            "circle": {"center": [float(item.lat_deg), float(item.lon_deg)],
                       "radius": float(item.param1)}}


def plan_to_json(plan: QgcPlan) -> dict[str, Any]:
    """The JSON document of ``plan`` (a dict ready for :func:`json.dumps`)."""
    modes = {altitude_reference(it.frame) for it in plan.mission}
    modes.discard(None)
    global_mode = _ALT_MODE[modes.pop()] if len(modes) == 1 else (
        ALT_MODE_ABSOLUTE if not modes else ALT_MODE_MIXED)
    lat, lon, alt = (float(v) for v in plan.planned_home_lla)
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": plan.ground_station,
        "mission": {
            "version": 2,
            "firmwareType": int(plan.firmware_type),
            "vehicleType": int(plan.vehicle_type),
            "globalPlanAltitudeMode": global_mode,
            "cruiseSpeed": float(plan.cruise_speed_m_s),
            "hoverSpeed": float(plan.hover_speed_m_s),
            "plannedHomePosition": [lat, lon, alt],
            "items": [_simple_item(it, i + 1) for i, it in enumerate(plan.mission)],
        },
        "geoFence": {"version": 2, "polygons": [], "circles": [_circle(f) for f in plan.fence]},
        "rallyPoints": {"version": 2, "points": []},
    }


def format_plan(plan: QgcPlan) -> str:
    """The text of the ``.plan`` file for ``plan`` (indented JSON, NaN written as null)."""
    return json.dumps(plan_to_json(plan), indent=4, allow_nan=False) + "\n"


def write_plan(path: str | Path, plan: QgcPlan) -> Path:
    """Write ``plan`` to ``path`` atomically (see :func:`.files.atomic_write_text`)."""
    return atomic_write_text(path, format_plan(plan))


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


class _Json:
    """A JSON value at a path in a file, read with checks whose errors name the path."""

    def __init__(self, value: Any, source: str, path: str = ""):
        self.value, self.source, self.path = value, source, path

    def error(self, expected: str, got: Any = None) -> MissionFileError:
        return MissionFileError(self.source, self.path, expected, got)

    def _child_path(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        return f"{self.path}.{key}" if self.path else key

    def get(self, key: str, required: bool = True) -> _Json:
        if not isinstance(self.value, dict):
            raise self.error("an object", type(self.value).__name__)
        if key not in self.value:
            if required:
                raise MissionFileError(self.source, self._child_path(key),
                                       "a value (the field is missing)")
            return _Json(None, self.source, self._child_path(key))
        return _Json(self.value[key], self.source, self._child_path(key))

    def items(self, length: int | None = None) -> list[_Json]:
        if not isinstance(self.value, list):
            raise self.error("a list", _short(self.value))
        if length is not None and len(self.value) != length:
            raise self.error(f"a list of {length} values", len(self.value))
        return [_Json(v, self.source, self._child_path(i)) for i, v in enumerate(self.value)]

    def number(self, lo: float = -math.inf, hi: float = math.inf,
               null_is_nan: bool = False) -> float:
        v = self.value
        if v is None and null_is_nan:
            return math.nan
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
                not lo <= v <= hi):
            if math.isinf(lo) and math.isinf(hi):
                what = "a number"
            elif math.isinf(hi):
                what = f"a number >= {lo:g}"
            else:
                what = f"a number in [{lo:g}, {hi:g}]"
            raise self.error(what + (" or null" if null_is_nan else ""), _short(v))
        return float(v)

    def integer(self, lo: int, hi: int) -> int:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.error(f"an integer in [{lo}, {hi}]", _short(v))
        return v

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.error("true or false", _short(self.value))
        return self.value

    def equals(self, expected: Any) -> None:
        if self.value != expected or isinstance(self.value, bool) != isinstance(expected, bool):
            raise self.error(repr(expected), _short(self.value))


def _short(v: Any) -> Any:
    text = repr(v)
    return v if len(text) <= 60 else text[:57] + "..."


def read_plan(path: str | Path) -> QgcPlan:
    """Read and validate a ``.plan`` file. Every problem raises :class:`MissionFileError`
    naming the file and the JSON path of the bad field (or the line of a JSON syntax error)."""
    path = Path(path)
    text = read_text_file(path, ".plan file")
    return parse_plan(text, str(path))


def parse_plan(text: str, source: str = "<string>") -> QgcPlan:
    """A :class:`QgcPlan` from the text of a ``.plan`` file; ``source`` names it in errors."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(source, f"column {exc.colno}", "valid JSON", detail=exc.msg,
                               line=exc.lineno) from exc
    root = _Json(doc, source)
    root.get("fileType").equals("Plan")
    root.get("version").equals(1)
    ground_station = root.get("groundStation", required=False).value
    m = root.get("mission")
    m.get("version").equals(2)
    firmware = m.get("firmwareType").integer(0, 255)
    vehicle = m.get("vehicleType").integer(0, 255)
    cruise = m.get("cruiseSpeed").number(0.0)
    hover = m.get("hoverSpeed").number(0.0)
    home_fields = m.get("plannedHomePosition").items(3)
    home = (home_fields[0].number(-90, 90), home_fields[1].number(-180, 180),
            home_fields[2].number())
    first_seq = 1 if firmware == MAV_AUTOPILOT_ARDUPILOTMEGA else 0
    mission = []
    for i, j in enumerate(m.get("items").items()):
        mission.append(_read_simple_item(j, first_seq + i))
    if mission and first_seq == 0:
        mission[0] = replace(mission[0], current=True)
    fence = []
    f = root.get("geoFence", required=False)
    if f.value is not None:
        f.get("version").equals(2)
        polygons = f.get("polygons", required=False)
        if polygons.value not in (None, []):
            raise polygons.error("no polygons (this reader supports fence circles only)",
                                 f"{len(polygons.items())} polygon(s)")
        circles = f.get("circles", required=False)
        for c in (circles.items() if circles.value is not None else []):
            fence.append(_read_circle(c, len(fence)))
    r = root.get("rallyPoints", required=False)
    if r.value is not None:
        r.get("version").equals(2)
        points = r.get("points", required=False)
        if points.value not in (None, []):
            raise points.error("no rally points (not supported by this reader)",
                               f"{len(points.items())} point(s)")
    return QgcPlan(
        mission=tuple(mission), planned_home_lla=home, fence=tuple(fence),
        firmware_type=firmware, vehicle_type=vehicle, cruise_speed_m_s=cruise,
        hover_speed_m_s=hover,
        ground_station=ground_station if isinstance(ground_station, str) else "")


def _read_simple_item(j: _Json, seq: int) -> MissionItem:
    kind = j.get("type")
    if kind.value != "SimpleItem":
        raise kind.error('"SimpleItem" (complex items are not supported)', _short(kind.value))
    command = j.get("command").integer(0, 65535)
    frame = j.get("frame").integer(0, 255)
    params = j.get("params").items(7)
    is_global = altitude_reference(frame) is not None
    if is_global:
        lat = params[4].number(-90, 90)
        lon = params[5].number(-180, 180)
        alt = params[6].number()
    else:
        lat, lon, alt = (p.number(null_is_nan=True) for p in params[4:])
    return MissionItem(
        seq=seq, command=command, frame=frame,
        param1=params[0].number(null_is_nan=True), param2=params[1].number(null_is_nan=True),
        param3=params[2].number(null_is_nan=True), param4=params[3].number(null_is_nan=True),
        lat_deg=lat, lon_deg=lon, alt_m=alt, autocontinue=j.get("autoContinue").boolean(),
        mission_type=MISSION_TYPE_MISSION)


def _read_circle(c: _Json, seq: int) -> MissionItem:
    c.get("version").equals(1)
    inclusion = c.get("inclusion").boolean()
    circle = c.get("circle")
    center = circle.get("center").items(2)
    radius = circle.get("radius")
    radius_m = radius.number()
    if radius_m <= 0.0:
        raise radius.error("a positive radius in metres", radius.value)
    return MissionItem(
        seq=seq,
        command=MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion
        else MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        frame=MAV_FRAME_GLOBAL, param1=radius_m,
        lat_deg=center[0].number(-90, 90), lon_deg=center[1].number(-180, 180), alt_m=0.0,
        autocontinue=False, mission_type=MISSION_TYPE_FENCE)
