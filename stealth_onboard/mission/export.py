"""Export a planned route (local km) as a ground-station mission file.

The format follows the file name's extension:

- ``.plan``: a QGroundControl plan. Mission items, home as ``plannedHomePosition``, and every
  threat as a geofence exclusion circle of its detection range.
- ``.waypoints`` or ``.txt``: QGC WPL 110, the format of MAVProxy's ``wp load`` and Mission
  Planner. Home is item 0 (the convention of every tool that reads the format). The format
  cannot carry a fence: give ``fence_path`` to write the threat circles to a second QGC WPL
  file, for MAVProxy's ``fence load``.

Files are written atomically: an existing file is replaced only by a complete new one.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from ..geo import GeodeticOrigin
from .items import MissionItem, threat_fence_items, waypoints_to_items
from .qgc_plan import MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_FIXED_WING, QgcPlan, write_plan
from .qgc_wpl import write_wpl
from .threat_zones import detection_radius_for

__all__ = ["FORMATS", "ExportResult", "UnknownMissionFormat", "export_mission",
           "mission_format"]

log = logging.getLogger(__name__)

#: Extension (lower case) -> format name.
FORMATS: dict[str, str] = {".plan": "qgc_plan", ".waypoints": "qgc_wpl", ".txt": "qgc_wpl"}


class UnknownMissionFormat(ValueError):
    """The file name's extension names no mission format we write."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        suffix = Path(path).suffix or "(none)"
        super().__init__(f"{path}: unknown mission file extension {suffix!r}: use "
                         + ", ".join(FORMATS))


@dataclass(frozen=True, kw_only=True)
class ExportResult:
    """What was written: the file(s), the format, and the items in them (mission items as
    uploaded to an ArduPilot vehicle, home first; fence items)."""

    path: Path
    format: str
    mission_items: tuple[MissionItem, ...]
    fence_items: tuple[MissionItem, ...]
    fence_path: Path | None = None


def mission_format(path: str | Path) -> str:
    """``"qgc_plan"`` or ``"qgc_wpl"`` from the extension of ``path``, else
    :class:`UnknownMissionFormat`."""
    try:
        return FORMATS[Path(path).suffix.lower()]
    except KeyError:
        raise UnknownMissionFormat(path) from None


def export_mission(
    path: str | Path,
    waypoints_km,
    scenario=None,
    *,
    origin: GeodeticOrigin | None = None,
    threats: Iterable | None = None,
    radius_m_for: Callable[[object], float] | None = None,
    p_d: float = 0.5,
    cruise_speed_m_s: float | None = None,
    frame: str = "amsl",
    acceptance_radius_m: float = 0.0,
    home_lla: tuple[float, float, float] | None = None,
    firmware_type: int = MAV_AUTOPILOT_ARDUPILOTMEGA,
    fence_path: str | Path | None = None,
) -> ExportResult:
    """Write the route ``waypoints_km`` ((N, 3) km, x east, y north, z up) to ``path``.

    ``scenario`` (a :class:`~stealth_onboard.scenario.Scenario`) gives the defaults: the frame
    ``origin``, the ``threats`` (its known ones; pass the current threat picture to include
    pop-ups that have appeared), the cruise speed (``limits.speed_m_s``) and the fence radii
    (``radius_m_for``: the detection range at probability ``p_d`` for the worst-case RCS, see
    :func:`~.threat_zones.detection_radius_for`). Without a scenario, give ``origin`` and,
    with threats, ``radius_m_for``.

    ``frame`` ``"amsl"`` or ``"relative"`` (to home); ``acceptance_radius_m`` for every waypoint
    (0: the autopilot's default); ``home_lla`` (lat deg, lon deg, alt m AMSL; default the frame
    origin); ``firmware_type`` a MAV_AUTOPILOT for the ``.plan`` file (ArduPilot by default).
    """
    path = Path(path)
    fmt = mission_format(path)  # before any work: a bad name fails first
    if fence_path is not None:
        fence_path = Path(fence_path)
        if fmt != "qgc_wpl" or mission_format(fence_path) != "qgc_wpl":
            raise ValueError(f"{fence_path}: fence_path is for a QGC WPL export, and must end "
                             "in .waypoints or .txt")
    if origin is None:
        if scenario is None:
            raise ValueError("export_mission needs a scenario or an origin")
        origin = scenario.origin
    if threats is None:
        threats = () if scenario is None else tuple(t for t in scenario.threats if not t.popup)
    threats = tuple(threats)
    if threats and radius_m_for is None:
        if scenario is None:
            raise ValueError("export_mission needs radius_m_for (or a scenario) for threats")
        radius_m_for = detection_radius_for(scenario, p_d=p_d)
    if cruise_speed_m_s is None:
        cruise_speed_m_s = scenario.limits.speed_m_s if scenario is not None else 15.0

    items = waypoints_to_items(waypoints_km, origin, frame=frame,
                               acceptance_radius_m=acceptance_radius_m, home=True,
                               home_lla=home_lla)
    fence = threat_fence_items(threats, origin, radius_m_for) if threats else ()

    written_fence = None
    if fmt == "qgc_plan":
        plan = QgcPlan.from_items(items, fence=fence, firmware_type=firmware_type,
                                  home_first=True, vehicle_type=MAV_TYPE_FIXED_WING,
                                  cruise_speed_m_s=float(cruise_speed_m_s))
        write_plan(path, plan)
    else:
        write_wpl(path, items)
        if fence_path is not None:
            written_fence = write_wpl(fence_path, fence)
        elif fence:
            log.info("%s: QGC WPL carries no fence; %d threat circle(s) not written (give "
                     "fence_path to write them)", path, len(fence))
    log.info("exported %d waypoint(s) and %d threat circle(s) to %s", len(items) - 1,
             len(fence), path)
    return ExportResult(path=path, format=fmt, mission_items=items, fence_items=fence,
                        fence_path=written_fence)
