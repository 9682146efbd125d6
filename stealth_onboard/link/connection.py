"""The pymavlink adapter: the ONLY module of the project that imports pymavlink.

It turns the project's message dataclasses (:mod:`stealth_onboard.link.messages`) into MAVLink 2
frames and back, using the private dialect (``dialect/stealth_onboard.xml``, generated at first
use, see :mod:`stealth_onboard.link.dialect_cache`) attached per connection, so pymavlink's
process-global dialect switch is never used.

Typical use::

    with Connection("udpout:127.0.0.1:14550", source_system=1,
                    source_component=MavComponent.ONBOARD_COMPUTER) as conn:
        conn.send(Heartbeat())
        hb = conn.recv_match(Heartbeat, timeout_s=5.0)

Receiving never returns None: a timeout raises :class:`LinkTimeout`. Frames with bad CRCs,
bad or missing signatures (when signing is on) are dropped and counted in ``conn.stats``.
Messages without a project dataclass come back as :class:`RawMessage`.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import struct
import threading
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import Any, BinaryIO

from stealth_onboard.clock import MONOTONIC, unix_s

os.environ["MAVLINK20"] = "1"  # before pymavlink picks its default dialect

import pymavlink
from pymavlink import mavutil
from pymavlink.generator import mavgen, mavparse

from stealth_onboard.link import dialect_cache
from stealth_onboard.link.errors import DialectError, LinkError, LinkTimeout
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
    MavAutopilot,
    MavMissionResult,
    MavMissionType,
    MavResult,
    MavState,
    MavType,
    Message,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItem,
    MissionItemInt,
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
from stealth_onboard.link.signing import SigningConfig, load_key_file

__all__ = [
    "Connection",
    "HeartbeatSender",
    "LinkError",
    "LinkStats",
    "LinkTimeout",
    "SigningConfig",
    "decode",
    "encode",
    "load_dialect",
    "load_key_file",
    "read_tlog",
]

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------
# The private dialect
# --------------------------------------------------------------------------------------------

_SUPPORT_XMLS = ("common.xml", "standard.xml", "minimal.xml")
_dialect_lock = threading.Lock()
_dialects: dict[Path, ModuleType] = {}


def support_xmls() -> list[Path]:
    """common.xml, standard.xml and minimal.xml as shipped in the installed pymavlink wheel."""
    base = Path(pymavlink.__file__).parent / "dialects" / "v20"
    paths = [base / name for name in _SUPPORT_XMLS]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise DialectError(f"pymavlink ships no {', '.join(missing)}")
    return paths


def _mavgen(xml: Path, out_py: Path) -> None:
    """Run pymavlink's mavgen (Python 3, MAVLink 2) on ``xml``; its chatter goes to the log."""
    opts = mavgen.Opts(
        str(out_py),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=True,
        strict_units=False,
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        ok = mavgen.mavgen(opts, [str(xml)])
    log.debug("mavgen output:\n%s", out.getvalue())
    if not ok:
        raise DialectError(f"mavgen failed on {xml}:\n{out.getvalue()[-2000:]}")


def load_dialect(root: Path | None = None) -> ModuleType:
    """The generated pymavlink module of our dialect (generated into the cache on first use).

    ``root`` overrides the cache root (default ``$STEALTH_ONBOARD_CACHE`` or
    ``~/.cache/stealth-onboard``).
    """
    with _dialect_lock:
        py = dialect_cache.ensure_generated(_mavgen, support_xmls(), root=root)
        if py not in _dialects:
            _dialects[py] = dialect_cache.load_module(py)
        return _dialects[py]


# --------------------------------------------------------------------------------------------
# Conversion between our dataclasses and pymavlink messages
# --------------------------------------------------------------------------------------------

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
_TABLE[MissionItem] = (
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


def _frame_signed(frame: bytes) -> bool:
    return len(frame) >= 3 and frame[0] == 0xFD and bool(frame[2] & 0x01)


# --------------------------------------------------------------------------------------------
# Connection
# --------------------------------------------------------------------------------------------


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
        self._tlog_lock = threading.Lock()
        self._backlog: deque[Message] = deque()
        self._backlog_max = backlog
        self._signing = signing
        self._tlog: BinaryIO | None = None
        try:
            self._mf = mavutil.mavlink_connection(
                url,
                baud=baud,
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
            )
        except OSError as exc:
            raise LinkError(f"cannot open {url}: {exc}") from exc
        # Our dialect, on this connection only.
        self._mf.mav = self._dialect.MAVLink(
            self._mf, srcSystem=source_system, srcComponent=source_component
        )
        self._mf.mav.robust_parsing = True
        self._mf.robust_parsing = True
        self._mf.first_byte = False  # no auto protocol switch (it would reset .mav)
        self._mf.WIRE_PROTOCOL_VERSION = "2.0"
        if signing is not None:
            self._mf.setup_signing(
                bytes(signing.key),
                sign_outgoing=signing.sign_outgoing,
                allow_unsigned_callback=None,
                link_id=signing.link_id,
            )
        if tlog_path is not None:
            self._tlog = open(tlog_path, "wb")  # noqa: SIM115 - closed in close()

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
            if _frame_signed(data):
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
        if not _frame_signed(frame):
            self.stats.unsigned_rejected += 1
            return False
        digest = hashlib.sha256(bytes(self._signing.key) + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            self.stats.bad_signature += 1
            return False
        return True

    # -- telemetry log --------------------------------------------------------------------

    def _log_frame(self, frame: bytes | bytearray) -> None:
        if self._tlog is None:
            return
        usec = int(unix_s() * 1e6)  # the record's stamp
        with self._tlog_lock:
            if self._tlog is not None:
                self._tlog.write(struct.pack(">Q", usec) + bytes(frame))

    # -- lifetime -------------------------------------------------------------------------

    def close(self) -> None:
        """Close the link and the telemetry log. Idempotent."""
        with self._send_lock, self._tlog_lock:
            if self._tlog is not None:
                self._tlog.close()
                self._tlog = None
            mf, self._mf = self._mf, None
        if mf is not None:
            with contextlib.suppress(OSError):
                mf.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_tlog(path: str | Path) -> Iterator[tuple[float, Message]]:
    """(unix time s, message) for every frame of a MAVProxy-style ``.tlog``, in file order.

    Read with ``pymavlink.mavutil.mavlink_connection(path)``, our dialect attached.
    """
    mf = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        mf.mav = load_dialect().MAVLink(mf)
        mf.mav.robust_parsing = True
        mf.first_byte = False
        while True:
            m = mf.recv_msg()
            if m is None:
                return
            if m.get_type() == "BAD_DATA":
                continue
            yield float(m._timestamp), decode(m)
    finally:
        mf.close()


# --------------------------------------------------------------------------------------------
# Heartbeats
# --------------------------------------------------------------------------------------------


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

