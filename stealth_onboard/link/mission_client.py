"""The daemon's side of the MAVLink mission protocol: :class:`MissionClient` uploads, downloads,
clears and sets the current item on one vehicle component (pure logic, no pymavlink).

It talks through any object with ``send(msg)`` and ``recv_match(types, timeout_s, predicate)``
(raising :class:`~stealth_onboard.link.errors.LinkTimeout`), i.e. a
:class:`~stealth_onboard.link.connection.Connection` or a test fake (:class:`MissionLink`).
Failures raise :class:`MissionError` / :class:`MissionTimeout`; time limits are
:class:`MissionTimeouts`. The vehicle's side is :mod:`stealth_onboard.link.mission_server`.

Reference: MAVLink devguide, services/mission.md, and /work/shared/design/MAVLINK-NOTES.md.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import (
    CommandAck,
    CommandLong,
    MavCmd,
    MavComponent,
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
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionSetCurrent,
)
from stealth_onboard.link.mission_common import normalized, to_item_int

from ..clock import MONOTONIC, Clock

__all__ = [
    "MissionClient",
    "MissionError",
    "MissionLink",
    "MissionTimeout",
    "MissionTimeouts",
]

log = logging.getLogger(__name__)


class MissionLink(Protocol):
    """What the client needs from a connection."""

    @property
    def source_system(self) -> int: ...

    @property
    def source_component(self) -> int: ...

    def send(self, msg: Message) -> None: ...

    def recv_match(
        self,
        types: type[Message] | tuple[type[Message], ...],
        timeout_s: float,
        predicate: Callable[[Message], bool] | None = None,
    ) -> Message: ...


class MissionError(Exception):
    """A mission operation failed: ``result`` is the vehicle's MISSION_ACK result (or None)."""

    def __init__(self, result: MavMissionResult | int | None, operation: str, detail: str = ""):
        self.result = _as_result(result) if result is not None else None
        self.operation = operation
        self.detail = detail
        name = self.result.name if isinstance(self.result, MavMissionResult) else self.result
        text = f"mission {operation} failed: {name}"
        super().__init__(f"{text} ({detail})" if detail else text)


class MissionTimeout(MissionError):
    """The vehicle stopped answering (retries exhausted or operation deadline passed)."""

    def __init__(self, operation: str, detail: str = ""):
        super().__init__(None, operation, detail or "no answer")


@dataclass(frozen=True, kw_only=True)
class MissionTimeouts:
    """Time limits of one client operation (seconds).

    The devguide uses 1.5 s for replies and 250 ms per item with up to 5 retries; the item
    default here is generous (links with loss, SITL under load).
    """

    response_s: float = 1.5  #: wait for the reply to COUNT / REQUEST_LIST / CLEAR / SET_CURRENT
    item_s: float = 1.5  #: wait for the next request / item within a transfer
    max_retries: int = 5  #: resends of the same message before giving up
    operation_s: float = 120.0  #: overall deadline of one operation
    command_attempts: int = 2  #: DO_SET_MISSION_CURRENT sends before the legacy fallback

    def __post_init__(self) -> None:
        if min(self.response_s, self.item_s, self.operation_s) <= 0 or self.max_retries < 0:
            raise ValueError(f"invalid timeouts {self}")


def _as_result(value: int) -> MavMissionResult | int:
    try:
        return MavMissionResult(value)
    except ValueError:
        return value


class _Deadline:
    """``seconds`` from now on ``clock`` (the link's: the monotonic clock by default)."""

    def __init__(self, seconds: float, clock: Clock = MONOTONIC) -> None:
        self._clock = clock
        self._end = clock.now() + seconds

    def remaining(self) -> float:
        return max(0.0, self._end - self._clock.now())


