"""Planning time of the improved A* per scenario: original plan and a pop-up replan.

Run: ``python benchmarks/bench_improved_astar.py [--runs 5] [--variant improved|paper]
[--seed 2026]``. Rows: the paper's three scenarios (beside its MATLAB times, Tables 5, 7, 9);
``dense40``, 40 radars (3 of them pop-ups) uniform over a 40 km square, the paper's airframe
(500 km/h, 45 deg bank); ``fast700``, the same net flown at 700 km/h with a 30 deg bank
(r_min 6.7 km). The 40-radar net is built here from ``--seed`` with the radar type, RCS and
detection of ``stealth_onboard.layouts`` (whose ``dense`` family has at most 40 radars per
40 km square). Prints medians (run it on one core: ``taskset -c 0``) of the original plan and
of the first pop-up's replan, from the vehicle's state on the original route's flown track
(the turn from its course there included) as ``fly_with_replanning`` asks it, with the part of
each spent building the initial h (the lattice, once per threat picture), the step the
planner used, and the targets (scenario 3: plan 40 ms, replan 20 ms; 40 radars: plan 200 ms,
replan 100 ms). The compiled kernels' warm-up (compiling them, or loading them from numba's
cache) is done and printed first, outside every timing. Never asserts.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

import numpy as np

from stealth_onboard import layouts
from stealth_onboard.physics import kernel
from stealth_onboard.physics.limits import VehicleLimits
from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.scenario import Scenario, Threat, Trigger, load_scenario, problem_from_scenario

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
PAPER_S = {"scenario1": (6.13, 7.96), "scenario2": (7.22, 10.37), "scenario3": (10.85, 18.48)}
TARGET_MS = {"scenario3": (40.0, 20.0), "dense40": (200.0, 100.0)}  # plan, pop-up replan


def dense40(seed: int, speed_km_h: float = 500.0, roll_deg: float = 45.0) -> Scenario:
    """40 radars uniform in [1, 39]^2 km (none within 2 km of start or goal), 3 of them
    pop-ups triggered at 20-60 % of the straight flight; start (2, 20), goal (38, 20), 2 km."""
    rng = np.random.default_rng(seed)
    start, goal = (2.0, 20.0, layouts.ALT_KM), (38.0, 20.0, layouts.ALT_KM)
    duration_s = math.dist(start[:2], goal[:2]) / (speed_km_h / 3600.0)
    popups = set(rng.choice(40, size=3, replace=False).tolist())
    threats = []
    while len(threats) < 40:
        xy = rng.uniform(1.0, 39.0, 2)
        if min(math.dist(xy, start[:2]), math.dist(xy, goal[:2])) < layouts.CLEAR_KM:
            continue
        i = len(threats)
        trig = (Trigger(at_time_s=float(rng.uniform(0.2, 0.6) * duration_s))
                if i in popups else None)
        threats.append(Threat(f"R{i}", float(xy[0]), float(xy[1]), 0.0, layouts.RADAR_C1,
                              layouts.RADAR_C2_M2, "popup" if trig else "known", trig))
    base = layouts.generate("dense", 1, seed)[0]  # the generator's frame, RCS and detection
    limits = VehicleLimits(speed_m_s=speed_km_h / 3.6, max_roll_deg=roll_deg)
    region = dataclasses.replace(base.region, x_km=(0.0, 40.0), y_km=(0.0, 40.0))
    return dataclasses.replace(base, name="dense40", region=region, start_km=start,
                               start_course_rad=0.0, goal_km=goal, limits=limits,
                               threats=tuple(threats), _net=None)


def peak(problem, wp) -> float:
    tr = sample_route(wp, problem.limits, 0.1, start_course_rad=problem.start_course_rad)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


def bench(sc: Scenario, variant: str, runs: int):
    pr = problem_from_scenario(sc)
    plan_t, replan_t, plan_h, replan_h = [], [], [], []
    for _ in range(runs):
        planner = ImprovedAStar(variant)
        t = time.perf_counter()
        r = planner.plan(pr)
        plan_t.append(time.perf_counter() - t)
        plan_h.append(r.stats.get("h_init_s", 0.0))
        # the vehicle's state at the first pop-up's trigger time along the original route
        track = sample_route(r.waypoints_km, pr.limits, 0.1, start_course_rad=pr.start_course_rad)
        trig = sc.trigger_times(track.t_s, track.xyz_km)
        first = float(np.min(trig[sc.popup_mask])) if sc.popup_mask.any() else np.inf
        i = int(np.searchsorted(track.t_s, min(first, track.t_s[-1])))
        i = min(i, len(track) - 1)
        active = trig <= track.t_s[i] + 1e-9  # known threats and the pop-ups triggered
        popped = pr.moved_to(track.xyz_km[i], float(track.course_rad[i]), t0_s=track.t_s[i],
                             active=active, picture_id=1)
        t = time.perf_counter()
        rr = planner.replan(popped)
        replan_t.append(time.perf_counter() - t)
        replan_h.append(rr.stats.get("h_init_s", 0.0))
    med = statistics.median
    return (med(plan_t), med(replan_t), med(plan_h), med(replan_h), r, pr, rr, popped,
            planner.step_km)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--variant", default="improved", choices=("improved", "paper"))
    ap.add_argument("--seed", type=int, default=2026, help="the 40-radar net's seed")
    args = ap.parse_args()
    warm = kernel.warm_up()  # the compiled kernels, loaded or compiled before any timing
    print(f"kernel.warm_up(): {warm:.2f} s (backend {kernel.backend()}; not in the timings)")
    rows = [(n, load_scenario(MISSIONS / f"{n}.yaml")) for n in PAPER_S]
    rows += [("dense40", dense40(args.seed)), ("fast700", dense40(args.seed, 700.0, 30.0))]
    print(f"improved A* ({args.variant}), median of {args.runs} runs (one core: taskset -c 0)")
    print(f"{'scenario':10} {'M':>3} {'step':>5} {'plan ms':>8} {'(h ms)':>7} {'target':>6}"
          f" {'replan ms':>10} {'(h ms)':>7} {'target':>6} {'paper s':>11} {'km':>6}"
          f" {'P_h':>6} {'replan km':>9} {'P_h':>6} status")
    for name, sc in rows:
        tp, tr, hp, hr, r, pr, rr, popped, step = bench(sc, args.variant, args.runs)
        paper = PAPER_S.get(name)
        target = TARGET_MS.get("dense40" if name == "fast700" else name)
        tgt = (f"{target[0]:6.0f}", f"{target[1]:6.0f}") if target else (f"{'-':>6}",) * 2
        pap = f"{paper[0]:5.2f}/{paper[1]:5.2f}" if paper else f"{'-':>11}"
        print(f"{name:10} {len(sc.threats):3d} {step:5.2f} {tp * 1e3:8.1f} {hp * 1e3:7.1f}"
              f" {tgt[0]} {tr * 1e3:10.1f} {hr * 1e3:7.1f} {tgt[1]} {pap} {r.length_km:6.1f}"
              f" {peak(pr, r.waypoints_km):6.3f} {rr.length_km:9.1f}"
              f" {peak(popped, rr.waypoints_km):6.3f} {r.status.name}/{rr.status.name}",
              flush=True)
    print("step: km, as the planner sized it; (h ms): of which building the initial h; "
          "targets in ms; paper s: MATLAB plan/replan; P_h here: peak P_Net along the route "
          "against the picture it was planned for (compare's figures are the flown flights); "
          "fast700: the dense40 net at 700 km/h, 30 deg bank")


if __name__ == "__main__":
    main()
