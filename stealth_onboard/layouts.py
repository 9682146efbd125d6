"""Random threat layouts nobody tuned for: one generator for the CLI and the benchmarks.

``generate(family, count, seed)`` returns ``count`` frozen :class:`Scenario` objects; layout
k depends only on (family, seed, k) (its own ``SeedSequence`` child), so the same seed gives the
same layouts whatever the count. ``write_layouts`` is the only I/O: scenario YAML files that
``load_scenario`` reads back to the same figures. Every family's distributions are documented
in ``docs/scenarios.md`` ("Generated layouts"); the radar type, RCS and detection are the paper
scenarios' (docs/models.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from .physics.fusion import FusionRule
from .physics.kinematics import compass_deg_to_course, course_to_compass_deg
from .physics.limits import VehicleLimits
from .physics.rcs import EllipsoidRcs
from .scenario import Origin, Region, Scenario, Threat, Trigger

FAMILIES = ("paper", "dense", "fast", "wide")

# The paper scenarios' radar type (P_t = 0.5 at 12 km against 1 m^2), RCS, frame and airframe.
RADAR_C1 = 2.0
RADAR_C2_M2 = 4.8225e-17
RCS = EllipsoidRcs(0.3172, 0.1784, 1.003)
ORIGIN = Origin(-35.3632621, 149.1652374, 584.0)
SCANS = 3
FUSION = FusionRule(None, 1.5, "ceil")
ALT_KM = 2.0
Z_RANGE_KM = (0.0, 3.0)
PAPER_SPEED_KM_H = 500.0
PAPER_ROLL_DEG = 45.0
MAX_HEADING_CHANGE_DEG = 60.0
MAX_PITCH_DEG = 60.0
CLEAR_KM = 2.0  # no radar this close (horizontally) to the start or the goal
GOAL_RADIUS_KM = 0.5


class LayoutError(ValueError):
    """A bad request to the generator (unknown family, negative count): the message says which."""


def _r(x: float, nd: int = 3) -> float:
    """Round a generated figure so the YAML file holds exactly the value the Scenario has."""
    return float(round(float(x), nd))


def _limits(speed_km_h: float, roll_deg: float) -> VehicleLimits:
    # The same arithmetic as scenario.read_vehicle_limits, so a file reads back equal.
    return VehicleLimits(speed_m_s=speed_km_h / 3.6, max_heading_change_deg=MAX_HEADING_CHANGE_DEG,
                         max_pitch_deg=MAX_PITCH_DEG, max_roll_deg=roll_deg)


def _radars(rng, m: int, lo: float, hi: float, keep_clear, n_popup: int, trigger,
            within=None) -> tuple:
    """``m`` radars uniform in [lo, hi]^2 (and where ``within(xy)`` holds, if given), none
    within CLEAR_KM of a point of ``keep_clear``; ``n_popup`` of them (chosen at random)
    pop-ups with ``trigger(rng)``."""
    pts: list[tuple[float, float]] = []
    clear = np.asarray(keep_clear, dtype=float).reshape(-1, 2)
    while len(pts) < m:
        xy = rng.uniform(lo, hi, 2)
        if np.min(np.hypot(*(clear - xy).T)) < CLEAR_KM:
            continue
        if within is not None and not within(xy):
            continue
        pts.append((_r(xy[0]), _r(xy[1])))
    popup = set(rng.choice(m, size=min(n_popup, m), replace=False).tolist()) if n_popup else set()
    out = []
    for i, (x, y) in enumerate(pts):
        if i in popup:
            out.append(Threat(f"R{i}", x, y, 0.0, RADAR_C1, RADAR_C2_M2, "popup", trigger(rng)))
        else:
            out.append(Threat(f"R{i}", x, y, 0.0, RADAR_C1, RADAR_C2_M2))
    return tuple(out)


def _flight_trigger(start, goal, speed_km_h: float):
    """Pop-up triggers inside the flight: a time in 10-70 % of the straight flight's duration
    at this speed, and for half of them also a slant range of 8-14 km (whichever first)."""
    duration_s = math.dist(start[:2], goal[:2]) / (speed_km_h / 3600.0)

    def trigger(rng) -> Trigger:
        at = _r(rng.uniform(0.1, 0.7) * duration_s, 1)
        rng_km = _r(rng.uniform(8.0, 14.0), 2) if rng.random() < 0.5 else None
        return Trigger(at_time_s=at, within_range_km=rng_km)

    return trigger


def _scenario(name, description, side_km, start, goal, course, limits, threats) -> Scenario:
    region = Region((0.0, float(side_km)), (0.0, float(side_km)), Z_RANGE_KM)
    return Scenario(name, "", ORIGIN, region, tuple(start), float(course), tuple(goal), limits,
                    RCS, SCANS, FUSION, threats, description, GOAL_RADIUS_KM)


def _toward(start, goal) -> float:
    # The loader's default course when a file gives no heading.
    return math.atan2(goal[1] - start[1], goal[0] - start[0])


def _paper_net(rng, name, speed_km_h=PAPER_SPEED_KM_H, roll_deg=PAPER_ROLL_DEG) -> Scenario:
    """Scenario 2's frame; 4-13 radars uniform in [3, 23]^2 km, each a pop-up with chance 1/4,
    triggered at 30-110 s (scaled by 500 km/h / speed: the same places along the flight)."""
    start, goal = (5.0, 5.0, ALT_KM), (25.0, 25.0, ALT_KM)
    scale = PAPER_SPEED_KM_H / speed_km_h
    m = int(rng.integers(4, 14))
    threats = []
    while len(threats) < m:
        xy = rng.uniform(3.0, 23.0, 2)
        if min(math.dist(xy, start[:2]), math.dist(xy, goal[:2])) < CLEAR_KM:
            continue
        i = len(threats)
        x, y = _r(xy[0]), _r(xy[1])
        if rng.random() < 0.25:
            trig = Trigger(at_time_s=_r(rng.uniform(30.0, 110.0) * scale, 1))
            threats.append(Threat(f"R{i}", x, y, 0.0, RADAR_C1, RADAR_C2_M2, "popup", trig))
        else:
            threats.append(Threat(f"R{i}", x, y, 0.0, RADAR_C1, RADAR_C2_M2))
    return _scenario(name, f"paper-like net, {m} radars", 25.0, start, goal,
                     _toward(start, goal), _limits(speed_km_h, roll_deg), tuple(threats))


def _dense_net(rng, name, speed_km_h=PAPER_SPEED_KM_H, roll_deg=PAPER_ROLL_DEG) -> Scenario:
    """A 30-40 km square, one radar per 40-60 km^2, start and goal 2 km inside opposite sides
    (which pair of sides at random), 2-4 pop-ups triggered inside the flight."""
    side = _r(rng.uniform(30.0, 40.0), 1)
    per_radar = rng.uniform(40.0, 60.0)
    m = max(1, round(side * side / per_radar))
    along = [_r(rng.uniform(0.25, 0.75) * side), _r(rng.uniform(0.25, 0.75) * side)]
    inset = 2.0
    way = int(rng.integers(0, 4))  # 0 W->E, 1 E->W, 2 S->N, 3 N->S
    a, b = (inset, _r(side - inset)) if way in (0, 2) else (_r(side - inset), inset)
    if way < 2:
        start, goal = (a, along[0], ALT_KM), (b, along[1], ALT_KM)
    else:
        start, goal = (along[0], a, ALT_KM), (along[1], b, ALT_KM)
    n_pop = int(rng.integers(2, 5))
    threats = _radars(rng, m, 1.0, side - 1.0, [start[:2], goal[:2]], n_pop,
                      _flight_trigger(start, goal, speed_km_h))
    return _scenario(name, f"dense net, {m} radars over {side:g} km", side, start, goal,
                     _toward(start, goal), _limits(speed_km_h, roll_deg), threats)


def _fast(rng, name) -> Scenario:
    """A 400-700 km/h airframe with a 30-45 deg bank limit over a paper-like or a dense net
    (even chance)."""
    speed = _r(rng.uniform(400.0, 700.0), 0)
    roll = _r(rng.uniform(30.0, 45.0), 1)
    net = _paper_net if rng.random() < 0.5 else _dense_net
    sc = net(rng, name, speed, roll)
    return _replace_description(sc, f"{speed:g} km/h, {roll:g} deg bank "
                                    f"(r_min {sc.limits.min_turn_radius_km:.1f} km); "
                                    + sc.description)


def _segment_distance(xy, a, b) -> float:
    ab = np.subtract(b, a)
    t = float(np.clip(np.dot(np.subtract(xy, a), ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.hypot(*(np.asarray(xy) - (np.asarray(a) + t * ab))))


def _wide(rng, name) -> Scenario:
    """A 40-60 km square, start and goal anywhere 3 km inside it at least half the side
    apart (any direction), the start course toward the goal +- 45 deg; 20-40 radars within
    10-16 km of the start-goal line (the net stands where the flight goes: spread over the
    whole square the same radars leave it nearly empty), 2-4 of them pop-ups."""
    side = _r(rng.uniform(40.0, 60.0), 1)
    m = int(rng.integers(20, 41))
    while True:
        s = rng.uniform(3.0, side - 3.0, 2)
        g = rng.uniform(3.0, side - 3.0, 2)
        if math.dist(s, g) >= 0.5 * side:
            break
    start, goal = (_r(s[0]), _r(s[1]), ALT_KM), (_r(g[0]), _r(g[1]), ALT_KM)
    to_goal_deg = float(course_to_compass_deg(_toward(start, goal)))
    heading_deg = _r((to_goal_deg + rng.uniform(-45.0, 45.0)) % 360.0, 2)
    course = float(compass_deg_to_course(heading_deg))
    n_pop = int(rng.integers(2, 5))
    corridor = rng.uniform(10.0, 16.0)
    threats = _radars(rng, m, 1.0, side - 1.0, [start[:2], goal[:2]], n_pop,
                      _flight_trigger(start, goal, PAPER_SPEED_KM_H),
                      within=lambda xy: _segment_distance(xy, start[:2], goal[:2]) <= corridor)
    return _scenario(name, f"wide net, {m} radars within {corridor:.0f} km of the line over "
                     f"{side:g} km, heading {heading_deg:g}",
                     side, start, goal, course, _limits(PAPER_SPEED_KM_H, PAPER_ROLL_DEG),
                     threats)


def _replace_description(sc: Scenario, description: str) -> Scenario:
    from dataclasses import replace

    return replace(sc, description=description, _net=None)


_BUILDERS = {"paper": _paper_net, "dense": _dense_net, "fast": _fast, "wide": _wide}


def layout_name(family: str, seed: int, k: int) -> str:
    return f"{family}-s{seed}-k{k:03d}"


def generate_one(family: str, seed: int, k: int) -> Scenario:
    """Layout ``k`` of ``family`` for ``seed``: its own random stream, (family, seed, k) only."""
    if family not in FAMILIES:
        raise LayoutError(f"unknown layout family {family!r}: expected one of "
                          f"{', '.join(FAMILIES)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise LayoutError(f"seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence(int(seed), spawn_key=(FAMILIES.index(family), int(k)))
    return _BUILDERS[family](np.random.default_rng(ss), layout_name(family, seed, k))


def generate(family: str, count: int, seed: int) -> list[Scenario]:
    """``count`` layouts of ``family`` (one of FAMILIES), deterministic for ``seed``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise LayoutError(f"count must be a non-negative integer, got {count!r}")
    if family not in FAMILIES:
        generate_one(family, seed, 0)  # raises the error naming the family
    return [generate_one(family, seed, k) for k in range(int(count))]


