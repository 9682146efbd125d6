"""Scenario files (YAML) -> a frozen, validated :class:`Scenario`.

A scenario is the threat layout and the vehicle of one mission: region, local frame origin,
start and goal, speed and limits, RCS model, scan count, fusion rule and threats (known from the
start, or pop-ups with a trigger). The file format is documented in ``docs/scenarios.md``; every
bad value raises :class:`ScenarioError` naming the file and the field, before anything is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .physics.detection import NettedRadar, RadarSite
from .physics.fusion import FusionRule
from .physics.kinematics import compass_deg_to_course
from .physics.limits import VehicleLimits
from .physics.radar import c2_for_r50
from .physics.rcs import ConstantRcs, EllipsoidRcs, RcsModel, RcsTableError, TableRcs
from .physics.region import Region
from .validation import FieldError, Fields, load_yaml_mapping

if TYPE_CHECKING:
    from .planning.problem import PlanningProblem
    from .planning.weights import CostWeights

ScenarioError = FieldError
"""A bad scenario file: the message names the file, the field and what was expected."""

KINDS = ("known", "popup")


@dataclass(frozen=True, slots=True)
class Origin:
    """Geodetic origin of the local frame (x east, y north, z up): WGS84 degrees, metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class Trigger:
    """When a pop-up threat appears: at a mission time, and/or when the vehicle comes within a
    slant range of it -- whichever happens first. ``None`` for a condition not used."""

    at_time_s: float | None = None
    within_range_km: float | None = None


