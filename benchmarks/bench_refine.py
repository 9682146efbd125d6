"""Route refinement (planning/refine.py): what it gains, and how fast, on the paper scenarios.

Run: python benchmarks/bench_refine.py [--algorithm improved-astar] [--deadlines-ms 20,35,70]
For each scenario this takes the problems the replanning flight meets (the original plan, then
each pop-up's takeover, as `compare` flies them) with the planner's route for each, and
refines that route to convergence and under each deadline. It prints the peak P_net and
J = cost + peak_rate x peak before and after, the time taken and the sweeps made.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from stealth_onboard.planning.refine import RefineParams, refine_route, route_figures
from stealth_onboard.planning.registry import ALGORITHMS, make_planner
from stealth_onboard.planning.termination import Deadline
from stealth_onboard.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


class _Recorder:
    """Wraps a planner and keeps every (problem, result) it produced."""

    def __init__(self, inner):
        self.inner, self.name, self.calls = inner, inner.name, []

    def plan(self, problem, termination=None):
        res = self.inner.plan(problem, termination)
        self.calls.append((problem, res))
        return res

    def replan(self, problem, termination=None):
        res = self.inner.replan(problem, termination)
        self.calls.append((problem, res))
        return res

    def reset(self):
        self.inner.reset()


def main() -> None:
    from stealth_onboard.analysis.flights import fly_with_replanning

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="*", default=[str(REPO / "missions" / f"scenario{i}.yaml")
                                                     for i in (1, 2, 3)])
    ap.add_argument("--algorithm", choices=ALGORITHMS, default="improved-astar")
    ap.add_argument("--deadlines-ms", default="20,35,70")
    args = ap.parse_args()
    deadlines = [float(v) for v in args.deadlines_ms.split(",") if v]
    params = RefineParams()
    print(f"{'scenario':10} {'call':>4} {'wp':>3} {'limit':>9} {'peak':>13} {'J':>17} "
          f"{'ms':>7} {'sweeps':>6}")
    for path in args.scenario:
        sc = load_scenario(path)
        rec = _Recorder(make_planner(args.algorithm))
        fly_with_replanning(sc, rec)
        for k, (problem, res) in enumerate(rec.calls):
            if not res.complete:
                continue
            wp = res.waypoints_km
            cost0, peak0 = route_figures(problem, wp)
            w = problem.weights.peak_rate  # the route trade-off refinement uses
            j0 = cost0 + w * peak0
            for limit in [None, *deadlines]:
                term = None if limit is None else Deadline(limit / 1000.0)
                t = time.perf_counter()
                _, st = refine_route(problem, wp, term, params)
                ms = (time.perf_counter() - t) * 1000.0
                j1 = st.cost_after + w * st.peak_after
                name = "converged" if limit is None else f"{limit:g} ms"
                print(f"{sc.name:10} {k:>4} {len(wp):>3} {name:>9} "
                      f"{st.peak_before:6.3f}->{st.peak_after:5.3f} {j0:8.2f}->{j1:7.2f} "
                      f"{ms:7.1f} {st.sweeps:>6}", flush=True)


if __name__ == "__main__":
    main()
