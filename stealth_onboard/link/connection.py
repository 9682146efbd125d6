"""One MAVLink 2 link in the project's own message types: :class:`Connection`, its counters
(:class:`LinkStats`) and :class:`HeartbeatSender`.

Typical use::

    with Connection("udpout:127.0.0.1:14550", source_system=1,
                    source_component=MavComponent.ONBOARD_COMPUTER) as conn:
        conn.send(Heartbeat())
        hb = conn.recv_match(Heartbeat, timeout_s=5.0)

The link runs on a pymavlink connection opened by :mod:`stealth_onboard.link.dialect` (our
dialect attached to it alone); frames become our dataclasses through
:mod:`stealth_onboard.link.codec`. Receiving never returns None: a timeout raises
:class:`LinkTimeout`. Frames with bad CRCs, bad or missing signatures (when signing is on) are
dropped and counted in ``conn.stats``. Messages without a project dataclass come back as
:class:`RawMessage`.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import struct
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import Any

from stealth_onboard.clock import MONOTONIC
from stealth_onboard.link.codec import decode, encode, frame_signed
from stealth_onboard.link.dialect import load_dialect, open_mavfile
from stealth_onboard.link.errors import LinkError, LinkTimeout
from stealth_onboard.link.messages import (
    Heartbeat,
    MavAutopilot,
    MavState,
    MavType,
    Message,
)
from stealth_onboard.link.signing import SigningConfig
from stealth_onboard.link.tlog import TlogWriter

__all__ = ["Connection", "HeartbeatSender", "LinkStats", "MessageTypes"]

log = logging.getLogger(__name__)


@dataclass
class LinkStats:
    """Counters of one connection (frames, not bytes)."""

    received: int = 0  #: messages delivered to the caller (including RawMessage)
    sent: int = 0
    bad_crc: int = 0
    bad_signature: int = 0  #: signed frames whose signature or timestamp did not check
    unsigned_rejected: int = 0  #: unsigned or MAVLink 1 frames refused because signing is on
    bad_data: int = 0  #: other framing errors (bad prefix, bad length, undecodable payload)
    unknown: int = 0  #: frames with ids unknown to our dialect (delivered as RawMessage)
    backlog_dropped: int = 0  #: messages put aside by recv_match and lost to the backlog limit


MessageTypes = type[Message] | tuple[type[Message], ...]


class Connection:
    """One MAVLink 2 link (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, serial device).

    ``source_system`` / ``source_component`` are our own ids. ``signing`` turns on MAVLink 2
    signing; ``tlog_path`` records every frame in and out as a MAVProxy-style telemetry log.

    ``send`` is thread-safe. Receiving (``recv``, ``recv_match``, ``poll``) is meant for one
    thread at a time; messages that ``recv_match`` skips are kept (up to ``backlog``) and
    returned first by the next ``recv`` / ``poll``, so a mission transfer does not swallow
    threat reports.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int,
        source_component: int,
        signing: SigningConfig | None = None,
        tlog_path: str | Path | None = None,
        baud: int = 115200,
        backlog: int = 1000,
        dialect_root: Path | None = None,
    ) -> None:
        if not (1 <= source_system <= 255 and 0 <= source_component <= 255):
            raise ValueError(f"bad own ids {source_system}/{source_component}")
        self.url = url
        self.stats = LinkStats()
        self._source_system = source_system
        self._source_component = source_component
        self._dialect = load_dialect(dialect_root)
        self._send_lock = threading.Lock()
        self._recv_lock = threading.RLock()
        self._backlog: deque[Message] = deque()
        self._backlog_max = backlog
        self._signing = signing
        self._tlog: TlogWriter | None = None
        try:
            self._mf = open_mavfile(
                url,
                self._dialect,
                baud=baud,
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
            )
        except OSError as exc:
            raise LinkError(f"cannot open {url}: {exc}") from exc
        if signing is not None:
            self._mf.setup_signing(
                bytes(signing.key),
                sign_outgoing=signing.sign_outgoing,
                allow_unsigned_callback=None,
                link_id=signing.link_id,
            )
        if tlog_path is not None:
            self._tlog = TlogWriter(tlog_path)

    # -- ids ------------------------------------------------------------------------------

    @property
    def source_system(self) -> int:
        """Our own system id."""
        return self._source_system

    @property
    def source_component(self) -> int:
        """Our own component id."""
        return self._source_component

    @property
    def dialect(self) -> ModuleType:
        """The generated pymavlink module in use (for logging / tools; prefer our types)."""
        return self._dialect

    # -- sending --------------------------------------------------------------------------

    def send(self, msg: Message) -> None:
        """Send one of our messages (thread-safe). ``msg.src_*`` are ignored."""
        pm = encode(msg, self._dialect)
        with self._send_lock:
            try:
                self._mf.mav.send(pm)
            except (struct.error, OverflowError) as exc:  # a field outside its wire type
                raise ValueError(f"cannot encode {type(msg).__name__}: {exc}") from exc
            self.stats.sent += 1
            self._log_frame(pm.get_msgbuf())

    def send_heartbeat(
        self,
        *,
        type: int = MavType.ONBOARD_CONTROLLER,
        autopilot: int = MavAutopilot.INVALID,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int = MavState.ACTIVE,
    ) -> None:
        """Send one HEARTBEAT."""
        self.send(
            Heartbeat(
                type=type,
                autopilot=autopilot,
                base_mode=base_mode,
                custom_mode=custom_mode,
                system_status=system_status,
            )
        )

    # -- receiving ------------------------------------------------------------------------

    def poll(self) -> list[Message]:
        """Every message available now (backlog first); never blocks."""
        with self._recv_lock:
            out = list(self._backlog)
            self._backlog.clear()
            while (msg := self._read_one()) is not None:
                out.append(msg)
            return out

    def recv(self, timeout_s: float) -> Message:
        """The next message; raises :class:`LinkTimeout` if none arrives within ``timeout_s``."""
        with self._recv_lock:
            if self._backlog:
                return self._backlog.popleft()
            return self._wait(None, timeout_s, None)

    def recv_all(self, timeout_s: float) -> list[Message]:
        """What arrives within ``timeout_s``, then everything queued behind it; empty if
        nothing came (a loop's pump: wait a little, then take the whole batch)."""
        try:
            first = self.recv(timeout_s)
        except LinkTimeout:
            return []
        return [first, *self.poll()]

    def recv_match(
        self,
        types: MessageTypes,
        timeout_s: float,
        predicate: Callable[[Message], bool] | None = None,
    ) -> Message:
        """The next new message of one of ``types`` satisfying ``predicate``.

        Other messages received meanwhile go to the backlog (see the class docstring).
        Raises :class:`LinkTimeout` after ``timeout_s``.
        """
        if isinstance(types, type):
            types = (types,)
        with self._recv_lock:
            return self._wait(types, timeout_s, predicate)

    def _wait(
        self,
        types: tuple[type[Message], ...] | None,
        timeout_s: float,
        predicate: Callable[[Message], bool] | None,
    ) -> Message:
        deadline = MONOTONIC.now() + max(0.0, timeout_s)  # a wait on the socket
        while True:
            msg = self._read_one()
            if msg is not None:
                if types is None or (
                    isinstance(msg, types) and (predicate is None or predicate(msg))
                ):
                    return msg
                self._stash(msg)
                continue
            remaining = deadline - MONOTONIC.now()
            if remaining <= 0:
                what = "a message" if types is None else "/".join(t.__name__ for t in types)
                raise LinkTimeout(f"no {what} on {self.url} within {timeout_s:.3g} s")
            self._mf.select(min(remaining, 0.1))

    def _stash(self, msg: Message) -> None:
        self._backlog.append(msg)
        while len(self._backlog) > self._backlog_max:
            self._backlog.popleft()
            self.stats.backlog_dropped += 1

    def _read_one(self) -> Message | None:
        """Parse one frame if one is available; bad frames are counted and skipped."""
        while True:
            try:
                m = self._mf.recv_msg()
            except (OSError, struct.error) as exc:
                # A reset peer or a malformed frame must not crash the caller.
                log.debug("receive error on %s: %s", self.url, exc)
                self.stats.bad_data += 1
                return None
            if m is None:
                return None
            mtype = m.get_type()
            if mtype == "BAD_DATA":
                self._count_bad(str(getattr(m, "reason", "")), bytes(m.data))
                continue
            frame = bytes(m.get_msgbuf())
            if mtype.startswith("UNKNOWN_"):
                if self._signing is not None and not self._check_unknown_signature(frame):
                    continue
                self.stats.unknown += 1
            self._log_frame(frame)
            try:
                msg = decode(m)
            except (TypeError, ValueError) as exc:
                log.debug("cannot decode %s: %s", mtype, exc)
                self.stats.bad_data += 1
                continue
            self.stats.received += 1
            return msg

    def _count_bad(self, reason: str, data: bytes) -> None:
        if reason.startswith("invalid MAVLink CRC"):
            self.stats.bad_crc += 1
        elif reason == "Invalid signature":
            if frame_signed(data):
                self.stats.bad_signature += 1
            else:
                self.stats.unsigned_rejected += 1
        else:
            self.stats.bad_data += 1
        log.debug("dropped bad frame on %s: %s", self.url, reason)

    def _check_unknown_signature(self, frame: bytes) -> bool:
        """pymavlink passes ids it does not know before checking signatures: check here.

        Only the signature itself is checked (no replay/timestamp check) for such frames.
        """
        assert self._signing is not None
        if not frame_signed(frame):
            self.stats.unsigned_rejected += 1
            return False
        digest = hashlib.sha256(bytes(self._signing.key) + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            self.stats.bad_signature += 1
            return False
        return True

    # -- telemetry log --------------------------------------------------------------------

    def _log_frame(self, frame: bytes | bytearray) -> None:
        if self._tlog is not None:
            self._tlog.write(frame)

    # -- lifetime -------------------------------------------------------------------------

    def close(self) -> None:
        """Close the link and the telemetry log. Idempotent."""
        with self._send_lock:
            if self._tlog is not None:
                self._tlog.close()
            mf, self._mf = self._mf, None
        if mf is not None:
            with contextlib.suppress(OSError):
                mf.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()



class HeartbeatSender:
    """Sends a HEARTBEAT every ``period_s`` when ticked from a loop (no thread of its own).

    ``tick()`` is cheap: call it every loop iteration. ``heartbeat`` can be replaced at any
    time (mode or state changes) with :meth:`update`.
    """

    def __init__(
        self,
        conn: Connection,
        heartbeat: Heartbeat | None = None,
        *,
        period_s: float = 1.0,
        clock: Callable[[], float] = MONOTONIC.now,
    ) -> None:
        if period_s <= 0:
            raise ValueError("period_s must be > 0")
        self._conn = conn
        self._heartbeat = heartbeat if heartbeat is not None else Heartbeat()
        self._period_s = period_s
        self._clock = clock
        self._next_s: float | None = None

    @property
    def heartbeat(self) -> Heartbeat:
        return self._heartbeat

    def update(self, **changes: Any) -> None:
        """Change fields of the heartbeat sent from now on (e.g. ``system_status=...``)."""
        self._heartbeat = replace(self._heartbeat, **changes)

    def tick(self, now_s: float | None = None) -> bool:
        """Send if a heartbeat is due; returns True when one was sent."""
        now = self._clock() if now_s is None else now_s
        if self._next_s is not None and now < self._next_s:
            return False
        self._conn.send(self._heartbeat)
        # Catch up without bursts after a long stall.
        self._next_s = now + self._period_s
        return True