@dataclass(frozen=True, slots=True)
class Threat:
    """One radar: id, position (km, local frame), eq. 7 constants (c2 in m^-2), kind, trigger."""

    id: str
    x_km: float
    y_km: float
    z_km: float
    c1: float
    c2: float
    kind: str = "known"
    trigger: Trigger | None = None

    @property
    def popup(self) -> bool:
        return self.kind == "popup"

    def site(self) -> RadarSite:
        return RadarSite(self.id, self.x_km, self.y_km, self.z_km, self.c1, self.c2)


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    origin: Origin
    region: Region
    start_km: tuple[float, float, float]
    start_course_rad: float
    goal_km: tuple[float, float, float]
    limits: VehicleLimits
    rcs: RcsModel
    scans: int
    fusion: FusionRule
    threats: tuple[Threat, ...]
    description: str = ""
    goal_radius_km: float = 0.5
    _net: NettedRadar | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_net", NettedRadar(
            tuple(t.site() for t in self.threats), self.rcs, self.scans, self.fusion))

    @property
    def net(self) -> NettedRadar:
        """Every threat of the scenario as one radar net (use an ``active`` mask for timing)."""
        return self._net

    @property
    def popup_mask(self) -> np.ndarray:
        return np.array([t.popup for t in self.threats], dtype=bool)

    def with_all_threats_known(self) -> Scenario:
        """The same scenario with every pop-up known from the start (``--all-threats``)."""
        return replace(self, threats=tuple(replace(t, kind="known", trigger=None)
                                           for t in self.threats), _net=None)

    def without_popups(self) -> Scenario:
        """The same scenario with only the threats known at the start (the static picture)."""
        return replace(self, threats=tuple(t for t in self.threats if not t.popup), _net=None)

    def trigger_times(self, t_s, xyz_km) -> np.ndarray:
        """Mission time each threat becomes active along a track (times ``t_s``, points
        ``xyz_km``), shape (M,): 0 for known threats, inf for a pop-up that never triggers.

        A range trigger fires at the first track sample within the slant range.
        """
        t = np.asarray(t_s, dtype=float).reshape(-1)
        xyz = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
        out = np.zeros(len(self.threats))
        for j, th in enumerate(self.threats):
            if not th.popup:
                continue
            when = math.inf
            if th.trigger.at_time_s is not None:
                when = th.trigger.at_time_s
            if th.trigger.within_range_km is not None and len(t):
                d = np.linalg.norm(xyz - [th.x_km, th.y_km, th.z_km], axis=1)
                inside = np.flatnonzero(d <= th.trigger.within_range_km)
                if inside.size:
                    when = min(when, float(t[inside[0]]))
            out[j] = when
        return out

    def active_mask(self, t_s, xyz_km, all_threats: bool = False) -> np.ndarray:
        """(P, M) booleans: which threats are active at each track sample."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        if all_threats:
            return np.ones((len(t), len(self.threats)), dtype=bool)
        return t[:, None] >= self.trigger_times(t, xyz_km)[None, :]


def read_vehicle_limits(v: Fields) -> VehicleLimits:
    """The ``vehicle`` block: speed and the limits of eq. 3-5."""
    limits = VehicleLimits(
        speed_m_s=v.number("speed_km_h", positive=True, max=5000) / 3.6,
        max_heading_change_deg=v.number("max_heading_change_deg", 60.0, positive=True, max=180),
        max_pitch_deg=v.number("max_pitch_deg", 60.0, positive=True, max=89),
        max_roll_deg=v.number("max_roll_deg", 45.0, positive=True, max=85),
    )
    v.reject_unknown()
    return limits


def read_detection(d: Fields) -> tuple[int, FusionRule]:
    """The ``detection`` block: scans s (eq. 8) and the fusion rule (eq. 9-11)."""
    scans = d.number("scans", 3, integer=True, min=1, max=1000)
    fu = d.sub("fusion", {})
    k0_raw = fu.raw("k0", "auto")
    k0 = None if k0_raw == "auto" else fu.number("k0", integer=True, min=1)
    fusion = FusionRule(k0, fu.number("k0_factor", 1.5, positive=True),
                        fu.string("k0_rounding", "ceil", choices=("ceil", "round", "floor")))
    fu.reject_unknown()
    d.reject_unknown()
    return scans, fusion


def read_rcs(f: Fields, scenario_path: Path) -> RcsModel:
    model = f.string("model", choices=("ellipsoid", "table", "constant"))
    if model == "ellipsoid":
        rcs = EllipsoidRcs(f.number("a_m", positive=True), f.number("b_m", positive=True),
                           f.number("c_m", positive=True))
    elif model == "constant":
        rcs = ConstantRcs(f.number("sigma_m2", positive=True))
    else:
        file = f.string("file")
        table_path = (scenario_path.parent / file) if not Path(file).is_absolute() else Path(file)
        interp_db = f.boolean("interpolate_db", True)
        try:
            rcs = TableRcs.from_csv(table_path, interpolate_db=interp_db)
        except RcsTableError as exc:
            raise f.error("file", "a valid RCS table CSV", detail=str(exc)) from exc
    f.reject_unknown()
    return rcs


def _read_point(f: Fields, region: Region, what: str) -> tuple[float, float, float]:
    p = (f.number("x_km"), f.number("y_km"), f.number("z_km"))
    if not region.contains(np.array(p))[0]:
        raise FieldError(f.source, f.prefix, f"a {what} inside the region ({region.describe()})",
                         got=list(p))
    return p


def read_threat(f: Fields, region: Region) -> Threat:
    tid = f.raw("id")
    if isinstance(tid, bool) or not isinstance(tid, (str, int)) or str(tid).strip() == "":
        raise f.error("id", "a non-empty string or integer", tid)
    x, y = f.number("x_km"), f.number("y_km")
    z = f.number("z_km", 0.0)
    if not (region.x_km[0] <= x <= region.x_km[1] and region.y_km[0] <= y <= region.y_km[1]):
        raise FieldError(f.source, f.prefix, f"a threat inside the region ({region.describe()})",
                         got=[x, y, z])
    c1 = f.number("c1", positive=True)
    if f.has("c2"):
        c2 = f.number("c2", positive=True)
        if f.has("r50_km"):
            raise f.error("r50_km", "either c2 or r50_km, not both")
    elif f.has("r50_km"):
        c2 = c2_for_r50(f.number("r50_rcs_m2", 1.0, positive=True),
                        f.number("r50_km", positive=True) * 1000.0)
    else:
        raise f.error("c2", "a value (the field is missing; give c2 in m^-2 or r50_km)")
    kind = f.string("kind", "known", choices=KINDS)
    trigger = None
    if kind == "popup":
        tf = f.sub("trigger")
        at = tf.number("at_time_s", None, min=0.0)
        rng = tf.number("within_range_km", None, positive=True)
        if at is None and rng is None:
            raise tf.error("at_time_s", "at_time_s and/or within_range_km for a pop-up")
        tf.reject_unknown()
        trigger = Trigger(at, rng)
    elif f.has("trigger"):
        raise f.error("trigger", "no trigger on a known threat (use kind: popup)")
    f.reject_unknown()
    return Threat(str(tid), x, y, z, c1, c2, kind, trigger)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file. Raises :class:`ScenarioError` naming the field."""
    path = Path(path)
    top = Fields(load_yaml_mapping(path, "scenario file"), str(path))
    name = top.string("name", path.stem)
    description = top.string("description", "")
    o = top.sub("origin")
    origin = Origin(o.number("lat_deg", min=-90, max=90), o.number("lon_deg", min=-180, max=180),
                    o.number("alt_m", 0.0, min=-500, max=10000))
    o.reject_unknown()
    r = top.sub("region")
    region = Region(r.pair("x_km"), r.pair("y_km"), r.pair("z_km"))
    r.reject_unknown()
    s = top.sub("start")
    start = _read_point(s, region, "start")
    g = top.sub("goal")
    goal = _read_point(g, region, "goal")
    goal_radius = g.number("radius_km", 0.5, positive=True)
    g.reject_unknown()
    if s.has("heading_deg"):
        course = float(compass_deg_to_course(s.number("heading_deg", min=-360, max=360)))
    else:
        course = math.atan2(goal[1] - start[1], goal[0] - start[0])
    s.reject_unknown()
    limits = read_vehicle_limits(top.sub("vehicle"))
    rcs = read_rcs(top.sub("rcs"), path)
    scans, fusion = read_detection(top.sub("detection", {}))
    top.raw("templates", None)  # free-form: a place for YAML anchors such as a radar type
    threats = tuple(read_threat(t, region) for t in top.items("threats"))
    ids = [t.id for t in threats]
    for i, tid in enumerate(ids):
        if tid in ids[:i]:
            raise FieldError(str(path), f"threats[{i}].id", "a unique id", got=tid)
    top.reject_unknown()
    return Scenario(name, str(path), origin, region, start, course, goal, limits, rcs, scans,
                    fusion, threats, description, goal_radius)


