"""The vehicle's side of the MAVLink mission protocol (pure logic, no pymavlink, no sleeping).

:class:`MissionServer` is a state machine fed with ``handle(msg, now_s)`` and ``tick(now_s)``;
both return the messages to send. It imitates ArduPilot or PX4 (:class:`ServerFlavour`), except
that uploads are staged and replace the stored mission only once complete (ArduPilot writes in
place; see docs/protocol.md). The simulated vehicle (sim/autopilot.py) and the link tests serve
missions with it; the daemon's side is :mod:`stealth_onboard.link.mission_client`.

Reference: MAVLink devguide, services/mission.md, and /work/shared/design/MAVLINK-NOTES.md.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum

from stealth_onboard.link.messages import (
    GLOBAL_FRAMES,
    CommandAck,
    CommandLong,
    MavCmd,
    MavComponent,
    MavFrame,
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
)
from stealth_onboard.link.mission_common import normalized, to_item_int, to_item_legacy

__all__ = ["DEFAULT_TIMINGS", "MissionServer", "ServerFlavour", "ServerTimings"]

log = logging.getLogger(__name__)


class ServerFlavour(StrEnum):
    """Which autopilot's mission behaviour :class:`MissionServer` imitates."""

    ARDUPILOT = "ardupilot"  #: seq 0 is home; asks with MISSION_REQUEST; 1 s / 8 s timers
    PX4 = "px4"  #: asks with MISSION_REQUEST_INT; no home item; 0.25 s / 5 s timers


@dataclass(frozen=True, kw_only=True)
class ServerTimings:
    """Vehicle-side upload timers (seconds of the clock given to handle/tick)."""

    rerequest_s: float  #: ask again for the expected item after this long without it
    give_up_s: float  #: cancel (OPERATION_CANCELLED) after this long without progress


DEFAULT_TIMINGS = {
    ServerFlavour.ARDUPILOT: ServerTimings(rerequest_s=1.0, give_up_s=8.0),
    ServerFlavour.PX4: ServerTimings(rerequest_s=0.25, give_up_s=5.0),
}

_UPLOADABLE = (MavMissionType.MISSION, MavMissionType.FENCE, MavMissionType.RALLY)
_SUPPORTED_FRAMES = frozenset(GLOBAL_FRAMES | {MavFrame.MISSION})
_FENCE_CMDS = frozenset(range(MavCmd.NAV_FENCE_RETURN_POINT, MavCmd.NAV_FENCE_CIRCLE_EXCLUSION + 1))
_RALLY_CMDS = frozenset({MavCmd.NAV_RALLY_POINT})


@dataclass
class _Upload:
    peer: tuple[int, int]
    mission_type: MavMissionType
    count: int
    started_s: float
    items: list[MissionItemInt] = field(default_factory=list)
    last_progress_s: float = 0.0
    last_request_s: float = 0.0

    @property
    def expected(self) -> int:
        return len(self.items)


MissionCallback = Callable[[MavMissionType, tuple[MissionItemInt, ...]], None]
CurrentCallback = Callable[[int], None]


