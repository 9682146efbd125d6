"""The threat picture: THREAT_REPORTs in, validated, an immutable snapshot out.

:class:`ThreatStore` is the only thing that changes the daemon's idea of where the radars are.
Every report is checked completely *before* it touches the picture (ArduPilot's obstacle
database takes items through one door too); a rejected report changes nothing but a counter and
comes back with its :class:`RejectReason`. Checks, in order:

1. shape: the message has every THREAT_REPORT field with the right type; ids and counters in
   their wire ranges (sysid/compid 0..255, threat_id/seq uint32, time uint64) -> ``MALFORMED``;
2. every number finite (NaN, +-inf) -> ``NOT_FINITE``;
3. ``kind`` one of KNOWN / POPUP / WITHDRAWN -> ``UNKNOWN_KIND``;
4. for KNOWN / POPUP only (a WITHDRAWN's other fields may be zero): latitude -90..90 and
   longitude -180..180 (``LAT_LON``), altitude in the configured range (``ALTITUDE``), c1 and c2
   positive and in their ranges (``C1`` / ``C2``), ``radius_m`` >= 0 (``RADIUS``), straight-
   line distance from the origin at most ``max_distance_km`` (``TOO_FAR``);
5. ``seq`` newer than the last accepted one (``REPLAYED``, see below);
6. a new radar beyond ``max_threats`` -> ``TOO_MANY``.

Sequence numbers (docs/protocol.md): with ``seq_scope`` "threat" a report is compared with the
last accepted report of the same (sender sysid, sender compid, threat_id); with "sender", with
the last accepted one of the same sender over all its threats. Equal or lower is a duplicate or
a replay. Seqs are plain integers, there is **no wrap-around**: a uint32 seq wraps after 4.3e9
reports (136 years at 1 report/s), and serial-number arithmetic would accept a replay of any
report older than 2^31. A sender that restarts from 0 must use new threat_ids (as
docs/protocol.md asks) or be forgotten with :meth:`ThreatStore.forget_sender`. Records are kept
after a WITHDRAWN, so an old report replayed after the withdrawal is still refused.

Accepted KNOWN / POPUP add or update a radar, WITHDRAWN removes it; a report that changes
nothing (a repeated re-statement) is accepted as ``UNCHANGED``. Each change bumps
``picture_id`` by one. Known threats from the configuration's threats file form picture 0 and
cannot be withdrawn by a report.

Pure: no I/O, no clock of its own (``now_s`` is passed in, any clock), not thread-safe (one
owner: the MAVLink loop). Positions go to the local ENU km frame through :mod:`..geo`.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from enum import Enum
from types import MappingProxyType
from typing import Any, NamedTuple

from ..geo import GeodeticOrigin, enu_km_to_geodetic, geodetic_to_enu_km
from ..link.messages import ThreatKind
from ..physics.detection import NettedRadar, RadarSite
from ..physics.fusion import FusionRule
from ..physics.rcs import RcsModel
from ..scenario import Threat
from .config import ReportBounds

__all__ = [
    "Change",
    "IngestResult",
    "Radar",
    "RejectReason",
    "StoreStats",
    "ThreatKey",
    "ThreatPicture",
    "ThreatStore",
]

_UINT32 = 2**32 - 1
_UINT64 = 2**64 - 1
_NAME_LEN = 16


class RejectReason(Enum):
    """Why a THREAT_REPORT was not applied."""

    MALFORMED = "malformed"  # missing field, wrong type, id / counter outside its wire range
    NOT_FINITE = "not_finite"  # NaN or infinity in a number
    UNKNOWN_KIND = "unknown_kind"
    LAT_LON = "lat_lon_out_of_range"
    ALTITUDE = "altitude_out_of_range"
    C1 = "c1_out_of_range"
    C2 = "c2_out_of_range"
    RADIUS = "radius_out_of_range"
    TOO_FAR = "too_far_from_origin"
    REPLAYED = "replayed_seq"  # seq equal to or lower than the last accepted one
    TOO_MANY = "too_many_threats"


class Change(Enum):
    """What an accepted report did to the picture."""

    ADDED = "added"
    UPDATED = "updated"
    REMOVED = "removed"
    UNCHANGED = "unchanged"  # same content again, or WITHDRAWN of a radar not held


class ThreatKey(NamedTuple):
    """Who reported which threat: the sender's ids and its threat_id."""

    sysid: int
    compid: int
    threat_id: int

    @property
    def radar_id(self) -> str:
        return f"{self.sysid}/{self.compid}/{self.threat_id}"


