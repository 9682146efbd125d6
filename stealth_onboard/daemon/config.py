"""The daemon's configuration: one YAML file -> a frozen, validated :class:`DaemonConfig`.

Read once at start (uvicorn-style): every field is checked where it is read, unknown keys are
errors, and the first bad value raises :class:`ConfigError` naming the file and the field, e.g.
``daemon.yaml: cycle.budget_ms: expected a number < 1000 ms (the cycle period), got 1500``.
Nothing half-read is returned. Files the configuration points to (known threats, RCS table,
signing key) are read and checked here too, so a bad one stops the start, not the first cycle.
Relative paths are resolved against the configuration file's folder.

The format is documented field by field in ``docs/configuration.md``; an example is
``missions/daemon.example.yaml``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..link.errors import KeyFileError
from ..link.messages import MavComponent
from ..link.signing import SigningConfig, load_key_file
from ..physics.fusion import FusionRule
from ..physics.limits import VehicleLimits
from ..physics.rcs import RcsModel
from ..planning.cost import CostWeights
from ..planning.refine import RefineParams
from ..planning.registry import ALGORITHMS, DEFAULT_ALGORITHM

# The scenario loader's readers, so that the RCS block and the known-threats file have exactly
# the scenario format (docs/scenarios.md).
from ..scenario import Origin, Region, Threat, read_detection, read_vehicle_limits
from ..scenario import read_rcs as _read_scenario_rcs
from ..scenario import read_threat as _read_scenario_threat
from ..validation import FieldError, Fields, load_yaml_mapping

__all__ = [
    "BANK_LIMIT_PARAMS",
    "BANK_LIMIT_POLICIES",
    "PLANNER_ISOLATIONS",
    "SEQ_SCOPES",
    "BankLimitConfig",
    "ConfigError",
    "CycleConfig",
    "DaemonConfig",
    "DecisionConfig",
    "DetectionConfig",
    "GoalConfig",
    "LinkConfig",
    "LogConfig",
    "PlannerConfig",
    "RefineConfig",
    "ReportBounds",
    "StatusTextConfig",
    "build_planner",
    "check_url",
    "load_config",
    "load_threats_file",
    "refined_planner",
]

ConfigError = FieldError
"""A bad configuration: the message names the file, the field and what was expected."""

BANK_LIMIT_POLICIES = ("report", "set")
#: Autopilot bank-limit parameters we know the unit of: name -> (unit, factor to degrees).
BANK_LIMIT_PARAMS: Mapping[str, tuple[str, float]] = MappingProxyType(
    {"ROLL_LIMIT_DEG": ("deg", 1.0), "LIM_ROLL_CD": ("cdeg", 0.01), "FW_R_LIM": ("deg", 1.0)})
SEQ_SCOPES = ("threat", "sender")
PLANNER_ISOLATIONS = ("process", "thread")  # planner.isolation: where the planner runs

_URL_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


# --------------------------------------------------------------------------------------------
# The frozen configuration
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """The MAVLink link: where, who we are, who the autopilot is, signing."""

    url: str  # pymavlink-style: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/tty...
    sysid: int = 1  # our system id (a companion computer usually shares the autopilot's)
    compid: int = int(MavComponent.PATHPLANNER)  # our component id, 195 MAV_COMP_ID_PATHPLANNER
    vehicle_sysid: int = 1  # the autopilot's system id
    vehicle_compid: int = int(MavComponent.AUTOPILOT1)  # the autopilot's component id
    baud: int = 115200  # serial links only
    signing_key_file: Path | None = None  # 32 raw bytes or 64 hex characters; None: unsigned
    signing_link_id: int = 0  # 0..255, our link id in signature blocks
    signing: SigningConfig | None = field(default=None, repr=False)  # key loaded at start


@dataclass(frozen=True, slots=True)
class CycleConfig:
    """The replanning cycle."""

    rate_hz: float = 1.0  # replanning cycles per second
    budget_ms: float = 200.0  # planning time allowed per cycle (monotonic clock), ms
    deadline_fraction: float = 0.7  # the planner is told to stop at this share of the budget
    # a budget of work instead (units of planning.termination.WorkBudget: P_Net point-radar
    # pairs) on a machine doing work_units_per_ms (stealth-onboard calibrate); budget_ms is
    # then budget_work / work_units_per_ms, the time that work takes on that machine
    budget_work: float | None = None
    work_units_per_ms: float | None = None

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def budget_s(self) -> float:
        return self.budget_ms / 1000.0


@dataclass(frozen=True, slots=True)
class RefineConfig:
    """Route refinement after each complete plan (planning/refine.py): on or off, the share
    of the planner's time the search itself gets, and the refinement's knobs."""

    enabled: bool = True
    plan_share: float = 0.75
    params: RefineParams = field(default_factory=RefineParams)


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Which planner, and the keyword options handed to ``make_planner(name, **options)``."""

    name: str = DEFAULT_ALGORITHM
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    weights: CostWeights = field(default_factory=CostWeights)  # eq. 18 (planning/cost.py)
    refine: RefineConfig = field(default_factory=RefineConfig)
    isolation: str = "process"  # process: the planner in a child process; thread: in ours
    process_timeout_s: float = 5.0  # no answer within max(3 x budget, this): process replaced
    start_timeout_s: float = 120.0  # the planner process's start (kernel compilation), s


