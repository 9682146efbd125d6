"""Planning time of the improved A* per scenario: original plan and a pop-up replan.

Run: ``python benchmarks/bench_improved_astar.py [--runs 5] [--variant improved|paper]``.
Prints medians beside the paper's MATLAB times (Tables 5, 7, 9) and the product targets
(one core: original plan of scenario 3 < 100 ms, a pop-up replan < 50 ms), with the part of
each spent building the initial h (the lattice, once per threat picture). The replan is the
first pop-up's, from the vehicle's state on the original route's flown track (the turn from its
course there included), as ``fly_with_replanning`` asks it. Never asserts.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from stealth_onboard.physics.trajectory import sample_route
from stealth_onboard.planning.improved_astar import ImprovedAStar
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
PAPER_S = {"scenario1": (6.13, 7.96), "scenario2": (7.22, 10.37), "scenario3": (10.85, 18.48)}
TARGET_MS = (100.0, 50.0)  # original plan (scenario 3), pop-up replan


def peak(problem, wp) -> float:
    tr = sample_route(wp, problem.limits, 0.1, start_course_rad=problem.start_course_rad)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


def bench(name: str, variant: str, runs: int):
    sc = load_scenario(MISSIONS / f"{name}.yaml")
    pr = PlanningProblem.from_scenario(sc)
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
    return (med(plan_t), med(replan_t), med(plan_h), med(replan_h), r, pr, rr, popped)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--variant", default="improved", choices=("improved", "paper"))
    args = ap.parse_args()
    print(f"improved A* ({args.variant}), median of {args.runs} runs, one core; "
          f"targets: plan (scenario 3) < {TARGET_MS[0]:.0f} ms, replan < {TARGET_MS[1]:.0f} ms")
    print(f"{'scenario':10} {'plan ms':>8} {'(h ms)':>7} {'paper s':>8} {'replan ms':>10}"
          f" {'(h ms)':>7} {'paper s':>8} {'km':>7} {'P_h':>6} {'replan km':>10} {'P_h':>6}"
          " status")
    for name in ("scenario1", "scenario2", "scenario3"):
        tp, tr, hp, hr, r, pr, rr, popped = bench(name, args.variant, args.runs)
        paper = PAPER_S[name]
        print(f"{name:10} {tp * 1e3:8.1f} {hp * 1e3:7.1f} {paper[0]:8.2f} {tr * 1e3:10.1f}"
              f" {hr * 1e3:7.1f} {paper[1]:8.2f} {r.length_km:7.2f}"
              f" {peak(pr, r.waypoints_km):6.3f} {rr.length_km:10.2f}"
              f" {peak(popped, rr.waypoints_km):6.3f} {r.status.name}/{rr.status.name}")
    print("(h ms): of which building the initial h; P_h here: peak P_Net along the route "
          "against the picture it was planned for (compare's figures are the flown flights)")


if __name__ == "__main__":
    main()