@dataclass(frozen=True, slots=True)
class Radar:
    """One radar of the picture. Positions km in the local frame (x east, y north, z up),
    geodetic as reported (WGS84 deg, m AMSL); c2 in m^-2 (eq. 7 with R in metres)."""

    id: str  # "sysid/compid/threat_id" for reports, the file's id for known threats
    x_km: float
    y_km: float
    z_km: float
    c1: float
    c2_per_m2: float
    kind: ThreatKind
    lat_deg: float
    lon_deg: float
    alt_m: float
    radius_m: float = 0.0  # nominal detection range, 0 if unknown
    name: str = ""
    key: ThreatKey | None = None  # None: from the threats file
    seq: int = -1  # seq of the report that last changed it (-1: from the file)
    time_observed_usec: int = 0  # UNIX epoch, as reported (0: from the file)
    changed_s: float = 0.0  # now_s of the ingest that last changed it
    changed_at: int = 0  # picture_id at which it last changed

    def site(self) -> RadarSite:
        return RadarSite(self.id, self.x_km, self.y_km, self.z_km, self.c1, self.c2_per_m2)

    def _content(self) -> tuple:
        return (self.x_km, self.y_km, self.z_km, self.c1, self.c2_per_m2, self.kind,
                self.lat_deg, self.lon_deg, self.alt_m, self.radius_m, self.name)


@dataclass(frozen=True)
class ThreatPicture:
    """An immutable snapshot: every radar (sorted by id) and what changed after ``since``.

    ``changed`` holds the ids added or updated after picture ``since``, ``removed`` those
    withdrawn after it (and not back since); with ``since`` None every radar counts as changed.
    """

    picture_id: int
    radars: tuple[Radar, ...]
    since: int | None = None
    changed: frozenset[str] = frozenset()
    removed: frozenset[str] = frozenset()

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.radars)

    def __len__(self) -> int:
        return len(self.radars)

    def get(self, radar_id: str) -> Radar | None:
        return next((r for r in self.radars if r.id == radar_id), None)

    def sites(self) -> tuple[RadarSite, ...]:
        return tuple(r.site() for r in self.radars)

    def net(self, rcs: RcsModel, scans: int = 3, fusion: FusionRule | None = None
            ) -> NettedRadar:
        """The picture as a radar net for :class:`~stealth_onboard.planning.problem.
        PlanningProblem` (every radar active)."""
        return NettedRadar(self.sites(), rcs, scans, fusion or FusionRule())


@dataclass(frozen=True)
class IngestResult:
    """The outcome of one report. ``reason`` None when accepted; ``picture_id`` after it."""

    accepted: bool
    picture_id: int
    reason: RejectReason | None = None
    change: Change | None = None
    radar_id: str | None = None
    detail: str = ""


@dataclass(frozen=True)
class StoreStats:
    """Counters since the store was made."""

    accepted: int
    rejected: Mapping[RejectReason, int]
    changes: Mapping[Change, int]

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


_MISSING = object()


def _is_int(v: Any) -> bool:  # Python and numpy integers, not booleans
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:  # Python and numpy reals, not booleans
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _clean_name(name: str) -> str:
    return "".join(c if " " <= c <= "~" else "?" for c in name[:_NAME_LEN])


class _Rejected(Exception):  # internal control flow: never escapes ingest()
    def __init__(self, reason: RejectReason, detail: str):
        super().__init__(detail)
        self.reason, self.detail = reason, detail


@dataclass
class _Checked:
    key: ThreatKey
    seq: int
    kind: ThreatKind
    radar: Radar | None  # None for WITHDRAWN