class MissionClient:
    """Mission transfers with one vehicle component (``target_system``/``target_component``).

    For ArduPilot, put the home item at seq 0 yourself (a 3-waypoint mission is 4 items).
    Methods raise :class:`MissionError` (result and operation named) or :class:`MissionTimeout`.
    """

    def __init__(
        self,
        link: MissionLink,
        *,
        target_system: int,
        target_component: int = MavComponent.AUTOPILOT1,
        timeouts: MissionTimeouts | None = None,
        clock: Clock = MONOTONIC,
    ) -> None:
        self._link = link
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts if timeouts is not None else MissionTimeouts()
        self.clock = clock  # the operations' time limits (the link's clock: wall time)

    # -- helpers --------------------------------------------------------------------------

    def _addressed(self, m: Message) -> bool:
        if m.src_system != self.target_system:
            return False
        if self.target_component and m.src_component != self.target_component:
            return False
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self._link.source_system) and tc in (0, self._link.source_component)

    def _wait(
        self,
        types: tuple[type[Message], ...],
        timeout_s: float,
        deadline: _Deadline,
        predicate: Callable[[Message], bool] = lambda m: True,
    ) -> Message:
        return self._link.recv_match(
            types,
            max(0.0, min(timeout_s, deadline.remaining())),
            lambda m: self._addressed(m) and predicate(m),
        )

    def _target(self) -> dict[str, int]:
        return {"target_system": self.target_system, "target_component": self.target_component}

    def _cancel(self, mission_type: int) -> None:
        self._link.send(
            MissionAck(
                **self._target(),
                result=MavMissionResult.OPERATION_CANCELLED,
                mission_type=mission_type,
            )
        )

    # -- operations -----------------------------------------------------------------------

    def upload(
        self,
        items: Sequence[MissionItemInt | MissionItemLegacy],
        mission_type: MavMissionType = MavMissionType.MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> None:
        """Upload ``items`` (seq, targets and mission_type are set here) as MISSION_ITEM_INT.

        Answers MISSION_REQUEST and MISSION_REQUEST_INT alike. A MISSION_ACK INVALID_SEQUENCE
        during the transfer is not final (ArduPilot sends it for late duplicates); the
        transfer ends with the ACK that says ACCEPTED or another error. An empty list clears.
        """
        t = timeouts or self.timeouts
        deadline = _Deadline(t.operation_s, self.clock)
        mt = MavMissionType(mission_type)
        prepared = [
            replace(to_item_int(it), seq=i, mission_type=mt, **self._target())
            for i, it in enumerate(items)
        ]
        n = len(prepared)
        last: Message = MissionCount(**self._target(), count=n, mission_type=mt)
        self._link.send(last)
        requested: set[int] = set()
        retries = 0
        types = (MissionRequest, MissionRequestInt, MissionAck)
        while True:
            try:
                m = self._wait(
                    types,
                    t.item_s if requested else t.response_s,
                    deadline,
                    lambda m: m.mission_type == mt,
                )
            except LinkTimeout:
                retries += 1
                if retries > t.max_retries or deadline.remaining() <= 0:
                    self._cancel(mt)
                    raise MissionTimeout(
                        "upload", f"{len(requested)}/{n} items requested, {retries - 1} retries"
                    ) from None
                log.debug("upload: no answer, resending %s", type(last).__name__)
                self._link.send(last)
                continue
            if isinstance(m, MissionAck):
                result = _as_result(m.result)
                if result == MavMissionResult.ACCEPTED:
                    if n > 0 and not requested:
                        continue  # a stale ACK from an earlier operation
                    if len(requested) < n:
                        log.warning("upload: ACCEPTED after %d/%d items", len(requested), n)
                    return
                if result == MavMissionResult.INVALID_SEQUENCE:
                    log.debug("upload: INVALID_SEQUENCE (not final)")
                    continue
                raise MissionError(result, "upload", f"after {len(requested)}/{n} items")
            if not 0 <= m.seq < n:
                log.debug("upload: request for seq %d out of range", m.seq)
                continue
            last = prepared[m.seq]
            self._link.send(last)
            requested.add(m.seq)
            retries = 0

    def download(
        self,
        mission_type: MavMissionType = MavMissionType.MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> list[MissionItemInt]:
        """Download the stored mission (items asked with MISSION_REQUEST_INT, in order)."""
        t = timeouts or self.timeouts
        deadline = _Deadline(t.operation_s, self.clock)
        mt = MavMissionType(mission_type)
        count_msg = self._exchange(
            MissionRequestList(**self._target(), mission_type=mt),
            (MissionCount, MissionAck),
            lambda m: m.mission_type == mt,
            t.response_s,
            t,
            deadline,
            "download",
        )
        assert isinstance(count_msg, MissionCount)
        items: list[MissionItemInt] = []
        for seq in range(count_msg.count):
            reply = self._exchange(
                MissionRequestInt(**self._target(), seq=seq, mission_type=mt),
                (MissionItemInt, MissionItemLegacy, MissionAck),
                lambda m, seq=seq: m.mission_type == mt
                and (isinstance(m, MissionAck) or m.seq == seq),
                t.item_s,
                t,
                deadline,
                "download",
            )
            assert isinstance(reply, MissionItemInt | MissionItemLegacy)
            items.append(normalized(to_item_int(reply)))
        self._link.send(
            MissionAck(**self._target(), result=MavMissionResult.ACCEPTED, mission_type=mt)
        )
        return items

    def clear(
        self,
        mission_type: MavMissionType = MavMissionType.MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> None:
        """MISSION_CLEAR_ALL, confirmed by MISSION_ACK ACCEPTED."""
        t = timeouts or self.timeouts
        mt = MavMissionType(mission_type)
        self._exchange(
            MissionClearAll(**self._target(), mission_type=mt),
            (MissionAck,),
            lambda m: m.mission_type == mt,
            t.response_s,
            t,
            _Deadline(t.operation_s, self.clock),
            "clear",
            final_ack=True,
        )

    def set_current(self, seq: int, timeouts: MissionTimeouts | None = None) -> None:
        """Make ``seq`` the current mission item, confirmed by MISSION_CURRENT.

        Tries MAV_CMD_DO_SET_MISSION_CURRENT first; if the vehicle refuses it or does not
        answer, falls back to the legacy MISSION_SET_CURRENT message.
        """
        t = timeouts or self.timeouts
        deadline = _Deadline(t.operation_s, self.clock)

        def confirms(m: Message) -> bool:
            return isinstance(m, MissionCurrent) and m.seq == seq

        def for_cmd(m: Message) -> bool:
            return confirms(m) or (
                isinstance(m, CommandAck) and m.command == MavCmd.DO_SET_MISSION_CURRENT
            )

        command = CommandLong(
            **self._target(), command=MavCmd.DO_SET_MISSION_CURRENT, param1=float(seq)
        )
        cmd_result: str = "no answer"
        for attempt in range(t.command_attempts):
            self._link.send(replace(command, confirmation=attempt))
            try:
                m = self._wait((MissionCurrent, CommandAck), t.response_s, deadline, for_cmd)
                while isinstance(m, CommandAck) and m.result == MavResult.IN_PROGRESS:
                    m = self._wait((MissionCurrent, CommandAck), t.response_s, deadline, for_cmd)
            except LinkTimeout:
                continue
            if confirms(m):
                return
            assert isinstance(m, CommandAck)
            cmd_result = getattr(m.result, "name", str(m.result))
            if m.result == MavResult.ACCEPTED:
                try:
                    self._wait((MissionCurrent,), t.response_s, deadline, confirms)
                    return
                except LinkTimeout:
                    cmd_result = "ACCEPTED but no MISSION_CURRENT"
            break
        log.debug("set_current: command %s, falling back to MISSION_SET_CURRENT", cmd_result)
        legacy = MissionSetCurrent(**self._target(), seq=seq)
        for _ in range(t.max_retries + 1):
            self._link.send(legacy)
            try:
                self._wait((MissionCurrent,), t.response_s, deadline, confirms)
                return
            except LinkTimeout:
                if deadline.remaining() <= 0:
                    break
        raise MissionTimeout(
            "set_current", f"no MISSION_CURRENT {seq} (DO_SET_MISSION_CURRENT: {cmd_result})"
        )

    def _exchange(
        self,
        request: Message,
        types: tuple[type[Message], ...],
        predicate: Callable[[Message], bool],
        timeout_s: float,
        t: MissionTimeouts,
        deadline: _Deadline,
        operation: str,
        *,
        final_ack: bool = False,
    ) -> Message:
        """Send ``request`` until an answer of ``types`` arrives; MISSION_ACK errors raise."""
        for _ in range(t.max_retries + 1):
            self._link.send(request)
            while True:
                try:
                    m = self._wait(types, timeout_s, deadline, predicate)
                except LinkTimeout:
                    break
                if isinstance(m, MissionAck):
                    result = _as_result(m.result)
                    if result == MavMissionResult.ACCEPTED and final_ack:
                        return m
                    if result in (MavMissionResult.ACCEPTED, MavMissionResult.INVALID_SEQUENCE):
                        continue  # stale or not final
                    raise MissionError(result, operation)
                return m
            if deadline.remaining() <= 0:
                break
        if operation == "download":
            self._cancel(getattr(request, "mission_type", MavMissionType.MISSION))
        raise MissionTimeout(operation, f"no answer to {type(request).__name__}")