@dataclass(frozen=True, slots=True)
class GoalConfig:
    """Where to go, km in the local frame, and the arrival tolerance (km)."""

    x_km: float
    y_km: float
    z_km: float
    radius_km: float = 0.5

    @property
    def xyz_km(self) -> tuple[float, float, float]:
        return (self.x_km, self.y_km, self.z_km)


@dataclass(frozen=True, slots=True)
class DetectionConfig:
    """The detection model of the radar net: the vehicle's RCS, scans s (eq. 8), fusion (9)."""

    rcs: RcsModel
    scans: int = 3
    fusion: FusionRule = field(default_factory=FusionRule)


@dataclass(frozen=True, slots=True)
class ReportBounds:
    """What a THREAT_REPORT must satisfy to touch the threat picture (see ThreatStore)."""

    max_distance_km: float = 300.0  # straight-line distance of the radar from the origin, km
    alt_m: tuple[float, float] = (-500.0, 10000.0)  # radar altitude AMSL, m, inclusive
    c1: tuple[float, float] = (0.01, 20.0)  # eq. 7 exponent, inclusive
    c2_per_m2: tuple[float, float] = (1e-26, 1e-9)  # eq. 7 constant, m^-2, inclusive
    max_threats: int = 100  # radars from reports held at once; a new one beyond is rejected
    seq_scope: str = "threat"  # "threat": seq per (sender, threat_id); "sender": per sender

    def __post_init__(self):  # for bounds made in code; load_config names the field instead
        if self.seq_scope not in SEQ_SCOPES:
            raise ValueError(f"seq_scope must be one of {SEQ_SCOPES}, got {self.seq_scope!r}")
        for name in ("alt_m", "c1", "c2_per_m2"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name}: expected (min, max) with min <= max, got {(lo, hi)}")
        if not (self.max_distance_km > 0 and self.max_threats >= 1):
            raise ValueError("max_distance_km must be > 0 and max_threats >= 1")


@dataclass(frozen=True, slots=True)
class BankLimitConfig:
    """What to do when the autopilot's bank limit differs from ``vehicle.max_roll_deg``."""

    policy: str = "report"  # report: STATUSTEXT warning only; set: PARAM_SET it to ours
    param: str = "ROLL_LIMIT_DEG"  # ROLL_LIMIT_DEG, LIM_ROLL_CD (cdeg, older Plane), FW_R_LIM


