"""The project's own MAVLink message types: frozen keyword dataclasses and IntEnums.

Everything outside :mod:`stealth_onboard.link` speaks these types; :mod:`.codec` converts them
to and from pymavlink's. Units are in the field names (``lat_deg``, ``alt_m``, ``vx_m_s``, ...);
the wire encoding (degE7, mm, cm/s, cdeg) is the codec's business.

Every message carries ``src_system`` / ``src_component``: filled in by the connection on receipt
(who sent it), ignored on send (a connection always sends with its own ids).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, ClassVar

# --------------------------------------------------------------------------------------------
# Enums (values from MAVLink common.xml / minimal.xml and our dialect)
# --------------------------------------------------------------------------------------------


class MavMissionResult(IntEnum):
    """MAV_MISSION_RESULT: the result field of MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MavMissionType(IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class MavFrame(IntEnum):
    """MAV_FRAME (subset)."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


#: Frames whose x / y are latitude / longitude.
GLOBAL_FRAMES: frozenset[int] = frozenset(
    {
        MavFrame.GLOBAL,
        MavFrame.GLOBAL_RELATIVE_ALT,
        MavFrame.GLOBAL_INT,
        MavFrame.GLOBAL_RELATIVE_ALT_INT,
        MavFrame.GLOBAL_TERRAIN_ALT,
        MavFrame.GLOBAL_TERRAIN_ALT_INT,
    }
)


class MavCmd(IntEnum):
    """MAV_CMD (subset used by this project)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_JUMP = 177
    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_MISSION_CURRENT = 224
    COMPONENT_ARM_DISARM = 400
    MISSION_START = 300
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MavResult(IntEnum):
    """MAV_RESULT: the result field of COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class MavType(IntEnum):
    """MAV_TYPE (subset)."""

    GENERIC = 0
    FIXED_WING = 1
    QUADROTOR = 2
    GCS = 6
    ONBOARD_CONTROLLER = 18


class MavAutopilot(IntEnum):
    """MAV_AUTOPILOT (subset)."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    INVALID = 8
    PX4 = 12


class MavState(IntEnum):
    """MAV_STATE."""

    UNINIT = 0
    BOOT = 1
    CALIBRATING = 2
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6
    POWEROFF = 7
    FLIGHT_TERMINATION = 8


class MavModeFlag(IntEnum):
    """MAV_MODE_FLAG bits of HEARTBEAT.base_mode."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class MavComponent(IntEnum):
    """MAV_COMPONENT ids (subset)."""

    ALL = 0
    AUTOPILOT1 = 1
    MISSIONPLANNER = 190
    ONBOARD_COMPUTER = 191
    PATHPLANNER = 195


class MavSeverity(IntEnum):
    """MAV_SEVERITY of STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class MavParamType(IntEnum):
    """MAV_PARAM_TYPE."""

    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    UINT64 = 7
    INT64 = 8
    REAL32 = 9
    REAL64 = 10


class ThreatKind(IntEnum):
    """THREAT_KIND of our private dialect (see docs/protocol.md)."""

    KNOWN = 0
    POPUP = 1
    WITHDRAWN = 2


#: Message id of THREAT_REPORT in our private dialect.
THREAT_REPORT_ID = 62000


# --------------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Message:
    """Base of all our messages. ``src_*`` are set on receipt and ignored on send."""

    MAVLINK_TYPE: ClassVar[str] = ""

    src_system: int = 0
    src_component: int = 0


@dataclass(frozen=True, kw_only=True)
class RawMessage(Message):
    """A message the project has no dataclass for (or an id unknown to our dialect).

    ``type`` is pymavlink's name (``"SERVO_OUTPUT_RAW"``, ``"UNKNOWN_62001"``); ``fields`` its
    decoded fields, or ``{"data": bytes}`` (the whole raw frame) for unknown ids.
    """

    type: str
    msg_id: int = -1
    fields: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class Heartbeat(Message):
    MAVLINK_TYPE: ClassVar[str] = "HEARTBEAT"

    type: int = MavType.ONBOARD_CONTROLLER
    autopilot: int = MavAutopilot.INVALID
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = MavState.ACTIVE
    mavlink_version: int = 3


@dataclass(frozen=True, kw_only=True)
class SysStatus(Message):
    """SYS_STATUS (minimal). ``voltage_battery_v`` None when unknown."""

    MAVLINK_TYPE: ClassVar[str] = "SYS_STATUS"

    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    load_pct: float = 0.0
    voltage_battery_v: float | None = None
    battery_remaining_pct: int = -1


@dataclass(frozen=True, kw_only=True)
class GlobalPositionInt(Message):
    """GLOBAL_POSITION_INT. ``alt_m`` is AMSL; ``hdg_deg`` None when unknown."""

    MAVLINK_TYPE: ClassVar[str] = "GLOBAL_POSITION_INT"

    time_boot_ms: int = 0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    relative_alt_m: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0
    hdg_deg: float | None = None


@dataclass(frozen=True, kw_only=True)
class Attitude(Message):
    MAVLINK_TYPE: ClassVar[str] = "ATTITUDE"

    time_boot_ms: int = 0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    rollspeed_rad_s: float = 0.0
    pitchspeed_rad_s: float = 0.0
    yawspeed_rad_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class VfrHud(Message):
    """VFR_HUD. ``alt_m`` is AMSL, ``heading_deg`` 0..360, ``throttle_pct`` 0..100."""

    MAVLINK_TYPE: ClassVar[str] = "VFR_HUD"

    airspeed_m_s: float = 0.0
    groundspeed_m_s: float = 0.0
    heading_deg: int = 0
    throttle_pct: int = 0
    alt_m: float = 0.0
    climb_m_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class MissionCount(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_COUNT"

    target_system: int = 0
    target_component: int = 0
    count: int = 0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionRequest(Message):
    """MISSION_REQUEST (legacy, id 40; ArduPilot still asks with it)."""

    MAVLINK_TYPE: ClassVar[str] = "MISSION_REQUEST"

    target_system: int = 0
    target_component: int = 0
    seq: int = 0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionRequestInt(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_REQUEST_INT"

    target_system: int = 0
    target_component: int = 0
    seq: int = 0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionItemInt(Message):
    """MISSION_ITEM_INT. In global frames ``lat_deg``/``lon_deg`` are x/y (sent as degE7).

    In other frames x/y are still carried as ``x / 1e7`` so that any int32 round-trips exactly;
    ``alt_m`` is z (its meaning depends on ``frame``). Fence circles: ``param1`` is the radius (m).
    """

    MAVLINK_TYPE: ClassVar[str] = "MISSION_ITEM_INT"

    target_system: int = 0
    target_component: int = 0
    seq: int = 0
    frame: int = MavFrame.GLOBAL_RELATIVE_ALT_INT
    command: int = MavCmd.NAV_WAYPOINT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionItemLegacy(Message):
    """MISSION_ITEM, the legacy form of an item (float x/y; some peers still send it).

    Same fields as :class:`MissionItemInt`; the project's own item type is
    :class:`stealth_onboard.mission.items.MissionItem`.
    """

    MAVLINK_TYPE: ClassVar[str] = "MISSION_ITEM"

    target_system: int = 0
    target_component: int = 0
    seq: int = 0
    frame: int = MavFrame.GLOBAL_RELATIVE_ALT
    command: int = MavCmd.NAV_WAYPOINT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionAck(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_ACK"

    target_system: int = 0
    target_component: int = 0
    result: int = MavMissionResult.ACCEPTED
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionCurrent(Message):
    """MISSION_CURRENT. ``total`` is the number of items (65535 when unknown)."""

    MAVLINK_TYPE: ClassVar[str] = "MISSION_CURRENT"

    seq: int = 0
    total: int = 0xFFFF
    mission_state: int = 0
    mission_mode: int = 0


@dataclass(frozen=True, kw_only=True)
class MissionItemReached(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_ITEM_REACHED"

    seq: int = 0


@dataclass(frozen=True, kw_only=True)
class MissionClearAll(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_CLEAR_ALL"

    target_system: int = 0
    target_component: int = 0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class MissionSetCurrent(Message):
    """MISSION_SET_CURRENT (superseded by MAV_CMD_DO_SET_MISSION_CURRENT, still common)."""

    MAVLINK_TYPE: ClassVar[str] = "MISSION_SET_CURRENT"

    target_system: int = 0
    target_component: int = 0
    seq: int = 0


@dataclass(frozen=True, kw_only=True)
class MissionRequestList(Message):
    MAVLINK_TYPE: ClassVar[str] = "MISSION_REQUEST_LIST"

    target_system: int = 0
    target_component: int = 0
    mission_type: int = MavMissionType.MISSION


@dataclass(frozen=True, kw_only=True)
class CommandLong(Message):
    MAVLINK_TYPE: ClassVar[str] = "COMMAND_LONG"

    target_system: int = 0
    target_component: int = 0
    command: int = 0
    confirmation: int = 0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    param5: float = 0.0
    param6: float = 0.0
    param7: float = 0.0


@dataclass(frozen=True, kw_only=True)
class CommandAck(Message):
    MAVLINK_TYPE: ClassVar[str] = "COMMAND_ACK"

    command: int = 0
    result: int = MavResult.ACCEPTED
    progress: int = 0
    result_param2: int = 0
    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, kw_only=True)
class StatusText(Message):
    """STATUSTEXT. ``text`` up to 50 ASCII characters (longer text is cut by the adapter)."""

    MAVLINK_TYPE: ClassVar[str] = "STATUSTEXT"

    severity: int = MavSeverity.INFO
    text: str = ""
    id: int = 0
    chunk_seq: int = 0


@dataclass(frozen=True, kw_only=True)
class ParamRequestList(Message):
    MAVLINK_TYPE: ClassVar[str] = "PARAM_REQUEST_LIST"

    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, kw_only=True)
class ParamRequestRead(Message):
    """PARAM_REQUEST_READ by name (``param_index`` -1) or by index."""

    MAVLINK_TYPE: ClassVar[str] = "PARAM_REQUEST_READ"

    target_system: int = 0
    target_component: int = 0
    param_id: str = ""
    param_index: int = -1


@dataclass(frozen=True, kw_only=True)
class ParamSet(Message):
    MAVLINK_TYPE: ClassVar[str] = "PARAM_SET"

    target_system: int = 0
    target_component: int = 0
    param_id: str = ""
    param_value: float = 0.0
    param_type: int = MavParamType.REAL32


@dataclass(frozen=True, kw_only=True)
class ParamValue(Message):
    MAVLINK_TYPE: ClassVar[str] = "PARAM_VALUE"

    param_id: str = ""
    param_value: float = 0.0
    param_type: int = MavParamType.REAL32
    param_count: int = 0
    param_index: int = 0


@dataclass(frozen=True, kw_only=True)
class HomePosition(Message):
    """HOME_POSITION. ``alt_m`` AMSL; ``x_m``/``y_m``/``z_m`` local NED of home."""

    MAVLINK_TYPE: ClassVar[str] = "HOME_POSITION"

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    approach_x_m: float = 0.0
    approach_y_m: float = 0.0
    approach_z_m: float = 0.0
    time_usec: int = 0


@dataclass(frozen=True, kw_only=True)
class ThreatReport(Message):
    """THREAT_REPORT (private dialect, id 62000): one radar threat observation.

    Detection model: P_t = 1 / (1 + (c2 * R^4 / sigma)^c1), R slant range (m), sigma RCS (m^2).
    ``seq`` increases per sender; a receiver keeps, per (sender, threat_id), the highest seq.
    ``name`` up to 16 ASCII characters.
    """

    MAVLINK_TYPE: ClassVar[str] = "THREAT_REPORT"

    threat_id: int
    seq: int
    time_observed_usec: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    c1: float
    c2_per_m2: float
    kind: ThreatKind = ThreatKind.KNOWN
    radius_m: float = 0.0
    name: str = ""


@dataclass(frozen=True, kw_only=True)
class LockstepStep(Message):
    """LOCKSTEP_STEP (private dialect, id 62010): the lock-step clock's owner is at
    ``time_usec`` (simulation µs, negative before t = 0) and waits for LOCKSTEP_DONE."""

    MAVLINK_TYPE: ClassVar[str] = "LOCKSTEP_STEP"

    time_usec: int
    step: int
    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, kw_only=True)
class LockstepDone(Message):
    """LOCKSTEP_DONE (private dialect, id 62011): a participant finished ``step``."""

    MAVLINK_TYPE: ClassVar[str] = "LOCKSTEP_DONE"

    step: int
    target_system: int = 0
    target_component: int = 0


# --------------------------------------------------------------------------------------------
# Command helpers
# --------------------------------------------------------------------------------------------


def set_message_interval(
    *, target_system: int, target_component: int, message_id: int, interval_s: float | None
) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL asking for ``message_id`` every ``interval_s`` seconds.

    ``interval_s`` None stops the stream (-1 on the wire); 0 restores the default rate.
    """
    interval_us = -1.0 if interval_s is None else float(round(interval_s * 1e6))
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=MavCmd.SET_MESSAGE_INTERVAL,
        param1=float(message_id),
        param2=interval_us,
    )


def request_message(
    *, target_system: int, target_component: int, message_id: int
) -> CommandLong:
    """MAV_CMD_REQUEST_MESSAGE: ask for one instance of ``message_id`` now."""
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=MavCmd.REQUEST_MESSAGE,
        param1=float(message_id),
    )


#: All concrete message classes the adapter converts, by MAVLink type name.
MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.MAVLINK_TYPE: cls
    for cls in (
        Heartbeat,
        SysStatus,
        GlobalPositionInt,
        Attitude,
        VfrHud,
        MissionCount,
        MissionRequest,
        MissionRequestInt,
        MissionItemInt,
        MissionItemLegacy,
        MissionAck,
        MissionCurrent,
        MissionItemReached,
        MissionClearAll,
        MissionSetCurrent,
        MissionRequestList,
        CommandLong,
        CommandAck,
        StatusText,
        ParamRequestList,
        ParamRequestRead,
        ParamSet,
        ParamValue,
        HomePosition,
        ThreatReport,
        LockstepStep,
        LockstepDone,
    )
}
