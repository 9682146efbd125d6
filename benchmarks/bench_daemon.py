"""The daemon's cycle times and memory over a whole SITL replay of scenario 3.

Run: python benchmarks/bench_daemon.py [--speedup 10] [--scenario missions/scenario3.yaml]
     [--isolation process|thread]
Prints the planning time per cycle (p50 / p99 / max against the budget), the cycles over
budget, the planner process's restarts, and the peak RSS of the daemon process and of its
planner process (each process's own getrusage peak, from the daemon's session summary; with
``--isolation thread`` the planner is inside the daemon and there is no second process).
Figures depend on what else the machine runs: say how loaded it was when you quote them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from sim.replay import ReplayOptions, replay

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(REPO / "missions" / "scenario3.yaml"))
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--isolation", choices=("process", "thread"), default="process",
                    help="where the daemon runs its planner (planner.isolation)")
    args = ap.parse_args()
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    report = replay(args.scenario, ReplayOptions(speedup=args.speedup,
                                                 planner_isolation=args.isolation),
                    progress=lambda m: print(m, file=sys.stderr, flush=True))
    summary = json.loads((Path(report.workdir) / "daemon-summary.json").read_text())
    c = summary["cycle_ms"]
    print(f"replay of {report.scenario} at x{args.speedup:g}, planner in a {args.isolation}: "
          f"goal {'reached' if report.reached_goal else 'NOT reached'}, P_h {report.p_h:.3f}, "
          f"{summary['cycles']} cycles, {c['count']} plans")
    if load is not None:
        print(f"  load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
              f"({os.cpu_count()} CPUs)")
    if c["count"]:
        print(f"  planning per cycle: p50 {c['p50']:.1f} ms, p99 {c['p99']:.1f} ms, "
              f"max {c['max']:.1f} ms (budget {summary['budget_ms']:.0f} ms); "
              f"{summary['over_budget_cycles']} over budget")
    print(f"  uploads {summary['uploads_ok']} ok / {summary['uploads_failed']} failed; "
          f"reports {summary['reports_accepted']} accepted / {summary['reports_rejected']} "
          "rejected; planner restarts "
          f"{summary.get('planner_restarts', 0)}")
    child = summary.get("planner_peak_rss_mb")
    print(f"  peak RSS: daemon {summary['peak_rss_mb']} MiB, planner process "
          f"{'-' if child is None else f'{child} MiB'}")


if __name__ == "__main__":
    main()