@dataclass(frozen=True, slots=True)
class DecisionConfig:
    """When a new route replaces the flown mission (see daemon/decision.py)."""

    unsafe_p_net: float = 0.4  # the flown mission is unsafe when its peak P_net exceeds this
    min_peak_gain: float = 0.1  # else a candidate whose peak P_net is this much lower replaces it
    min_improvement: float = 0.1  # or one that costs this fraction less, at no higher peak
    hold_slack_p_net: float = 0.15  # same picture: "unsafe" only if the peak grew by this
    on_route_km: float = 0.3  # the flown mission is judged from the vehicle's foot point on
    #                           its leg when the vehicle is this close to it (0: never)
    adopt_new_picture: bool = True  # once per new picture, a no-worse differing route replaces it
    peak_weight: float = 20.0  # "no worse" for a new picture: cost + this * peak P_net, as the
    #                            route refinement weighs it (planner.refine.peak_weight)
    settle_s: float = 20.0  # vehicle s after a swap: while not yet on one of its legs, the
    #                         mission is judged by the figures it was accepted with
    unsafe_min_gain: float = 0.02  # an unsafe mission is replaced by a candidate this much
    #                                lower in peak P_net (a smaller gain is noise, not safety)
    answer_new_threats: bool = True  # new radars (a pop-up) while the flown mission is safe
    #                                  and kept: upload the route chosen for them once
    wait_for_search: bool = True  # an unsafe candidate answering a search still under way
    #                               waits for the next answer, once per picture


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Where the daemon records what it did. None: not recorded."""

    tlog: Path | None = None  # MAVProxy-style telemetry log of every frame in and out
    missions_dir: Path | None = None  # every uploaded mission, one file per upload


@dataclass(frozen=True, slots=True)
class StatusTextConfig:
    """Rate limit of the STATUSTEXT messages that report the daemon's state."""

    min_interval_s: float = 1.0  # at most one STATUSTEXT per this many seconds
    repeat_interval_s: float = 10.0  # the same text is not repeated sooner than this


