"""Mission items and the ground-station mission files (QGroundControl .plan, QGC WPL 110).

``export_mission`` is the one-call entry point; the modules underneath are usable on their own:
:mod:`.items` (items and builders), :mod:`.threat_zones` (fence radii), :mod:`.qgc_plan`,
:mod:`.qgc_wpl` (formats), :mod:`.files` (atomic writes, :class:`MissionFileError`).
"""

from .export import ExportResult, UnknownMissionFormat, export_mission, mission_format
from .files import MissionFileError
from .items import MissionItem, threat_fence_items, waypoints_to_items
from .qgc_plan import QgcPlan, read_plan, write_plan
from .qgc_wpl import read_wpl, write_wpl
from .threat_zones import detection_radius_for

__all__ = [
    "ExportResult",
    "MissionFileError",
    "MissionItem",
    "QgcPlan",
    "UnknownMissionFormat",
    "detection_radius_for",
    "export_mission",
    "mission_format",
    "read_plan",
    "read_wpl",
    "threat_fence_items",
    "waypoints_to_items",
    "write_plan",
    "write_wpl",
]
