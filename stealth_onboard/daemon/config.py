"""The daemon's configuration: one YAML file -> a frozen, validated :class:`DaemonConfig`.

Read once at start (uvicorn-style): every field is checked where it is read, unknown keys are
errors, and the first bad value raises :class:`ConfigError` naming the file and the field, e.g.
``daemon.yaml: cycle.budget_ms: expected a number < 1000 ms (the cycle period), got 1500``.
Planner options are read the same way, one field at a time against the planner's typed
options (``planner.options.peak_rate: expected None (null) or a finite number >= 0``).
Nothing half-read is returned; every config object is built by keyword. Files the
configuration points to (known threats, RCS table, signing key) are read and checked here
too, so a bad one stops the start, not the first cycle.
Relative paths are resolved against the configuration file's folder.

The format is documented field by field in ``docs/configuration.md``; an example is
``missions/daemon.example.yaml``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..link.errors import KeyFileError
from ..link.messages import MavComponent
from ..link.signing import SigningConfig, load_key_file
from ..physics.detection import HIGH_DETECTION
from ..physics.fusion import FusionRule
from ..physics.limits import VehicleLimits
from ..physics.rcs import RcsModel
from ..planning.options import (
    OptionError,
    boolean,
    check_field,
    check_fields,
    number,
    option,
    option_names,
    options_from,
)
from ..planning.refine import RefineParams
from ..planning.registry import ALGORITHMS, DEFAULT_ALGORITHM, default_options
from ..planning.weights import CostWeights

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
    """Which planner, and its typed options (``registry.default_options(name)``'s type:
    ``ImprovedAStarOptions``, ``SasOptions``, ``DStarOptions``; None: the planner's preset)."""

    name: str = DEFAULT_ALGORITHM
    options: Any = None
    weights: CostWeights = field(default_factory=CostWeights)  # eq. 18 (planning/weights.py)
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
    """When a new route replaces the flown mission (see daemon/decision.py); each field is
    checked as it is set, in code or from the file (``decision.<field>``)."""

    # the flown mission is unsafe when its peak P_net exceeds this (load_config: default
    # planner.weights.p_limit, itself P_c)
    unsafe_p_net: float = option(HIGH_DETECTION, number(above=0.0, max=1.0))
    # else a candidate whose peak P_net is this much lower replaces it
    min_peak_gain: float = option(0.1, number(above=0.0, max=1.0))
    # or one that costs this fraction less, at no higher peak
    min_improvement: float = option(0.1, number(min=0.0, max=0.99))
    # same picture: "unsafe" only if the peak grew by this
    hold_slack_p_net: float = option(0.15, number(min=0.0, max=1.0))
    # the flown mission is judged from the vehicle's foot point on its leg when the vehicle
    # is this close to it (0: never)
    on_route_km: float = option(0.3, number(min=0.0, max=5.0))
    # once per new picture, a no-worse differing route replaces it (no worse: peak, and cost
    # + planner.weights.peak_rate x peak)
    adopt_new_picture: bool = option(True, boolean)
    # vehicle s after a swap: while not yet on one of its legs, the mission is judged by the
    # figures it was accepted with
    settle_s: float = option(20.0, number(min=0.0, max=600.0))
    # an unsafe mission is replaced by a candidate this much lower in peak P_net (a smaller
    # gain is noise, not safety)
    unsafe_min_gain: float = option(0.02, number(min=0.0, max=1.0))
    # new radars (a pop-up) while the flown mission is safe and kept: upload the route chosen
    # for them once
    answer_new_threats: bool = option(True, boolean)
    # an unsafe candidate answering a search still under way waits for the next answer, once
    # per picture
    wait_for_search: bool = option(True, boolean)

    def __post_init__(self):
        check_fields(self)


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
    return LinkConfig(url=url, sysid=sysid, compid=compid, vehicle_sysid=vsys,
                      vehicle_compid=vcomp, baud=baud, signing_key_file=key_file,
                      signing_link_id=link_id, signing=signing)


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
    return CycleConfig(rate_hz=float(rate), budget_ms=float(budget),
                       deadline_fraction=float(frac), budget_work=work,
                       work_units_per_ms=rate_ms)


def _read_fields(f: Fields, base: Any, names=None) -> Any:
    """``base`` (a typed options object) with the fields of ``f`` in ``names`` (default:
    every key of ``f``), one at a time: each name must be one of its fields and each value
    pass that field's check; an error names the file and ``<prefix>.<name>``."""
    cls = type(base)
    checked = {}
    for name in (f.data if names is None else [n for n in names if f.has(n)]):
        if not isinstance(name, str):
            raise f.error(str(name), f"an option name of {cls.__name__} (a string)")
        try:
            checked[name] = check_field(cls, name, f.raw(name))
        except OptionError as exc:
            raise FieldError(f.source, f.path(exc.field), exc.expected, exc.got) from None
    try:  # checks across fields (e.g. min_step_km <= step_km) name their field too
        return options_from(base, checked)
    except OptionError as exc:
        raise FieldError(f.source, f.path(exc.field), exc.expected, exc.got) from None


def _read_planner(f: Fields) -> PlannerConfig:
    name = f.string("name", DEFAULT_ALGORITHM, choices=ALGORITHMS)
    options = _read_fields(f.sub("options", {}), default_options(name))
    weights = _read_weights(f.sub("weights", {}))
    refine = _read_refine(f.sub("refine", {}))
    isolation = f.string("isolation", "process", choices=PLANNER_ISOLATIONS)
    timeout = f.number("process_timeout_s", 5.0, positive=True, max=3600.0)
    start = f.number("start_timeout_s", 120.0, positive=True, max=3600.0)
    f.reject_unknown()
    return PlannerConfig(name=name, options=options, weights=weights, refine=refine,
                         isolation=isolation, process_timeout_s=float(timeout),
                         start_timeout_s=float(start))


_MOVED = {"peak_weight": "planner.weights.peak_rate (the one route trade-off of the planner, "
                         "the refinement and the decision)"}


def _reject_moved(f: Fields) -> None:
    for key, where in _MOVED.items():
        if f.has(key):
            raise f.error(key, f"no value here: the setting is {where}", f.raw(key))


def _read_refine(f: Fields) -> RefineConfig:
    """``planner.refine``: route refinement (planning/refine.py), each field optional."""
    _reject_moved(f)
    enabled = f.boolean("enabled", True)
    share = f.number("plan_share", 0.75, positive=True, max=1.0)
    params = _read_fields(f, RefineParams(), option_names(RefineParams))
    f.reject_unknown()
    return RefineConfig(enabled=enabled, plan_share=float(share), params=params)


def _read_weights(f: Fields) -> CostWeights:
    """``planner.weights``: the eq. 18 cost weights and the route trade-off
    (planning/weights.py), each optional."""
    base = CostWeights()
    values = {}
    for name in CostWeights.__dataclass_fields__:
        if f.has(name):
            if name == "p_limit":  # P_c, a probability (decision.unsafe_p_net's default)
                values[name] = f.number(name, positive=True, max=1.0)
            elif name in ("popup_margin", "popup_margin_below"):  # probabilities
                values[name] = f.number(name, min=0.0, max=1.0)
            elif name in ("l_ref_km", "samples_per_km"):
                values[name] = f.number(name, positive=True)
            else:
                values[name] = f.number(name, min=0.0)
    f.reject_unknown()
    return replace(base, **values)


def _read_origin(f: Fields) -> Origin:
    origin = Origin(lat_deg=f.number("lat_deg", min=-90, max=90),
                    lon_deg=f.number("lon_deg", min=-180, max=180),
                    alt_m=f.number("alt_m", 0.0, min=-500, max=10000))
    f.reject_unknown()
    return origin


def _read_goal(f: Fields, region: Region) -> GoalConfig:
    goal = GoalConfig(x_km=f.number("x_km"), y_km=f.number("y_km"), z_km=f.number("z_km"),
                      radius_km=f.number("radius_km", 0.5, positive=True))
    if not region.contains(goal.xyz_km)[0]:
        raise FieldError(f.source, f.prefix, f"a goal inside the region ({region.describe()})",
                         got=list(goal.xyz_km))
    f.reject_unknown()
    return goal


def _read_detection(top: Fields, path: Path) -> DetectionConfig:
    rcs = _read_scenario_rcs(top.sub("rcs"), path)
    scans, fusion = read_detection(top.sub("detection", {}))
    return DetectionConfig(rcs=rcs, scans=scans, fusion=fusion)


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
    cfg = BankLimitConfig(
        policy=f.string("policy", "report", choices=BANK_LIMIT_POLICIES),
        param=f.string("param", "ROLL_LIMIT_DEG", choices=tuple(BANK_LIMIT_PARAMS)))
    f.reject_unknown()
    return cfg


def _read_decision(top: Fields, weights: CostWeights) -> DecisionConfig:
    """``decision``: each field optional and checked on its own; ``unsafe_p_net`` defaults
    to the soft limit P_c of ``planner.weights.p_limit``."""
    f = top.sub("decision", {})
    _reject_moved(f)
    return _read_fields(f, DecisionConfig(unsafe_p_net=weights.p_limit))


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
    return LogConfig(tlog=tlog, missions_dir=missions)


def _read_statustext(f: Fields) -> StatusTextConfig:
    lo = f.number("min_interval_s", 1.0, positive=True, max=3600)
    rep = f.number("repeat_interval_s", 10.0, positive=True, max=86400)
    if rep < lo:
        raise f.error("repeat_interval_s", f"a number >= min_interval_s ({lo:g})", rep)
    f.reject_unknown()
    return StatusTextConfig(min_interval_s=lo, repeat_interval_s=rep)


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
    region = Region(x_km=r.pair("x_km"), y_km=r.pair("y_km"), z_km=r.pair("z_km"))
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
    decision = _read_decision(top, planner.weights)
    logs = _read_logs(top.sub("logs", {}), base)
    statustext = _read_statustext(top.sub("statustext", {}))
    top.reject_unknown()
    return DaemonConfig(source=str(path), link=link, limits=limits, region=region,
                        detection=detection, cycle=cycle, planner=planner, origin=origin,
                        goal=goal, threats_file=threats_file, known_threats=known,
                        reports=reports, bank_limit=bank, decision=decision, logs=logs,
                        statustext=statustext, speed_tolerance_pct=float(speed_tolerance))


def build_planner(config: DaemonConfig, factory: Callable[..., Any] | None = None) -> Any:
    """The configured planner, ``factory(name, options=...)`` (default ``make_planner``),
    refined as ``planner.refine`` says. The options were checked field by field when the
    configuration was read."""
    if factory is None:
        from ..planning.registry import make_planner as factory
    p = config.planner
    planner = factory(p.name) if p.options is None else factory(p.name, options=p.options)
    return refined_planner(planner, p.refine)


def refined_planner(planner: Any, refine: RefineConfig | None = None) -> Any:
    """``planner`` wrapped in route refinement as ``refine`` says (default: the daemon's
    default ``planner.refine``), or ``planner`` itself when refinement is off. The daemon and
    ``stealth-onboard plan`` build their planners through here, so both refine alike."""
    refine = RefineConfig() if refine is None else refine
    if not refine.enabled:
        return planner
    from ..planning.refine import RefinedPlanner

    return RefinedPlanner(planner, refine.params, refine.plan_share)