class MissionServer:
    """Vehicle side of the mission protocol, as a clocked state machine.

    Feed every received message to :meth:`handle` and call :meth:`tick` regularly, both with
    the current time in seconds (any monotonic clock, e.g. simulated time); send what they
    return. Messages the server does not own (other commands, telemetry) return ``[]``; of
    COMMAND_LONG it only answers DO_SET_MISSION_CURRENT.

    Uploads are atomic here: items are staged and replace the stored mission only when the
    last one arrives (then MISSION_ACK ACCEPTED). Any failure leaves the previous mission.
    One upload at a time: a MISSION_COUNT from another sysid/compid meanwhile gets DENIED.

    ``on_mission(mission_type, items)`` is called when a new mission (or a clear) is accepted,
    ``on_current(seq)`` when the current item changes. Items are stored as received (for the
    ArduPilot flavour seq 0 is the home item; a real ArduPilot overwrites it with home).
    On a new MISSION the current item is kept if still in range, else reset to 0.
    """

    def __init__(
        self,
        *,
        system_id: int,
        component_id: int = MavComponent.AUTOPILOT1,
        flavour: ServerFlavour | str = ServerFlavour.ARDUPILOT,
        capacity: int = 500,
        home: MissionItemInt | None = None,
        timings: ServerTimings | None = None,
        on_mission: MissionCallback | None = None,
        on_current: CurrentCallback | None = None,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.flavour = ServerFlavour(flavour)
        self.capacity = capacity
        self.timings = timings if timings is not None else DEFAULT_TIMINGS[self.flavour]
        self._on_mission = on_mission
        self._on_current = on_current
        self._home = normalized(
            replace(home if home is not None else MissionItemInt(frame=MavFrame.GLOBAL_INT),
                    seq=0, mission_type=MavMissionType.MISSION)
        )
        self._stored: dict[MavMissionType, tuple[MissionItemInt, ...]] = {
            mt: self._empty(mt) for mt in _UPLOADABLE
        }
        self._current = 0
        self._upload: _Upload | None = None

    # -- vehicle-facing API ---------------------------------------------------------------

    def mission(
        self, mission_type: MavMissionType = MavMissionType.MISSION
    ) -> tuple[MissionItemInt, ...]:
        """The stored (accepted) items of ``mission_type``."""
        return self._stored[MavMissionType(mission_type)]

    @property
    def current_seq(self) -> int:
        """The current MISSION item."""
        return self._current

    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    def set_current(self, seq: int) -> list[Message]:
        """The vehicle moved on to ``seq`` (e.g. a waypoint was reached): MISSION_CURRENT."""
        if not 0 <= seq < max(1, len(self._stored[MavMissionType.MISSION])):
            raise ValueError(f"seq {seq} out of range")
        self._set_current(seq)
        return [self.mission_current()]

    def item_reached(self, seq: int) -> list[Message]:
        """MISSION_ITEM_REACHED for ``seq`` (call set_current for the next one yourself)."""
        return [MissionItemReached(seq=seq)]

    def mission_current(self) -> MissionCurrent:
        """A MISSION_CURRENT describing the present state (also for periodic streaming)."""
        return MissionCurrent(seq=self._current, total=len(self._stored[MavMissionType.MISSION]))

    # -- protocol -------------------------------------------------------------------------

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        """Process one received message; returns the messages to send in reply."""
        if not self._for_me(msg):
            return []
        peer = (msg.src_system, msg.src_component)
        if isinstance(msg, MissionCount):
            return self._on_count(msg, peer, now_s)
        if isinstance(msg, MissionItemInt | MissionItemLegacy):
            return self._on_item(msg, peer, now_s)
        if isinstance(msg, MissionRequestList):
            return self._on_request_list(msg, peer)
        if isinstance(msg, MissionRequestInt | MissionRequest):
            return self._on_request(msg, peer)
        if isinstance(msg, MissionClearAll):
            return self._on_clear(msg, peer)
        if isinstance(msg, MissionAck):
            return self._on_ack(msg, peer)
        if isinstance(msg, MissionSetCurrent):
            return self._on_set_current(msg.seq)
        if isinstance(msg, CommandLong) and msg.command == MavCmd.DO_SET_MISSION_CURRENT:
            return self._on_set_current_cmd(msg, peer)
        return []

    def tick(self, now_s: float) -> list[Message]:
        """Timers: re-request the expected item, or cancel a stalled upload."""
        up = self._upload
        if up is None:
            return []
        if now_s - up.last_progress_s >= self.timings.give_up_s:
            log.info("upload from %s timed out at %d/%d", up.peer, up.expected, up.count)
            self._upload = None
            return [self._ack(up.peer, MavMissionResult.OPERATION_CANCELLED, up.mission_type)]
        if now_s - up.last_request_s >= self.timings.rerequest_s:
            up.last_request_s = now_s
            return [self._request(up)]
        return []

    # -- handlers -------------------------------------------------------------------------

    def _for_me(self, msg: Message) -> bool:
        ts = getattr(msg, "target_system", None)
        if ts is None:
            return True
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def _on_count(self, msg: MissionCount, peer: tuple[int, int], now_s: float) -> list[Message]:
        mt = _mission_type(msg.mission_type)
        if mt not in _UPLOADABLE:
            return [self._ack(peer, MavMissionResult.UNSUPPORTED, msg.mission_type)]
        up = self._upload
        if up is not None and up.peer != peer:
            log.info("upload from %s refused: %s is uploading", peer, up.peer)
            return [self._ack(peer, MavMissionResult.DENIED, mt)]
        self._upload = None  # a new COUNT from the same peer restarts its transfer
        if msg.count > self.capacity:
            return [self._ack(peer, MavMissionResult.NO_SPACE, mt)]
        if msg.count == 0:
            self._commit(mt, ())
            return [self._ack(peer, MavMissionResult.ACCEPTED, mt), *self._clamp_current()]
        up = _Upload(peer=peer, mission_type=mt, count=msg.count, started_s=now_s,
                     last_progress_s=now_s, last_request_s=now_s)
        self._upload = up
        return [self._request(up)]

    def _on_item(
        self, msg: MissionItemInt | MissionItemLegacy, peer: tuple[int, int], now_s: float
    ) -> list[Message]:
        up = self._upload
        mt = _mission_type(msg.mission_type)
        if up is None:
            return []  # nothing asked for: a late duplicate
        if up.peer != peer:
            return [self._ack(peer, MavMissionResult.DENIED, mt)]
        if mt != up.mission_type:
            return self._fail(MavMissionResult.INVALID, "mission_type changed")
        if not 0 <= msg.seq < up.count:
            return self._fail(MavMissionResult.INVALID_SEQUENCE, f"seq {msg.seq} out of range")
        if msg.seq != up.expected:
            # Out of order: dropped, the expected one asked again. ArduPilot also NAKs it.
            out: list[Message] = []
            if self.flavour == ServerFlavour.ARDUPILOT:
                out.append(self._ack(peer, MavMissionResult.INVALID_SEQUENCE, mt))
            up.last_request_s = now_s
            out.append(self._request(up))
            return out
        item = normalized(to_item_int(msg))
        problem = self._check_item(item, mt)
        if problem is not None:
            return self._fail(problem, f"item {msg.seq}")
        up.items.append(item)
        up.last_progress_s = up.last_request_s = now_s
        if up.expected < up.count:
            return [self._request(up)]
        self._upload = None
        self._commit(mt, tuple(up.items))
        out = [self._ack(peer, MavMissionResult.ACCEPTED, mt)]
        if mt == MavMissionType.MISSION:
            out.extend(self._clamp_current())
        return out

    def _check_item(self, item: MissionItemInt, mt: MavMissionType) -> MavMissionResult | None:
        if item.frame not in _SUPPORTED_FRAMES:
            return MavMissionResult.UNSUPPORTED_FRAME
        if item.frame in GLOBAL_FRAMES:
            if not -90.0 <= item.lat_deg <= 90.0:
                return MavMissionResult.INVALID_PARAM5_X
            if not -180.0 <= item.lon_deg <= 180.0:
                return MavMissionResult.INVALID_PARAM6_Y
        is_fence, is_rally = item.command in _FENCE_CMDS, item.command in _RALLY_CMDS
        if mt == MavMissionType.FENCE and not is_fence:
            return MavMissionResult.UNSUPPORTED
        if mt == MavMissionType.RALLY and not is_rally:
            return MavMissionResult.UNSUPPORTED
        if mt == MavMissionType.MISSION and (is_fence or is_rally):
            return MavMissionResult.UNSUPPORTED
        if item.command == MavCmd.NAV_FENCE_CIRCLE_EXCLUSION and item.param1 <= 0:
            return MavMissionResult.INVALID_PARAM1
        return None

    def _fail(self, result: MavMissionResult, why: str) -> list[Message]:
        up = self._upload
        assert up is not None
        log.info("upload from %s failed (%s): %s", up.peer, result.name, why)
        self._upload = None
        return [self._ack(up.peer, result, up.mission_type)]

    def _on_request_list(self, msg: MissionRequestList, peer: tuple[int, int]) -> list[Message]:
        mt = _mission_type(msg.mission_type)
        if mt not in _UPLOADABLE:
            return [self._ack(peer, MavMissionResult.UNSUPPORTED, msg.mission_type)]
        return [
            MissionCount(
                target_system=peer[0],
                target_component=peer[1],
                count=len(self._stored[mt]),
                mission_type=mt,
            )
        ]

    def _on_request(
        self, msg: MissionRequestInt | MissionRequest, peer: tuple[int, int]
    ) -> list[Message]:
        mt = _mission_type(msg.mission_type)
        if mt not in _UPLOADABLE:
            return [self._ack(peer, MavMissionResult.UNSUPPORTED, msg.mission_type)]
        stored = self._stored[mt]
        if not 0 <= msg.seq < len(stored):
            return [self._ack(peer, MavMissionResult.INVALID_SEQUENCE, mt)]
        item = replace(stored[msg.seq], target_system=peer[0], target_component=peer[1])
        if isinstance(msg, MissionRequest):
            return [to_item_legacy(item)]
        return [item]

    def _on_clear(self, msg: MissionClearAll, peer: tuple[int, int]) -> list[Message]:
        mt = _mission_type(msg.mission_type)
        types = _UPLOADABLE if mt == MavMissionType.ALL else (mt,)
        if mt != MavMissionType.ALL and mt not in _UPLOADABLE:
            return [self._ack(peer, MavMissionResult.UNSUPPORTED, msg.mission_type)]
        up = self._upload
        if up is not None and up.mission_type in types:
            if up.peer != peer:
                return [self._ack(peer, MavMissionResult.DENIED, mt)]
            self._upload = None
        out: list[Message] = [self._ack(peer, MavMissionResult.ACCEPTED, mt)]
        for t in types:
            self._commit(t, ())
        if MavMissionType.MISSION in types:
            out.extend(self._clamp_current())
        return out

    def _on_ack(self, msg: MissionAck, peer: tuple[int, int]) -> list[Message]:
        up = self._upload
        if up is not None and up.peer == peer and msg.result != MavMissionResult.ACCEPTED:
            log.info("upload cancelled by %s (%s)", peer, msg.result)
            self._upload = None
        return []  # an ACK ending a download needs no answer

    def _on_set_current(self, seq: int) -> list[Message]:
        if 0 <= seq < len(self._stored[MavMissionType.MISSION]):
            self._set_current(seq, requested=True)
        return [self.mission_current()]

    def _on_set_current_cmd(self, msg: CommandLong, peer: tuple[int, int]) -> list[Message]:
        seq = int(msg.param1)
        ok = 0 <= seq < len(self._stored[MavMissionType.MISSION])
        ack = CommandAck(
            command=MavCmd.DO_SET_MISSION_CURRENT,
            result=MavResult.ACCEPTED if ok else MavResult.DENIED,
            target_system=peer[0],
            target_component=peer[1],
        )
        if not ok:
            return [ack]
        self._set_current(seq, requested=True)
        return [ack, self.mission_current()]

    # -- state ----------------------------------------------------------------------------

    def _empty(self, mt: MavMissionType) -> tuple[MissionItemInt, ...]:
        if mt == MavMissionType.MISSION and self.flavour == ServerFlavour.ARDUPILOT:
            return (self._home,)
        return ()

    def _commit(self, mt: MavMissionType, items: tuple[MissionItemInt, ...]) -> None:
        self._stored[mt] = items if items else self._empty(mt)
        log.info("stored %d %s items", len(self._stored[mt]), mt.name)
        if self._on_mission is not None:
            self._on_mission(mt, self._stored[mt])

    def _clamp_current(self) -> list[Message]:
        n = len(self._stored[MavMissionType.MISSION])
        if self._current < n:
            return [self.mission_current()]
        self._set_current(0)
        return [self.mission_current()]

    def _set_current(self, seq: int, requested: bool = False) -> None:
        """``requested``: a peer asked for it (set-current restarts the item even when it is
        the current one, as ArduPilot does: after a mission swap in flight the vehicle must
        fly to the *new* item with that seq)."""
        changed = seq != self._current
        self._current = seq
        if (changed or requested) and self._on_current is not None:
            self._on_current(seq)

    def _request(self, up: _Upload) -> Message:
        cls = MissionRequest if self.flavour == ServerFlavour.ARDUPILOT else MissionRequestInt
        return cls(
            target_system=up.peer[0],
            target_component=up.peer[1],
            seq=up.expected,
            mission_type=up.mission_type,
        )

    @staticmethod
    def _ack(peer: tuple[int, int], result: MavMissionResult, mission_type: int) -> MissionAck:
        return MissionAck(
            target_system=peer[0],
            target_component=peer[1],
            result=result,
            mission_type=mission_type,
        )


def _mission_type(value: int) -> MavMissionType | int:
    try:
        return MavMissionType(value)
    except ValueError:
        return value