def scenario_to_dict(sc: Scenario) -> dict:
    """The scenario file's fields (docs/scenarios.md) for a generated Scenario."""
    if not isinstance(sc.rcs, EllipsoidRcs):
        raise LayoutError(f"{sc.name}: only an ellipsoid RCS is written, got {sc.rcs!r}")
    start = {"x_km": sc.start_km[0], "y_km": sc.start_km[1], "z_km": sc.start_km[2]}
    if sc.start_course_rad != _toward(sc.start_km, sc.goal_km):
        start["heading_deg"] = round(float(course_to_compass_deg(sc.start_course_rad)), 9)
    lim = sc.limits
    threats = []
    for t in sc.threats:
        d = {"id": t.id, "x_km": t.x_km, "y_km": t.y_km, "z_km": t.z_km, "c1": t.c1, "c2": t.c2}
        if t.popup:
            d["kind"] = "popup"
            trig = {}
            if t.trigger.at_time_s is not None:
                trig["at_time_s"] = t.trigger.at_time_s
            if t.trigger.within_range_km is not None:
                trig["within_range_km"] = t.trigger.within_range_km
            d["trigger"] = trig
        threats.append(d)
    fu = sc.fusion
    return {
        "name": sc.name,
        "description": sc.description,
        "origin": {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg,
                   "alt_m": sc.origin.alt_m},
        "region": {"x_km": list(sc.region.x_km), "y_km": list(sc.region.y_km),
                   "z_km": list(sc.region.z_km)},
        "start": start,
        "goal": {"x_km": sc.goal_km[0], "y_km": sc.goal_km[1], "z_km": sc.goal_km[2],
                 "radius_km": sc.goal_radius_km},
        "vehicle": {"speed_km_h": round(lim.speed_m_s * 3.6, 9),
                    "max_heading_change_deg": lim.max_heading_change_deg,
                    "max_pitch_deg": lim.max_pitch_deg, "max_roll_deg": lim.max_roll_deg},
        "rcs": {"model": "ellipsoid", "a_m": sc.rcs.a_m, "b_m": sc.rcs.b_m, "c_m": sc.rcs.c_m},
        "detection": {"scans": sc.scans,
                      "fusion": {"k0": "auto" if fu.k0 is None else fu.k0,
                                 "k0_factor": fu.factor, "k0_rounding": fu.rounding}},
        "threats": threats,
    }


def scenario_yaml(sc: Scenario, header: str = "") -> str:
    """A scenario file's text; ``header`` becomes comment lines at the top."""
    lines = "".join(f"# {h}\n" for h in header.splitlines())
    return lines + yaml.safe_dump(scenario_to_dict(sc), sort_keys=False,
                                  default_flow_style=None, width=100)


def write_layouts(out_dir: str | Path, scenarios, header: str = "") -> list[Path]:
    """Write each scenario to ``out_dir/<name>.yaml`` (the directory is created)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for sc in scenarios:
        p = out / f"{sc.name}.yaml"
        p.write_text(scenario_yaml(sc, header))
        paths.append(p)
    return paths