class ThreatStore:
    """The threat picture of one flight (see the module docstring).

    ``origin`` is the local frame's origin (WGS84 deg, m AMSL); ``bounds`` the configured
    report bounds; ``known`` the threats file's radars (local km), picture 0.
    """

    def __init__(self, origin: GeodeticOrigin, bounds: ReportBounds | None = None,
                 known: Iterable[Threat] = ()):
        self.origin = origin
        self.bounds = bounds or ReportBounds()
        self._radars: dict[str, Radar] = {}
        for t in known:
            if "/" in t.id:
                raise ValueError(f"known threat id {t.id!r}: '/' is reserved for report ids")
            if t.id in self._radars:
                raise ValueError(f"known threat id {t.id!r} given twice")
            lat, lon, alt = enu_km_to_geodetic(t.x_km, t.y_km, t.z_km, origin)
            self._radars[t.id] = Radar(t.id, t.x_km, t.y_km, t.z_km, t.c1, t.c2,
                                       ThreatKind.KNOWN, lat, lon, alt)
        self._file_ids = frozenset(self._radars)
        self._picture_id = 0
        self._last_seq: dict[tuple[int, ...], int] = {}
        self._removed_at: dict[str, int] = {}
        self._heard_s: dict[str, float] = {}
        self._accepted = 0
        self._rejected: Counter[RejectReason] = Counter()
        self._changes: Counter[Change] = Counter()

    # -- reading ----------------------------------------------------------------------------

    @property
    def picture_id(self) -> int:
        return self._picture_id

    def snapshot(self, since: int | None = None) -> ThreatPicture:
        """The picture now; ``changed`` / ``removed`` relative to picture ``since``."""
        radars = tuple(sorted(self._radars.values(), key=lambda r: r.id))
        if since is None:
            changed = frozenset(r.id for r in radars)
            removed: frozenset[str] = frozenset()
        else:
            changed = frozenset(r.id for r in radars if r.changed_at > since)
            removed = frozenset(i for i, pid in self._removed_at.items()
                                if pid > since and i not in self._radars)
        return ThreatPicture(self._picture_id, radars, since, changed, removed)

    @property
    def stats(self) -> StoreStats:
        return StoreStats(self._accepted, MappingProxyType(dict(self._rejected)),
                          MappingProxyType(dict(self._changes)))

    def last_heard_s(self, radar_id: str) -> float | None:
        """``now_s`` of the last accepted report about ``radar_id`` (None: never)."""
        return self._heard_s.get(radar_id)

    # -- changing ---------------------------------------------------------------------------

    def forget_sender(self, sysid: int, compid: int) -> int:
        """Forget the seq records of one sender (after it restarted from 0); its radars stay.

        Returns how many records were dropped. Replays of its old reports are accepted again.
        """
        drop = [k for k in self._last_seq if k[0] == sysid and k[1] == compid]
        for k in drop:
            del self._last_seq[k]
        return len(drop)

    def ingest(self, report: Any, now_s: float) -> IngestResult:
        """Validate ``report`` (a :class:`~stealth_onboard.link.messages.ThreatReport`) and
        apply it, or reject it without touching the picture. Never raises for a bad report."""
        try:
            checked = self._check(report, now_s)
            self._check_seq(checked)
            radar_id = checked.key.radar_id
            if (checked.radar is not None and radar_id not in self._radars
                    and len(self._radars) - len(self._file_ids) >= self.bounds.max_threats):
                raise _Rejected(RejectReason.TOO_MANY,
                                f"already {self.bounds.max_threats} radars from reports")
        except _Rejected as rej:
            self._rejected[rej.reason] += 1
            return IngestResult(False, self._picture_id, rej.reason, None, None, rej.detail)
        # Everything checked: apply in one go.
        self._last_seq[self._seq_key(checked.key)] = checked.seq
        self._accepted += 1
        self._heard_s[radar_id] = now_s
        change = self._apply(radar_id, checked.radar, now_s)
        self._changes[change] += 1
        return IngestResult(True, self._picture_id, None, change, radar_id)

    def _apply(self, radar_id: str, radar: Radar | None, now_s: float) -> Change:
        old = self._radars.get(radar_id)
        if radar is None:  # WITHDRAWN
            if old is None:
                return Change.UNCHANGED
            self._picture_id += 1
            del self._radars[radar_id]
            self._removed_at[radar_id] = self._picture_id
            return Change.REMOVED
        if old is not None and old._content() == radar._content():
            return Change.UNCHANGED  # the snapshot stays equal: its picture_id is unchanged
        self._picture_id += 1
        self._radars[radar_id] = replace(radar, changed_s=float(now_s),
                                         changed_at=self._picture_id)
        self._removed_at.pop(radar_id, None)
        return Change.ADDED if old is None else Change.UPDATED

    # -- checks -----------------------------------------------------------------------------

    def _seq_key(self, key: ThreatKey) -> tuple[int, ...]:
        return tuple(key) if self.bounds.seq_scope == "threat" else (key.sysid, key.compid)

    def _check_seq(self, checked: _Checked) -> None:
        last = self._last_seq.get(self._seq_key(checked.key))
        if last is not None and checked.seq <= last:
            raise _Rejected(RejectReason.REPLAYED,
                            f"seq {checked.seq} <= last accepted {last}")

    def _check(self, report: Any, now_s: float) -> _Checked:
        get = lambda name: getattr(report, name, _MISSING)  # noqa: E731
        ints = {}
        for name, hi in (("src_system", 255), ("src_component", 255), ("threat_id", _UINT32),
                         ("seq", _UINT32), ("time_observed_usec", _UINT64)):
            v = get(name)
            if not _is_int(v) or not 0 <= v <= hi:
                raise _Rejected(RejectReason.MALFORMED, f"{name}: expected an integer 0..{hi}, "
                                f"got {_short(v)}")
            ints[name] = int(v)
        nums = {}
        for name in ("lat_deg", "lon_deg", "alt_m", "c1", "c2_per_m2", "radius_m"):
            v = get(name)
            if not _is_number(v):
                raise _Rejected(RejectReason.MALFORMED, f"{name}: expected a number, got "
                                f"{_short(v)}")
            try:
                f = float(v)
            except (OverflowError, ValueError, TypeError):  # an int too large for a float
                f = math.inf
            if not math.isfinite(f):
                raise _Rejected(RejectReason.NOT_FINITE, f"{name}: {_short(v)}")
            nums[name] = f
        name = get("name")
        if name is _MISSING or name is None:
            name = ""
        if not isinstance(name, str):
            raise _Rejected(RejectReason.MALFORMED, f"name: expected text, got {_short(name)}")
        kind_raw = get("kind")
        if not _is_int(kind_raw) or kind_raw not in {k.value for k in ThreatKind}:
            raise _Rejected(RejectReason.UNKNOWN_KIND, f"kind {_short(kind_raw)}")
        kind = ThreatKind(int(kind_raw))
        key = ThreatKey(ints["src_system"], ints["src_component"], ints["threat_id"])
        if kind is ThreatKind.WITHDRAWN:
            return _Checked(key, ints["seq"], kind, None)
        radar = self._check_position(key, kind, ints, nums, _clean_name(name), now_s)
        return _Checked(key, ints["seq"], kind, radar)

    def _check_position(self, key, kind, ints, nums, name, now_s) -> Radar:
        b = self.bounds
        lat, lon, alt = nums["lat_deg"], nums["lon_deg"], nums["alt_m"]
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise _Rejected(RejectReason.LAT_LON, f"lat {lat:g}, lon {lon:g} deg")
        if not b.alt_m[0] <= alt <= b.alt_m[1]:
            raise _Rejected(RejectReason.ALTITUDE, f"alt {alt:g} m outside {b.alt_m}")
        c1, c2 = nums["c1"], nums["c2_per_m2"]
        if not (c1 > 0 and b.c1[0] <= c1 <= b.c1[1]):
            raise _Rejected(RejectReason.C1, f"c1 {c1:g} outside {b.c1}")
        if not (c2 > 0 and b.c2_per_m2[0] <= c2 <= b.c2_per_m2[1]):
            raise _Rejected(RejectReason.C2, f"c2 {c2:g} m^-2 outside {b.c2_per_m2}")
        if nums["radius_m"] < 0:
            raise _Rejected(RejectReason.RADIUS, f"radius_m {nums['radius_m']:g} < 0")
        x, y, z = geodetic_to_enu_km(lat, lon, alt, self.origin)
        if not all(math.isfinite(v) for v in (x, y, z)):
            raise _Rejected(RejectReason.NOT_FINITE, "position in the local frame")
        dist = math.sqrt(x * x + y * y + z * z)  # straight line: the antipode is far too
        if dist > b.max_distance_km:
            raise _Rejected(RejectReason.TOO_FAR, f"{dist:.1f} km from the origin, limit "
                            f"{b.max_distance_km:g} km")
        return Radar(key.radar_id, x, y, z, c1, c2, kind, lat, lon, alt, nums["radius_m"], name,
                     key, ints["seq"], ints["time_observed_usec"], float(now_s))


def _short(value: Any) -> str:
    if value is _MISSING:
        return "nothing (missing)"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."

