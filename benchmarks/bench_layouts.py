"""Planners on random threat layouts nobody tuned for (stealth_onboard/layouts.py families).

Run: python benchmarks/bench_layouts.py [--family paper|dense|fast|wide[,...]] [--layouts 6]
         [--seed 1] [--algorithms improved-astar,sas] [--reference] [--reference-s 60]
         [--deadline S] [--refine] [--reaction-s 0]
Each family's layouts come from ``layouts.generate(family, N, seed)`` (the same files
``stealth-onboard layouts`` writes; distributions in docs/scenarios.md). Every algorithm flies
every layout in the paper's two situations as compare's ``run_one`` flies them (original plan
on the known threats; replanning at each pop-up), optionally also wrapped in route refinement
(``--refine``). Printed per (family, algorithm, situation): success (goal reached, no eq. 3-5
breach), mean P_h, share with P_h < 0.5, median planning time per flight, ``cut``: flights
with a planner call that did not end EXACT (stopped by its limit, or none found), and
``fly-thru``: how many layouts the algorithm flies through the net (P_h > 0.5) although
another run of the same situation -- another algorithm, or with ``--reference`` the reference
search (planning/reference.py, stopped after ``--reference-s`` per call) -- flew a flyable
route (goal reached, no breach) below 0.5; those layouts are listed with who stayed below. It
prints, never asserts; planning times are wall time on a possibly busy machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from stealth_onboard.analysis.compare import run_one
from stealth_onboard.layouts import FAMILIES, generate
from stealth_onboard.physics import kernel
from stealth_onboard.planning.registry import ALGORITHMS, REFERENCE
from stealth_onboard.planning.termination import Deadline, Never

SITUATIONS = ("original", "replanning")
FLY_THROUGH = 0.5


def _families(text: str) -> list[str]:
    names = [f.strip() for f in text.split(",") if f.strip()]
    for f in names:
        if f not in FAMILIES:
            raise argparse.ArgumentTypeError(
                f"unknown family {f!r}: expected some of {', '.join(FAMILIES)}")
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", type=_families, default=["paper"],
                    help=f"comma-separated subset of {', '.join(FAMILIES)} (default paper)")
    ap.add_argument("--layouts", type=int, default=6, help="layouts per family (default 6)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--algorithms", default="improved-astar,sas")
    ap.add_argument("--reference", action="store_true",
                    help="also fly the reference search and count fly-through layouts")
    ap.add_argument("--reference-s", type=float, default=60.0,
                    help="the reference's time limit per planner call, s (default 60)")
    ap.add_argument("--deadline", type=float, default=None,
                    help="time limit per planner call of the algorithms, s (default none)")
    ap.add_argument("--refine", action="store_true",
                    help="also fly every algorithm wrapped in route refinement")
    ap.add_argument("--reaction-s", type=float, default=0.0)
    args = ap.parse_args()
    warm = kernel.warm_up()  # compiled (or loaded from numba's cache) before any timing
    print(f"kernel.warm_up(): {warm:.2f} s (backend {kernel.backend()}; not in the timings)")
    algorithms = [a for a in args.algorithms.split(",") if a]
    for a in algorithms:
        if a not in ALGORITHMS:
            ap.error(f"unknown algorithm {a!r}: expected some of {', '.join(ALGORITHMS)}")
    if args.layouts < 1:
        ap.error("--layouts must be at least 1")

    def term_for(algorithm: str):
        if algorithm == REFERENCE:
            return lambda: Deadline(args.reference_s)
        return (lambda: Deadline(args.deadline)) if args.deadline else Never

    runs = [(a, False) for a in algorithms]
    if args.refine:
        runs += [(a, True) for a in algorithms]
    if args.reference:
        runs.append((REFERENCE, False))
    for family in args.family:
        rows: dict[tuple, dict[str, tuple]] = {}  # (algorithm, refine, situation) -> per layout
        t_family = time.perf_counter()
        for sc in generate(family, args.layouts, args.seed):
            line = []
            for algorithm, refine in runs:
                for situation in SITUATIONS:
                    r = run_one(sc, situation, algorithm, termination=term_for(algorithm),
                                reaction_s=args.reaction_s, refine=refine)
                    ok = r.reached_goal and not r.violations
                    cut = any(not x.complete for x in r.outcome.results)
                    rows.setdefault((algorithm, refine, situation), {})[sc.name] = (
                        ok, r.p_h, r.runtime_s, cut)
                    line.append(f"{algorithm}{'+refine' if refine else ''} {situation[:4]} "
                                f"P_h {r.p_h:.3f}{'' if ok else ' FAIL'} {r.runtime_s:.1f}s")
            print(f"{sc.name}: {len(sc.threats)} radars, {sc.region.x_km[1]:g} km, "
                  f"{sc.limits.speed_m_s * 3.6:.0f} km/h r_min "
                  f"{sc.limits.min_turn_radius_km:.1f} km | " + "; ".join(line), flush=True)
        _print_family(family, args, rows)
        print(f"({time.perf_counter() - t_family:.0f} s for the family)\n", flush=True)


def _print_family(family: str, args, rows: dict) -> None:
    print(f"\n{family}: {args.layouts} layouts, seed {args.seed}, reaction "
          f"{args.reaction_s:g} s" + (f", reference limit {args.reference_s:g} s per call"
                                      if args.reference else ""))
    print(f"{'algorithm':24} {'situation':10} {'success':>7} {'mean P_h':>8} {'P_h<0.5':>7} "
          f"{'median s':>8} {'fly-thru':>8} {'cut':>4}")
    through: list[str] = []
    for (algorithm, refine, situation), per in rows.items():
        v = list(per.values())
        ok = [x[0] for x in v]
        p = np.array([x[1] for x in v])
        n_through = "-"
        # the other runs of this situation: another algorithm's flight, or the reference's
        others = {(a + ("+refine" if r else "")): o for (a, r, s), o in rows.items()
                  if s == situation and a != algorithm}
        if others and algorithm != REFERENCE:
            bad = []
            for b, (_, ph, _, _) in per.items():
                below = [f"{n} {o[b][1]:.3f}" for n, o in others.items()
                         if ph > FLY_THROUGH and o[b][0] and o[b][1] < FLY_THROUGH]
                if below:
                    bad.append(f"{b} P_h {ph:.3f}; below 0.5: {', '.join(below)}")
            n_through = str(len(bad))
            name = algorithm + ("+refine" if refine else "")
            through += [f"  {name} {situation}: {b}" for b in bad]
        print(f"{algorithm + ('+refine' if refine else ''):24} {situation:10} "
              f"{100 * np.mean(ok):6.0f}% {p.mean():8.3f} {100 * np.mean(p < 0.5):6.0f}% "
              f"{statistics.median(x[2] for x in v):8.2f} {n_through:>8} "
              f"{sum(x[3] for x in v):>4}")
    if through:
        print("flown through the net (P_h > 0.5) where another run (another algorithm, or "
              "the reference) flew a flyable route below 0.5:")
        print("\n".join(through))
    elif len({(a, r) for a, r, _ in rows}) > 1:
        print("no layout flown through the net where another run flew a flyable route "
              "below 0.5")


if __name__ == "__main__":
    main()
