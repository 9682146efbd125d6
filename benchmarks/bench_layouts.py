"""Planners on random threat layouts nobody tuned for, with and without route refinement.

Run: python benchmarks/bench_layouts.py [--layouts 20] [--seed 12345]
         [--algorithms improved-astar,sas] [--reaction-s 0]
Each layout takes scenario 2's frame (region, start, course, goal, vehicle, RCS, radar type)
and puts 4-13 radars uniformly in [3, 23]^2 km (none within 2 km of the start or the goal), a
quarter of them pop-ups with time triggers in 30-110 s. Every algorithm flies every layout in
the paper's two situations (compare's ``run_one``), as it is and wrapped in route refinement
(planning/refine.py). Printed per (algorithm, refinement, situation): success (goal reached,
no eq. 3-5 breach), mean P_h, share with P_h < 0.5, median planning time per flight.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from pathlib import Path

import numpy as np

from stealth_onboard.compare import run_one
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.scenario import Threat, Trigger, load_scenario

REPO = Path(__file__).resolve().parents[1]


def layouts(n: int, seed: int):
    base = load_scenario(REPO / "missions" / "scenario2.yaml")
    c1, c2 = base.threats[0].c1, base.threats[0].c2
    rng = np.random.default_rng(seed)
    start, goal = np.array(base.start_km[:2]), np.array(base.goal_km[:2])
    for k in range(n):
        m = int(rng.integers(4, 14))
        threats = []
        while len(threats) < m:
            xy = rng.uniform(3.0, 23.0, 2)
            if min(np.hypot(*(xy - start)), np.hypot(*(xy - goal))) < 2.0:
                continue
            i = len(threats)
            popup = rng.random() < 0.25
            trig = Trigger(at_time_s=float(rng.uniform(30.0, 110.0))) if popup else None
            threats.append(Threat(f"R{i}", float(xy[0]), float(xy[1]), 0.0, c1, c2,
                                  "popup" if popup else "known", trig))
        yield dataclasses.replace(base, name=f"layout{seed}-{k}", threats=tuple(threats),
                                  _net=None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--algorithms", default="improved-astar,sas")
    ap.add_argument("--reaction-s", type=float, default=0.0)
    args = ap.parse_args()
    algorithms = [a for a in args.algorithms.split(",") if a]
    for a in algorithms:
        if a not in ALGORITHMS:
            ap.error(f"unknown algorithm {a!r}: expected some of {', '.join(ALGORITHMS)}")
    rows: dict[tuple, list] = {}
    for sc in layouts(args.layouts, args.seed):
        for algorithm in algorithms:
            for refine in (False, True):
                for situation in ("original", "replanning"):
                    r = run_one(sc, situation, algorithm, reaction_s=args.reaction_s,
                                refine=refine)
                    ok = r.reached_goal and not r.violations
                    rows.setdefault((algorithm, refine, situation), []).append(
                        (ok, r.p_h, r.runtime_s))
        print(f"{sc.name}: {len(sc.threats)} radars done", flush=True)
    print(f"\n{args.layouts} layouts, seed {args.seed}, reaction {args.reaction_s:g} s")
    print(f"{'algorithm':16} {'refined':7} {'situation':10} {'success':>7} {'mean P_h':>8} "
          f"{'P_h<0.5':>7} {'median s':>8}")
    for (algorithm, refine, situation), v in rows.items():
        ok = [x[0] for x in v]
        p = [x[1] for x in v]
        print(f"{algorithm:16} {'yes' if refine else 'no':7} {situation:10} "
              f"{100 * np.mean(ok):6.0f}% {np.mean(p):8.3f} "
              f"{100 * np.mean(np.asarray(p) < 0.5):6.0f}% "
              f"{statistics.median(x[2] for x in v):8.2f}")


if __name__ == "__main__":
    main()
