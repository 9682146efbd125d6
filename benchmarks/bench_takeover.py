"""From the vehicle's state when a pop-up is reported in a replay, is there a flyable route
below P_h 0.5? Plans with the reference (planning/reference.py, exhaustive on its lattice),
the improved A* with a large budget and SAS from that state, and judges each on the flown
track: the replay's track up to the report, then the route as flown (``sample_route``),
against the scenario's true radars (analysis/evaluate: pop-ups on at their triggers; and
every threat on from the start).

Run: python benchmarks/bench_takeover.py WORKDIR [--scenario missions/scenario2.yaml]
         [--seed 2] [--noise-m 100] [--at 60] [--planners reference,improved-astar,sas]

WORKDIR is a replay's ``--workdir`` (its flown-track.csv and daemon.yaml). Each planner plans
twice: on the daemon's picture (the radars known at ``--at``, each off its true position by
the emitter's seeded noise, as the daemon heard them) and on the true positions. Prints one
line per (planner, picture); planning times are wall time and move with the machine's load.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.threats import ThreatEmitter
from stealth_onboard.analysis.evaluate import evaluate_track
from stealth_onboard.analysis.flights import _append, _cut_at
from stealth_onboard.daemon.config import load_config
from stealth_onboard.physics.kinematics import wrap_pi
from stealth_onboard.physics.limits import check_route
from stealth_onboard.physics.trajectory import Track, sample_route
from stealth_onboard.planning.cost import route_peak_p_net
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.planning.termination import AnyOf, Deadline, ExpansionCap
from stealth_onboard.scenario import load_scenario

BUDGETS = {"improved-astar": 20_000, "improved-astar-paper": 20_000, "sas": 2_000_000}
"""Counted expansions per plan: 100 times the campaign's (campaign/tasks.py DEFAULT_BUDGETS)
for the improved A*, 40 times for SAS; the reference gets its lattice's size."""


def flown_track(path: Path) -> Track:
    """A replay's flown-track.csv as a Track (course from the compass heading)."""
    a = np.genfromtxt(path, delimiter=",", names=True)
    xyz = np.column_stack([a["x_km"], a["y_km"], a["z_km"]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
    d = np.diff(xyz, axis=0)
    pitch = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    course = wrap_pi(np.unwrap(np.radians(90.0 - a["heading_deg"])))
    return Track(xyz, s, a["t_s"], course, np.append(pitch, pitch[-1]),
                 np.radians(a["roll_deg"]), np.zeros(len(xyz), dtype=int))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workdir", type=Path)
    ap.add_argument("--scenario", default="missions/scenario2.yaml")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--noise-m", type=float, default=100.0)
    ap.add_argument("--at", type=float, default=60.0, help="the report's time, vehicle s")
    ap.add_argument("--planners", default="reference,improved-astar,sas")
    args = ap.parse_args()
    names = args.planners.split(",")
    unknown = [n for n in names if n != "reference" and n not in BUDGETS]
    if unknown:
        ap.error(f"--planners: unknown {', '.join(unknown)} (reference, {', '.join(BUDGETS)})")
    for f in (args.workdir / "daemon.yaml", args.workdir / "flown-track.csv"):
        if not f.is_file():
            ap.error(f"{f}: no such file (WORKDIR is a finished replay's --workdir)")
    try:
        sc = load_scenario(args.scenario)
        weights = load_config(args.workdir / "daemon.yaml").planner.weights
    except (OSError, ValueError) as exc:
        ap.error(str(exc))
    off = ThreatEmitter(sc, position_noise_m=args.noise_m, seed=args.seed)._offset_km
    heard = replace(sc, threats=tuple(replace(t, x_km=t.x_km + off[i, 0],
                                              y_km=t.y_km + off[i, 1])
                                      for i, t in enumerate(sc.threats)), _net=None)
    flown = flown_track(args.workdir / "flown-track.csv")
    print(f"replay: flown P_h {evaluate_track(sc, flown).p_h:.3f}")
    prefix = _cut_at(flown, args.at)
    here, course = prefix.xyz_km[-1], float(prefix.course_rad[-1])
    trig = sc.trigger_times(flown.t_s, flown.xyz_km)
    known = trig <= args.at
    print(f"state at t = {args.at:g} s: {np.round(here, 3).tolist()} km, course "
          f"{math.degrees(course):.1f} deg; radars known: "
          f"{', '.join(t.id for t, k in zip(sc.threats, known, strict=True) if k)}")

    def problem(s):
        return PlanningProblem(here, course, np.asarray(sc.goal_km), sc.limits, sc.region,
                               s.net, known, weights=weights, goal_radius_km=sc.goal_radius_km,
                               t0_s=args.at)

    for picture, s in (("heard", heard), ("true", sc)):
        for name in names:
            planner = make_planner(name)
            cap = (planner.lattice_states(sc.limits, sc.region, float(sc.goal_km[2]))
                   if name == "reference" else BUDGETS[name])
            t0 = time.perf_counter()  # wall: reported only
            res = planner.plan(problem(s), AnyOf(ExpansionCap(cap), Deadline(1800.0)))
            secs = time.perf_counter() - t0
            wp = np.asarray(res.waypoints_km, dtype=float)
            track = _append(prefix, sample_route(wp, sc.limits, spacing_km=0.1, t0_s=args.at,
                                                 start_course_rad=course), 0)
            ev = evaluate_track(sc, track)
            after = track.t_s >= args.at
            print(json.dumps({
                "planner": name, "picture": picture, "status": res.status.value,
                "wall_s": round(secs, 1), "route_km": round(float(track.s_km[-1]), 2),
                "planned_peak_heard": round(route_peak_p_net(problem(heard), wp, 10.0), 3),
                "flown_p_h": round(ev.p_h, 3),
                "flown_peak_after": round(float(ev.p_net[after].max()), 3),
                "p_h_every_threat": round(evaluate_track(sc, track, all_threats=True).p_h, 3),
                "violations": len(check_route(wp, sc.limits, sc.region,
                                              start_course_rad=course)),
                "at_goal": bool(np.linalg.norm(wp[-1] - sc.goal_km) <= sc.goal_radius_km + 1e-9),
                "waypoints_km": np.round(wp, 2).tolist()}), flush=True)


if __name__ == "__main__":
    main()
