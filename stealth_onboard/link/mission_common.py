"""What both ends of the mission protocol share: the two wire forms of an item.

An item travels as MISSION_ITEM_INT (lat/lon in degE7) or as the legacy MISSION_ITEM (float x/y,
non-INT frames); :func:`to_item_int` and :func:`to_item_legacy` convert between them, and
:func:`normalized` strips the addressing so that two missions compare equal when their items do.
"""

from __future__ import annotations

from dataclasses import replace

from stealth_onboard.link.messages import MavFrame, MissionItemInt, MissionItemLegacy

__all__ = ["INT_FRAME", "normalized", "to_item_int", "to_item_legacy"]

#: The global frames of MISSION_ITEM and their MISSION_ITEM_INT counterparts.
INT_FRAME: dict[MavFrame, MavFrame] = {
    MavFrame.GLOBAL: MavFrame.GLOBAL_INT,
    MavFrame.GLOBAL_RELATIVE_ALT: MavFrame.GLOBAL_RELATIVE_ALT_INT,
    MavFrame.GLOBAL_TERRAIN_ALT: MavFrame.GLOBAL_TERRAIN_ALT_INT,
}
_TO_LEGACY_FRAME = {v: k for k, v in INT_FRAME.items()}
_ITEM_FIELDS = ("target_system", "target_component", "seq", "command", "current",
                "autocontinue", "param1", "param2", "param3", "param4", "alt_m",
                "mission_type")


def to_item_int(item: MissionItemLegacy | MissionItemInt) -> MissionItemInt:
    """Legacy MISSION_ITEM -> MISSION_ITEM_INT (x/y rounded to degE7 as on the wire)."""
    if isinstance(item, MissionItemInt):
        return item
    return MissionItemInt(
        src_system=item.src_system, src_component=item.src_component,
        frame=INT_FRAME.get(item.frame, item.frame),
        lat_deg=round(item.lat_deg * 1e7) / 1e7, lon_deg=round(item.lon_deg * 1e7) / 1e7,
        **{f: getattr(item, f) for f in _ITEM_FIELDS})


def to_item_legacy(item: MissionItemInt) -> MissionItemLegacy:
    """MISSION_ITEM_INT -> legacy MISSION_ITEM (float x/y, non-INT frames)."""
    return MissionItemLegacy(frame=_TO_LEGACY_FRAME.get(item.frame, item.frame),
                             lat_deg=item.lat_deg, lon_deg=item.lon_deg,
                             **{f: getattr(item, f) for f in _ITEM_FIELDS})


def normalized(item: MissionItemInt) -> MissionItemInt:
    """The item without addressing (src/target ids): what a mission *is*, for comparisons."""
    return replace(item, src_system=0, src_component=0, target_system=0, target_component=0)