def problem_from_scenario(scenario: Scenario, *, at_time_s: float = 0.0,
                          all_threats: bool = False, start_km=None, start_course_rad=None,
                          active=None, weights: CostWeights | None = None,
                          picture_id: int = 0) -> PlanningProblem:
    """The planning problem of ``scenario`` at mission time ``at_time_s``: from its start (or
    ``start_km``, ``start_course_rad``) to its goal, against the threats known then.

    By default the known threats are active, and the pop-ups whose time trigger has passed
    (range triggers need a track: pass ``active`` explicitly); every threat with
    ``all_threats``. Here and not in planning/, which knows nothing of scenario files.
    """
    from .planning.problem import PlanningProblem
    from .planning.weights import CostWeights

    if active is None:
        if all_threats:
            active = np.ones(len(scenario.threats), dtype=bool)
        else:
            active = np.array([(not t.popup) or (t.trigger.at_time_s is not None
                                                  and t.trigger.at_time_s <= at_time_s)
                               for t in scenario.threats], dtype=bool)
    return PlanningProblem(
        start_km=np.asarray(scenario.start_km if start_km is None else start_km, float),
        start_course_rad=float(scenario.start_course_rad if start_course_rad is None
                               else start_course_rad),
        goal_km=np.asarray(scenario.goal_km, float),
        limits=scenario.limits, region=scenario.region, net=scenario.net, active=active,
        weights=weights or CostWeights(), goal_radius_km=scenario.goal_radius_km,
        t0_s=at_time_s, picture_id=picture_id)