@dataclass(frozen=True)
class DaemonConfig:
    """Everything the daemon needs, validated. ``source`` is the file it was read from."""

    source: str
    link: LinkConfig
    limits: VehicleLimits
    region: Region
    detection: DetectionConfig
    cycle: CycleConfig = field(default_factory=CycleConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    origin: Origin | None = None  # None: the vehicle's home position at start
    goal: GoalConfig | None = None  # None: no goal yet (nothing to plan)
    threats_file: Path | None = None
    known_threats: tuple[Threat, ...] = ()  # read from threats_file, local km
    reports: ReportBounds = field(default_factory=ReportBounds)
    bank_limit: BankLimitConfig = field(default_factory=BankLimitConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    logs: LogConfig = field(default_factory=LogConfig)
    statustext: StatusTextConfig = field(default_factory=StatusTextConfig)
    # vehicle.speed_tolerance_pct: the autopilot's cruise speed (read at start, planned with)
    # is reported when it differs from limits.speed_m_s by more than this share, %
    speed_tolerance_pct: float = 10.0


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _resolve(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else base / p


def _check_url(f: Fields, key: str) -> str:
    url = f.string(key)
    if url.startswith("/dev/") or re.fullmatch(r"COM\d+", url):
        return url
    if not url.startswith(_URL_PREFIXES):
        raise f.error(key, f"a MAVLink URL ({', '.join(p + 'HOST:PORT' for p in _URL_PREFIXES)}"
                      " or a serial device /dev/...)", url)
    rest = url.split(":", 1)[1]
    host, sep, port = rest.rpartition(":")
    if (not sep or not host or ":" in host or not host.strip() == host
            or not port.isascii() or not port.isdigit() or not 1 <= int(port) <= 65535):
        raise f.error(key, "HOST:PORT after the scheme (one ':' between them), PORT 1..65535",
                      url)
    return url


def check_url(url: str, source: str = "(command line)", field: str = "--connect") -> str:
    """``url`` checked exactly as ``link.url`` is in a configuration file; a bad one raises
    :class:`ConfigError` naming ``source`` and ``field`` (``run --connect``)."""
    return _check_url(Fields({field: url}, source), field)


def _read_link(f: Fields, base: Path) -> LinkConfig:
    url = _check_url(f, "url")
    sysid = f.number("sysid", 1, integer=True, min=1, max=255)
    compid = f.number("compid", int(MavComponent.PATHPLANNER), integer=True, min=1, max=255)
    vsys = f.number("vehicle_sysid", 1, integer=True, min=1, max=255)
    vcomp = f.number("vehicle_compid", int(MavComponent.AUTOPILOT1), integer=True, min=1,
                     max=255)
    if (sysid, compid) == (vsys, vcomp):
        raise f.error("compid", "ids of our own, not the vehicle's (sysid and compid both "
                      "equal vehicle_sysid and vehicle_compid)", compid)
    baud = f.number("baud", 115200, integer=True, positive=True)
    key_file = None
    link_id = 0
    signing = None
    if f.has("signing") and f.raw("signing") is not None:
        s = f.sub("signing")
        key_file = _resolve(base, s.string("key_file"))
        link_id = s.number("link_id", 0, integer=True, min=0, max=255)
        s.reject_unknown()
        try:
            signing = SigningConfig(key=load_key_file(key_file), link_id=link_id)
        except KeyFileError as exc:
            raise s.error("key_file", "a signing key file (32 raw bytes or 64 hex characters)",
                          detail=str(exc)) from exc
    else:
        f.raw("signing", None)
    f.reject_unknown()
    return LinkConfig(url, sysid, compid, vsys, vcomp, baud, key_file, link_id, signing)


def _read_cycle(f: Fields) -> CycleConfig:
    rate = f.number("rate_hz", 1.0, positive=True, max=50.0)
    period_ms = 1000.0 / rate
    work = rate_ms = None
    if f.has("budget_work") and f.raw("budget_work") is not None:
        if f.has("budget_ms"):
            raise f.error("budget_work", "either cycle.budget_ms or cycle.budget_work, not "
                          "both", f.raw("budget_work"))
        work = f.number("budget_work", positive=True)
        if not f.has("work_units_per_ms"):
            raise f.error("work_units_per_ms", "a positive number with cycle.budget_work (the "
                          "work units per ms of the machine the budget is stated for: "
                          "stealth-onboard calibrate)")
        rate_ms = f.number("work_units_per_ms", positive=True)
        budget = work / rate_ms
        if budget >= period_ms:
            raise f.error("budget_work", f"a budget below {period_ms:g} ms (the cycle period "
                          f"at {rate:g} Hz) at {rate_ms:g} units/ms, i.e. < "
                          f"{period_ms * rate_ms:.0f} units", work)
    else:
        f.raw("budget_work", None)
        if f.has("work_units_per_ms"):
            raise f.error("work_units_per_ms", "no value without cycle.budget_work",
                          f.raw("work_units_per_ms"))
        budget = f.number("budget_ms", 200.0, positive=True)
        if budget >= period_ms:
            raise f.error("budget_ms", f"a number < {period_ms:g} ms (the cycle period at "
                          f"{rate:g} Hz)", budget)
    frac = f.number("deadline_fraction", 0.7, positive=True, max=1.0)
    f.reject_unknown()
    return CycleConfig(float(rate), float(budget), float(frac), work, rate_ms)


def _freeze(value: Any, f: Fields, key: str) -> Any:
    """Planner options as immutable plain data (scalars, tuples, read-only mappings)."""
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise f.error(key, "finite numbers in planner options", value)
        return value
    if isinstance(value, list | tuple):
        return tuple(_freeze(v, f, key) for v in value)
    if isinstance(value, Mapping):
        if not all(isinstance(k, str) for k in value):
            raise f.error(key, "option names that are strings", list(value))
        return MappingProxyType({k: _freeze(v, f, key) for k, v in value.items()})
    raise f.error(key, "plain YAML values (numbers, strings, lists, mappings)",
                  type(value).__name__)


def _read_planner(f: Fields) -> PlannerConfig:
    name = f.string("name", DEFAULT_ALGORITHM, choices=ALGORITHMS)
    options = f.raw("options", None)
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise f.error("options", "a mapping of keyword options", options)
    for k in options:
        if not isinstance(k, str) or not k.isidentifier():
            raise f.error("options", "option names that are Python identifiers", k)
    frozen = _freeze(options, f, "options")
    weights = _read_weights(f.sub("weights", {}))
    refine = _read_refine(f.sub("refine", {}))
    isolation = f.string("isolation", "process", choices=PLANNER_ISOLATIONS)
    timeout = f.number("process_timeout_s", 5.0, positive=True, max=3600.0)
    start = f.number("start_timeout_s", 120.0, positive=True, max=3600.0)
    f.reject_unknown()
    return PlannerConfig(name, frozen, weights, refine, isolation, float(timeout), float(start))


def _read_refine(f: Fields) -> RefineConfig:
    """``planner.refine``: route refinement (planning/refine.py), each field optional."""
    base = RefineParams()
    enabled = f.boolean("enabled", True)
    share = f.number("plan_share", 0.75, positive=True, max=1.0)
    values: dict[str, Any] = {}
    if f.has("step_km"):
        values["step_km"] = f.number("step_km", positive=True)
    if f.has("min_step_km"):
        values["min_step_km"] = f.number("min_step_km", positive=True,
                                         max=values.get("step_km", base.step_km))
    if f.has("climb_fraction"):
        values["climb_fraction"] = f.number("climb_fraction", min=0.0, max=1.0)
    if f.has("peak_weight"):
        values["peak_weight"] = f.number("peak_weight", min=0.0)
    if f.has("samples_per_km"):
        values["samples_per_km"] = f.number("samples_per_km", positive=True)
    if f.has("drop_waypoints"):
        values["drop_waypoints"] = f.boolean("drop_waypoints")
    if f.has("max_sweeps"):
        values["max_sweeps"] = f.number("max_sweeps", min=1, integer=True)
    f.reject_unknown()
    return RefineConfig(enabled, float(share), replace(base, **values))


def _read_weights(f: Fields) -> CostWeights:
    """``planner.weights``: the eq. 18 cost weights (planning/cost.py), each optional."""
    base = CostWeights()
    values = {}
    for name in CostWeights.__dataclass_fields__:
        if f.has(name):
            values[name] = f.number(name, min=0.0) if name not in ("l_ref_km",
                                                                    "samples_per_km") \
                else f.number(name, positive=True)
    f.reject_unknown()
    return replace(base, **values)


def _read_origin(f: Fields) -> Origin:
    origin = Origin(f.number("lat_deg", min=-90, max=90), f.number("lon_deg", min=-180, max=180),
                    f.number("alt_m", 0.0, min=-500, max=10000))
    f.reject_unknown()
    return origin


def _read_goal(f: Fields, region: Region) -> GoalConfig:
    goal = GoalConfig(f.number("x_km"), f.number("y_km"), f.number("z_km"),
                      f.number("radius_km", 0.5, positive=True))
    if not region.contains(goal.xyz_km)[0]:
        raise FieldError(f.source, f.prefix, f"a goal inside the region ({region.describe()})",
                         got=list(goal.xyz_km))
    f.reject_unknown()
    return goal


def _read_detection(top: Fields, path: Path) -> DetectionConfig:
    rcs = _read_scenario_rcs(top.sub("rcs"), path)
    scans, fusion = read_detection(top.sub("detection", {}))
    return DetectionConfig(rcs, scans, fusion)


def _read_range(f: Fields, key: str, default: tuple[float, float], *, positive: bool = False
                ) -> tuple[float, float]:
    if not f.has(key):
        f.raw(key, None)
        return default
    lo, hi = f.pair(key)
    if positive and lo <= 0:
        raise f.error(key, "[min, max] with 0 < min (YAML reads 1e-9 as text: write 1.0e-9)",
                      [lo, hi])
    return lo, hi


def _read_reports(f: Fields) -> ReportBounds:
    d = ReportBounds()
    bounds = ReportBounds(
        max_distance_km=f.number("max_distance_km", d.max_distance_km, positive=True,
                                 max=5000.0),
        alt_m=_read_range(f, "alt_m", d.alt_m),
        c1=_read_range(f, "c1", d.c1, positive=True),
        c2_per_m2=_read_range(f, "c2_per_m2", d.c2_per_m2, positive=True),
        max_threats=f.number("max_threats", d.max_threats, integer=True, min=1, max=10000),
        seq_scope=f.string("seq_scope", d.seq_scope, choices=SEQ_SCOPES),
    )
    f.reject_unknown()
    return bounds


def _read_bank_limit(f: Fields) -> BankLimitConfig:
    cfg = BankLimitConfig(f.string("policy", "report", choices=BANK_LIMIT_POLICIES),
                          f.string("param", "ROLL_LIMIT_DEG", choices=tuple(BANK_LIMIT_PARAMS)))
    f.reject_unknown()
    return cfg


def _read_decision(f: Fields) -> DecisionConfig:
    cfg = DecisionConfig(f.number("unsafe_p_net", 0.4, positive=True, max=1.0),
                         f.number("min_peak_gain", 0.1, positive=True, max=1.0),
                         f.number("min_improvement", 0.1, min=0.0, max=0.99),
                         f.number("hold_slack_p_net", 0.15, min=0.0, max=1.0),
                         f.number("on_route_km", 0.3, min=0.0, max=5.0),
                         f.boolean("adopt_new_picture", True),
                         f.number("peak_weight", 20.0, min=0.0),
                         f.number("settle_s", 20.0, min=0.0, max=600.0),
                         f.number("unsafe_min_gain", 0.02, min=0.0, max=1.0),
                         f.boolean("answer_new_threats", True),
                         f.boolean("wait_for_search", True))
    f.reject_unknown()
    return cfg


def _optional_path(f: Fields, key: str, base: Path) -> Path | None:
    value = f.raw(key, None)
    if value is None:
        return None
    return _resolve(base, f.string(key))


def _read_logs(f: Fields, base: Path) -> LogConfig:
    tlog = _optional_path(f, "tlog", base)
    if tlog is not None:
        if tlog.is_dir():
            raise f.error("tlog", "a file path (this is a folder)", str(tlog))
        if not tlog.parent.is_dir():
            raise f.error("tlog", "a file in an existing folder", str(tlog),
                          detail=f"no folder {tlog.parent}")
    missions = _optional_path(f, "missions_dir", base)
    if missions is not None:
        if missions.exists() and not missions.is_dir():
            raise f.error("missions_dir", "a folder (this is a file)", str(missions))
        if not missions.exists() and not missions.parent.is_dir():
            raise f.error("missions_dir", "a folder that exists or can be created", str(missions),
                          detail=f"no folder {missions.parent}")
    f.reject_unknown()
    return LogConfig(tlog, missions)


def _read_statustext(f: Fields) -> StatusTextConfig:
    lo = f.number("min_interval_s", 1.0, positive=True, max=3600)
    rep = f.number("repeat_interval_s", 10.0, positive=True, max=86400)
    if rep < lo:
        raise f.error("repeat_interval_s", f"a number >= min_interval_s ({lo:g})", rep)
    f.reject_unknown()
    return StatusTextConfig(lo, rep)


def load_threats_file(path: str | Path, region: Region) -> tuple[Threat, ...]:
    """Known threats from a scenario-style file: a ``threats:`` list (and optional
    ``templates:``, ``name``, ``description``), each threat as in docs/scenarios.md, local km.

    Only ``kind: known`` threats: pop-ups arrive in flight as THREAT_REPORTs. Ids are unique.
    Raises :class:`ConfigError` naming the file and field.
    """
    path = Path(path)
    top = Fields(load_yaml_mapping(path, "threats file"), str(path))
    top.raw("name", None)
    top.raw("description", None)
    top.raw("templates", None)  # free-form: YAML anchors
    threats = []
    for t in top.items("threats"):
        threat = _read_scenario_threat(t, region)
        if threat.popup:
            raise t.error("kind", "known (pop-ups arrive as THREAT_REPORTs in flight)", "popup")
        threats.append(threat)
    ids = [t.id for t in threats]
    for i, tid in enumerate(ids):
        if tid in ids[:i]:
            raise FieldError(str(path), f"threats[{i}].id", "a unique id", got=tid)
    top.reject_unknown()
    return tuple(threats)


def load_config(path: str | Path) -> DaemonConfig:
    """Read and validate the daemon configuration. Raises :class:`ConfigError` naming the
    field (or the file it points to) of the first bad value."""
    path = Path(path)
    base = path.parent
    top = Fields(load_yaml_mapping(path, "configuration file"), str(path))
    link = _read_link(top.sub("link"), base)
    cycle = _read_cycle(top.sub("cycle", {}))
    planner = _read_planner(top.sub("planner", {}))
    vehicle = top.sub("vehicle")
    speed_tolerance = vehicle.number("speed_tolerance_pct", 10.0, min=0.0, max=100.0)
    limits = read_vehicle_limits(vehicle)
    r = top.sub("region")
    region = Region(r.pair("x_km"), r.pair("y_km"), r.pair("z_km"))
    r.reject_unknown()
    origin = None if top.raw("origin", None) is None else _read_origin(top.sub("origin"))
    goal = None if top.raw("goal", None) is None else _read_goal(top.sub("goal"), region)
    detection = _read_detection(top, path)
    threats_file = _optional_path(top, "threats_file", base)
    known: tuple[Threat, ...] = ()
    if threats_file is not None:
        try:
            known = load_threats_file(threats_file, region)
        except FieldError as exc:
            raise top.error("threats_file", "a valid threats file", str(threats_file),
                            detail=str(exc)) from exc
    reports = _read_reports(top.sub("reports", {}))
    bank = _read_bank_limit(top.sub("bank_limit", {}))
    decision = _read_decision(top.sub("decision", {}))
    logs = _read_logs(top.sub("logs", {}), base)
    statustext = _read_statustext(top.sub("statustext", {}))
    top.reject_unknown()
    return DaemonConfig(str(path), link, limits, region, detection, cycle, planner, origin,
                        goal, threats_file, known, reports, bank, decision, logs, statustext,
                        speed_tolerance_pct=float(speed_tolerance))


def build_planner(config: DaemonConfig, factory: Callable[..., Any] | None = None) -> Any:
    """The configured planner, ``factory(name, **options)`` (default ``make_planner``).

    Options the planner does not take (TypeError) or refuses (ValueError) become a
    :class:`ConfigError` naming ``planner.options``, so the start stops with the field's name.
    """
    if factory is None:
        from ..planning.registry import make_planner as factory
    try:
        planner = factory(config.planner.name, **dict(config.planner.options))
    except (TypeError, ValueError) as exc:
        raise FieldError(config.source, "planner.options",
                         f"options that planner {config.planner.name!r} accepts",
                         dict(config.planner.options), detail=str(exc)) from exc
    return refined_planner(planner, config.planner.refine)


def refined_planner(planner: Any, refine: RefineConfig | None = None) -> Any:
    """``planner`` wrapped in route refinement as ``refine`` says (default: the daemon's
    default ``planner.refine``), or ``planner`` itself when refinement is off. The daemon and
    ``stealth-onboard plan`` build their planners through here, so both refine alike."""
    refine = RefineConfig() if refine is None else refine
    if not refine.enabled:
        return planner
    from ..planning.refine import RefinedPlanner

    return RefinedPlanner(planner, refine.params, refine.plan_share)
