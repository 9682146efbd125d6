"""Route evaluation: per-point detection figures (eq. 1-12) and a summary.

Three entry points, from the rawest input to the most derived:

- :func:`evaluate_points` -- points with (optionally) heading and roll given, each one evaluated
  as it is: what ``stealth-onboard evaluate`` does with a route CSV.
- :func:`evaluate_track` -- a sampled :class:`~stealth_onboard.physics.trajectory.Track`
  (a planned route's flown geometry, or the concatenation of a flown prefix and a replanned rest).
- :func:`evaluate_route` -- waypoints: samples the track flown along them every 0.1 km first.

P_h is the peak P_Net over the evaluated points (the paper's P_h, Tables 5, 7, 9).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics.detection import HIGH_DETECTION  # P_c: a high-detection state above it
from ..physics.kinematics import G_M_S2, compass_deg_to_course, course_to_compass_deg, wrap_pi
from ..physics.limits import Violation, check_track
from ..physics.trajectory import Track, sample_route
from ..scenario import Scenario
from ..validation import FieldError


@dataclass
class Evaluation:
    """Everything computed for a set of points; :meth:`to_dict` is the ``--json`` object."""

    scenario: Scenario
    xyz_km: np.ndarray
    t_s: np.ndarray
    course_rad: np.ndarray
    pitch_rad: np.ndarray
    roll_rad: np.ndarray
    active: np.ndarray  # (P, M)
    range_km: np.ndarray  # (P, M)
    aspect_rad: np.ndarray
    rcs_m2: np.ndarray
    p_t: np.ndarray
    p_d: np.ndarray
    k0: np.ndarray  # (P,)
    p_net: np.ndarray  # (P,)
    trigger_s: np.ndarray  # (M,)
    distance_km: float
    violations: list[Violation]

    @property
    def p_h(self) -> float:
        return float(self.p_net.max()) if len(self.p_net) else 0.0

    @property
    def mean_p_net(self) -> float:
        return float(self.p_net.mean()) if len(self.p_net) else 0.0

    @property
    def time_above_high_s(self) -> float:
        """Time spent with P_Net > P_c (``HIGH_DETECTION``): each point stands for half of
        each interval beside it."""
        if len(self.t_s) < 2:
            return 0.0
        dt = np.diff(self.t_s)
        weight = np.concatenate([[0.0], dt / 2]) + np.concatenate([dt / 2, [0.0]])
        return float(weight[self.p_net > HIGH_DETECTION].sum())

    def summary(self) -> dict:
        return {"distance_km": self.distance_km, "p_h": self.p_h, "mean_p_net": self.mean_p_net,
                "time_above_0_4_s": self.time_above_high_s,
                "violations": [v.to_dict() for v in self.violations]}

    def to_dict(self, points: bool = True) -> dict:
        sc = self.scenario
        radars = [{"id": t.id, "x_km": t.x_km, "y_km": t.y_km, "z_km": t.z_km, "c1": t.c1,
                   "c2": t.c2, "kind": t.kind,
                   "active_from_s": None if math.isinf(self.trigger_s[j])
                   else float(self.trigger_s[j])}
                  for j, t in enumerate(sc.threats)]
        out = {"scenario": sc.name, "rcs": sc.rcs.describe(), "scans": sc.scans,
               "fusion": sc.fusion.describe(), "speed_m_s": sc.limits.speed_m_s,
               "radars": radars}
        if points:
            ids = [t.id for t in sc.threats]
            heading = course_to_compass_deg(self.course_rad)
            out["points"] = [
                {"x_km": float(p[0]), "y_km": float(p[1]), "z_km": float(p[2]),
                 "t_s": float(self.t_s[i]), "heading_deg": float(heading[i]),
                 "pitch_deg": float(np.rad2deg(self.pitch_rad[i])),
                 "roll_deg": float(np.rad2deg(self.roll_rad[i])), "k0": int(self.k0[i]),
                 "p_net": float(self.p_net[i]),
                 "radars": [{"id": ids[j], "active": bool(self.active[i, j]),
                             "range_km": float(self.range_km[i, j]),
                             "aspect_deg": float(np.rad2deg(self.aspect_rad[i, j])),
                             "rcs_m2": float(self.rcs_m2[i, j]), "p_t": float(self.p_t[i, j]),
                             "p_d": float(self.p_d[i, j])} for j in range(len(ids))]}
                for i, p in enumerate(self.xyz_km)]
        out["summary"] = self.summary()
        return out


def _evaluate(scenario: Scenario, xyz, t, course, pitch, roll, all_threats: bool,
              distance_km: float, violations: list[Violation]) -> Evaluation:
    trig = (np.zeros(len(scenario.threats)) if all_threats
            else scenario.trigger_times(t, xyz))
    active = t[:, None] >= trig[None, :]
    d = scenario.net.detail(xyz, course, roll, active)
    return Evaluation(scenario, xyz, t, course, pitch, roll, active, d.range_km, d.aspect_rad,
                      d.rcs_m2, d.p_t, d.p_d, d.k0, d.p_net, trig, distance_km, violations)


def derived_attitude(xyz_km, speed_m_s: float, g: float = G_M_S2):
    """Course, pitch and roll at each point of a polyline, from its geometry and the speed.

    Course and pitch are those of the segment leaving each point (the last point keeps the
    incoming segment's). Roll is eq. 2 with the normal acceleration of the turn at the point:
    the course change there over the mean of the two segment lengths at speed v gives the turn
    rate phi', u = v phi' (eq. 1), roll = atan(u / g); positive for a right (clockwise) turn.
    """
    p = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
    n = len(p)
    if n < 2:
        z = np.zeros(n)
        return z, z, z
    d = np.diff(p, axis=0)
    horiz = np.hypot(d[:, 0], d[:, 1])
    seg_course = np.arctan2(d[:, 1], d[:, 0])
    seg_pitch = np.arctan2(d[:, 2], horiz)
    course = np.concatenate([seg_course, seg_course[-1:]])
    pitch = np.concatenate([seg_pitch, seg_pitch[-1:]])
    roll = np.zeros(n)
    if n > 2:
        dpsi = wrap_pi(seg_course[1:] - seg_course[:-1])
        mean_len_m = (horiz[1:] + horiz[:-1]) / 2.0 * 1000.0
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(mean_len_m > 0, speed_m_s**2 * dpsi / mean_len_m, 0.0)
        roll[1:-1] = -np.arctan(u / g)
    return course, pitch, roll


def evaluate_points(scenario: Scenario, xyz_km, heading_deg=None, roll_deg=None,
                    all_threats: bool = False, t0_s: float = 0.0, t_s=None) -> Evaluation:
    """Evaluate each point as given (a route CSV's rows, or a flown track's).

    Timed by ``t_s`` when given (a flown track's own times), else along the points at the
    scenario speed from ``t0_s``. ``heading_deg`` (compass) and ``roll_deg`` are used as they
    are when given; missing ones are derived by :func:`derived_attitude`. Limits are checked
    point to point (eq. 3-5, region): every breach is a violation in the result, none an error.
    """
    xyz = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
    course, pitch, roll = derived_attitude(xyz, scenario.limits.speed_m_s,
                                           scenario.limits.g_m_s2)
    if heading_deg is not None:
        course = compass_deg_to_course(np.asarray(heading_deg, dtype=float))
    if roll_deg is not None:
        roll = np.deg2rad(np.asarray(roll_deg, dtype=float))
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    t = (t0_s + s * 1000.0 / scenario.limits.speed_m_s if t_s is None
         else np.asarray(t_s, dtype=float).reshape(-1))
    violations = check_track(xyz, roll, scenario.limits, scenario.region)
    return _evaluate(scenario, xyz, t, course, pitch, roll, all_threats, float(s[-1]),
                     violations)


def evaluate_track(scenario: Scenario, track: Track, all_threats: bool = False,
                   extra_violations: list[Violation] | None = None) -> Evaluation:
    """Evaluate a sampled track with its own times and attitude."""
    violations = list(extra_violations or []) + check_track(
        track.xyz_km, track.roll_rad, scenario.limits, scenario.region)
    return _evaluate(scenario, track.xyz_km, track.t_s, track.course_rad, track.pitch_rad,
                     track.roll_rad, all_threats, track.length_km, violations)


def evaluate_route(scenario: Scenario, waypoints_km, all_threats: bool = False,
                   spacing_km: float = 0.1, t0_s: float = 0.0,
                   start_course_rad: float | None = None) -> Evaluation:
    """Evaluate the track flown along waypoints, sampled every ``spacing_km`` at most.

    Breaches of eq. 3-5 are those of the waypoint route (:func:`limits.check_route`, with turn
    flyability, and the first turn from ``start_course_rad`` when given) plus any of the sampled
    track (roll, region). The track starts with the turn from ``start_course_rad``.
    """
    from ..physics.limits import check_route

    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    track = sample_route(wp, scenario.limits, spacing_km=spacing_km, t0_s=t0_s,
                         start_course_rad=start_course_rad)
    route_v = check_route(wp, scenario.limits, None, start_course_rad=start_course_rad)
    return evaluate_track(scenario, track, all_threats, route_v)


ROUTE_COLUMNS = ("x_km", "y_km", "z_km")
OPTIONAL_COLUMNS = ("heading_deg", "roll_deg", "t_s")
FLOWN_OUTPUT_COLUMNS = ("active_radars", "p_net")
"""Columns of a replay's ``flown-track.csv`` that are figures computed from the others:
accepted and not read (evaluate computes them again)."""


def read_route_csv(path: str | Path):
    """Read a route CSV (``x_km,y_km,z_km``, optionally ``heading_deg,roll_deg``).

    Returns (xyz (N, 3), heading_deg or None, roll_deg or None). Errors name file, line, column.
    """
    xyz, heading, roll, _ = read_track_csv(path)
    return xyz, heading, roll


def read_track_csv(path: str | Path):
    """Read a route CSV or a replay's flown track (``flown-track.csv``: ``t_s,x_km,y_km,z_km,
    heading_deg,roll_deg,active_radars,p_net``).

    Returns (xyz (N, 3), heading_deg, roll_deg, t_s), each of the last three None when its
    column is absent; ``t_s`` must not decrease. ``active_radars`` and ``p_net`` are accepted
    and ignored. Errors name file, line, column.
    """
    path = Path(path)
    known = ROUTE_COLUMNS + OPTIONAL_COLUMNS + FLOWN_OUTPUT_COLUMNS
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in (reader.fieldnames or [])]
            reader.fieldnames = header
            missing = [c for c in ROUTE_COLUMNS if c not in header]
            if missing:
                raise FieldError(str(path), "header", f"columns {', '.join(ROUTE_COLUMNS)}",
                                 detail=f"missing {', '.join(missing)}")
            unknown = [c for c in header if c not in known]
            if unknown:
                raise FieldError(str(path), "header",
                                 f"only {', '.join(known)} (a route CSV or a replay's "
                                 "flown-track.csv)", got=unknown[0])
            cols = [c for c in ROUTE_COLUMNS + OPTIONAL_COLUMNS if c in header]
            rows = []
            for line_no, row in enumerate(reader, start=2):
                vals = []
                for c in cols:
                    text = (row.get(c) or "").strip()
                    try:
                        v = float(text)
                    except ValueError:
                        raise FieldError(str(path), f"line {line_no}, column {c}", "a number",
                                         got=text) from None
                    if not math.isfinite(v):
                        raise FieldError(str(path), f"line {line_no}, column {c}",
                                         "a finite number", got=text)
                    vals.append(v)
                if "t_s" in cols and rows and vals[cols.index("t_s")] < rows[-1][
                        cols.index("t_s")]:
                    raise FieldError(str(path), f"line {line_no}, column t_s",
                                     "a time no earlier than the line before",
                                     got=row.get("t_s"))
                rows.append(vals)
    except OSError as exc:
        raise FieldError(str(path), "", "a readable route CSV", detail=exc.strerror) from exc
    if not rows:
        raise FieldError(str(path), "rows", "at least one point")
    data = np.array(rows, dtype=float)
    get = {c: data[:, i] for i, c in enumerate(cols)}
    xyz = np.column_stack([get[c] for c in ROUTE_COLUMNS])
    return xyz, get.get("heading_deg"), get.get("roll_deg"), get.get("t_s")


def write_route_csv(path: str | Path, xyz_km, course_rad=None, roll_rad=None) -> None:
    """Write a route CSV that :func:`read_route_csv` (and ``evaluate``) reads back."""
    xyz = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_route_rows(tmp, xyz, course_rad, roll_rad)
        tmp.replace(path)
    except BaseException:  # no half-written file left behind, whatever stopped the write
        tmp.unlink(missing_ok=True)
        raise


def _write_route_rows(tmp: Path, xyz, course_rad, roll_rad) -> None:
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        header = list(ROUTE_COLUMNS)
        if course_rad is not None:
            header.append("heading_deg")
        if roll_rad is not None:
            header.append("roll_deg")
        w.writerow(header)
        heading = None if course_rad is None else course_to_compass_deg(course_rad)
        for i, p in enumerate(xyz):
            row = [f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}"]
            if heading is not None:
                row.append(f"{heading[i]:.6f}")
            if roll_rad is not None:
                row.append(f"{np.rad2deg(roll_rad[i]):.6f}")
            w.writerow(row)
