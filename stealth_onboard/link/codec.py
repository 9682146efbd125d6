"""Conversion between the project's message dataclasses and pymavlink message objects.

:data:`_TABLE` maps each class of :mod:`stealth_onboard.link.messages` to its wire fields and
their encodings (degE7, mm, cm/s, enums, fixed-length text). :func:`encode` builds a message
object of a generated dialect module (see :mod:`stealth_onboard.link.dialect`); :func:`decode`
turns a received one back into our dataclass, or a :class:`RawMessage` for ids we do not map.
Nothing here imports pymavlink: both work on the objects it hands over.
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import Any

from stealth_onboard.link.messages import (
    MESSAGE_TYPES,
    Attitude,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    LockstepDone,
    LockstepStep,
    MavMissionResult,
    MavMissionType,
    MavResult,
    Message,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionItemLegacy,
    MissionItemReached,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RawMessage,
    StatusText,
    SysStatus,
    ThreatKind,
    ThreatReport,
    VfrHud,
)

__all__ = ["decode", "encode", "frame_signed"]

Codec = tuple[Callable[[Any], Any], Callable[[Any], Any]]  # (ours -> wire, wire -> ours)


def _same() -> Codec:
    return (lambda v: v, lambda v: v)


def _scaled(factor: float) -> Codec:
    return (lambda v: round(float(v) * factor), lambda v: v / factor)


def _float() -> Codec:
    return (float, float)


def _text(max_len: int) -> Codec:
    def enc(v: str) -> bytes:
        return str(v).encode("ascii", errors="replace")[:max_len]

    def dec(v: Any) -> str:
        if isinstance(v, bytes | bytearray):
            return bytes(v).split(b"\x00", 1)[0].decode("ascii", errors="replace")
        return str(v)

    return (enc, dec)


def _enum(cls: type) -> Codec:
    def dec(v: int) -> Any:
        try:
            return cls(v)
        except ValueError:
            return v

    return (int, dec)


def _optional(codec: Codec, sentinel: int) -> Codec:
    enc, dec = codec
    return (
        lambda v: sentinel if v is None else enc(v),
        lambda v: None if v == sentinel else dec(v),
    )


def _tuple() -> Codec:
    return (lambda v: [float(x) for x in v], lambda v: tuple(float(x) for x in v))


S, E7, MM, CM = _same(), _scaled(1e7), _scaled(1e3), _scaled(1e2)
F = _float()
MTYPE = _enum(MavMissionType)

#: our class -> (field map [(ours, wire, codec)], constant wire fields).
_TABLE: dict[type[Message], tuple[list[tuple[str, str, Codec]], dict[str, Any]]] = {
    Heartbeat: (
        [(f, f, S) for f in ("type", "autopilot", "base_mode", "custom_mode",
                            "system_status", "mavlink_version")],
        {},
    ),
    SysStatus: (
        [
            ("sensors_present", "onboard_control_sensors_present", S),
            ("sensors_enabled", "onboard_control_sensors_enabled", S),
            ("sensors_health", "onboard_control_sensors_health", S),
            ("load_pct", "load", _scaled(10.0)),
            ("voltage_battery_v", "voltage_battery", _optional(_scaled(1e3), 0xFFFF)),
            ("battery_remaining_pct", "battery_remaining", S),
        ],
        {"current_battery": -1, "drop_rate_comm": 0, "errors_comm": 0, "errors_count1": 0,
         "errors_count2": 0, "errors_count3": 0, "errors_count4": 0},
    ),
    GlobalPositionInt: (
        [
            ("time_boot_ms", "time_boot_ms", S),
            ("lat_deg", "lat", E7),
            ("lon_deg", "lon", E7),
            ("alt_m", "alt", MM),
            ("relative_alt_m", "relative_alt", MM),
            ("vx_m_s", "vx", CM),
            ("vy_m_s", "vy", CM),
            ("vz_m_s", "vz", CM),
            ("hdg_deg", "hdg", _optional(CM, 0xFFFF)),
        ],
        {},
    ),
    Attitude: (
        [("time_boot_ms", "time_boot_ms", S)]
        + [(f"{a}_rad", a, F) for a in ("roll", "pitch", "yaw")]
        + [(f"{a}_rad_s", a, F) for a in ("rollspeed", "pitchspeed", "yawspeed")],
        {},
    ),
    VfrHud: (
        [
            ("airspeed_m_s", "airspeed", F),
            ("groundspeed_m_s", "groundspeed", F),
            ("heading_deg", "heading", S),
            ("throttle_pct", "throttle", S),
            ("alt_m", "alt", F),
            ("climb_m_s", "climb", F),
        ],
        {},
    ),
    MissionCount: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("count", "count", S), ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    MissionRequest: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("seq", "seq", S), ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    MissionRequestInt: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("seq", "seq", S), ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    MissionAck: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("result", "type", _enum(MavMissionResult)), ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    MissionCurrent: (
        [(f, f, S) for f in ("seq", "total", "mission_state", "mission_mode")],
        {},
    ),
    MissionItemReached: ([("seq", "seq", S)], {}),
    MissionClearAll: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    MissionSetCurrent: (
        [(f, f, S) for f in ("target_system", "target_component", "seq")],
        {},
    ),
    MissionRequestList: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("mission_type", "mission_type", MTYPE)],
        {},
    ),
    CommandLong: (
        [(f, f, S) for f in ("target_system", "target_component", "command", "confirmation")]
        + [(f"param{i}", f"param{i}", F) for i in range(1, 8)],
        {},
    ),
    CommandAck: (
        [("command", "command", S), ("result", "result", _enum(MavResult)),
         ("progress", "progress", S), ("result_param2", "result_param2", S),
         ("target_system", "target_system", S), ("target_component", "target_component", S)],
        {},
    ),
    StatusText: (
        [("severity", "severity", S), ("text", "text", _text(50)), ("id", "id", S),
         ("chunk_seq", "chunk_seq", S)],
        {},
    ),
    ParamRequestList: (
        [(f, f, S) for f in ("target_system", "target_component")],
        {},
    ),
    ParamRequestRead: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("param_id", "param_id", _text(16)), ("param_index", "param_index", S)],
        {},
    ),
    ParamSet: (
        [("target_system", "target_system", S), ("target_component", "target_component", S),
         ("param_id", "param_id", _text(16)), ("param_value", "param_value", F),
         ("param_type", "param_type", S)],
        {},
    ),
    ParamValue: (
        [("param_id", "param_id", _text(16)), ("param_value", "param_value", F),
         ("param_type", "param_type", S), ("param_count", "param_count", S),
         ("param_index", "param_index", S)],
        {},
    ),
    HomePosition: (
        [
            ("lat_deg", "latitude", E7),
            ("lon_deg", "longitude", E7),
            ("alt_m", "altitude", MM),
            ("x_m", "x", F),
            ("y_m", "y", F),
            ("z_m", "z", F),
            ("q", "q", _tuple()),
            ("approach_x_m", "approach_x", F),
            ("approach_y_m", "approach_y", F),
            ("approach_z_m", "approach_z", F),
            ("time_usec", "time_usec", S),
        ],
        {},
    ),
    ThreatReport: (
        [
            ("time_observed_usec", "time_observed_usec", S),
            ("threat_id", "threat_id", S),
            ("seq", "seq", S),
            ("lat_deg", "lat", E7),
            ("lon_deg", "lon", E7),
            ("alt_m", "alt", F),
            ("c1", "c1", F),
            ("c2_per_m2", "c2", F),
            ("kind", "kind", _enum(ThreatKind)),
            ("radius_m", "radius_m", F),
            ("name", "name", _text(16)),
        ],
        {},
    ),
    LockstepStep: (
        [
            ("time_usec", "time_usec", S),
            ("step", "step", S),
            ("target_system", "target_system", S),
            ("target_component", "target_component", S),
        ],
        {},
    ),
    LockstepDone: (
        [
            ("step", "step", S),
            ("target_system", "target_system", S),
            ("target_component", "target_component", S),
        ],
        {},
    ),
}

_ITEM_FIELDS = [
    ("target_system", "target_system", S),
    ("target_component", "target_component", S),
    ("seq", "seq", S),
    ("frame", "frame", S),
    ("command", "command", S),
    ("current", "current", S),
    ("autocontinue", "autocontinue", S),
    ("param1", "param1", F),
    ("param2", "param2", F),
    ("param3", "param3", F),
    ("param4", "param4", F),
]
_TABLE[MissionItemInt] = (
    [*_ITEM_FIELDS, ("lat_deg", "x", E7), ("lon_deg", "y", E7), ("alt_m", "z", F),
     ("mission_type", "mission_type", MTYPE)],
    {},
)
_TABLE[MissionItemLegacy] = (
    [*_ITEM_FIELDS, ("lat_deg", "x", F), ("lon_deg", "y", F), ("alt_m", "z", F),
     ("mission_type", "mission_type", MTYPE)],
    {},
)
assert set(_TABLE) == set(MESSAGE_TYPES.values()), "conversion table out of date"


def encode(msg: Message, dialect: ModuleType) -> Any:
    """Our dataclass -> a pymavlink message object of ``dialect``."""
    try:
        fields, constants = _TABLE[type(msg)]
    except KeyError:
        raise TypeError(f"cannot send {type(msg).__name__}: no MAVLink mapping") from None
    kwargs = dict(constants)
    for ours, wire, (enc, _dec) in fields:
        kwargs[wire] = enc(getattr(msg, ours))
    cls = getattr(dialect, f"MAVLink_{msg.MAVLINK_TYPE.lower()}_message")
    return cls(**kwargs)


def decode(m: Any) -> Message:
    """A pymavlink message -> our dataclass (or :class:`RawMessage`), with the sender's ids."""
    mtype = m.get_type()
    src_system, src_component = m.get_srcSystem(), m.get_srcComponent()
    cls = MESSAGE_TYPES.get(mtype)
    if cls is None:
        if mtype.startswith("UNKNOWN_"):
            raw = bytes(m.get_msgbuf())
            src_system, src_component = _frame_source(raw)
            fields: dict[str, Any] = {"data": raw}
        else:
            fields = {k: getattr(m, k) for k in m.get_fieldnames()}
        return RawMessage(
            type=mtype,
            msg_id=_frame_msg_id(bytes(m.get_msgbuf())) if mtype.startswith("UNKNOWN_")
            else m.get_msgId(),
            fields=fields,
            src_system=src_system,
            src_component=src_component,
        )
    fields_map, _constants = _TABLE[cls]
    kwargs = {ours: dec(getattr(m, wire)) for ours, wire, (_enc, dec) in fields_map}
    return cls(src_system=src_system, src_component=src_component, **kwargs)


def _frame_source(frame: bytes) -> tuple[int, int]:
    if len(frame) >= 7 and frame[0] == 0xFD:
        return frame[5], frame[6]
    if len(frame) >= 5 and frame[0] == 0xFE:
        return frame[3], frame[4]
    return 0, 0


def _frame_msg_id(frame: bytes) -> int:
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return -1


def frame_signed(frame: bytes) -> bool:
    """True for a MAVLink 2 frame whose incompat flags say it carries a signature."""
    return len(frame) >= 3 and frame[0] == 0xFD and bool(frame[2] & 0x01)
