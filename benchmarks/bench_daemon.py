"""The daemon's cycle times and memory over a whole SITL replay of scenario 3.

Run: python benchmarks/bench_daemon.py [--speedup 10] [--scenario missions/scenario3.yaml]
Prints the planning time per cycle (p50 / p99 / max against the budget), the cycles over
budget, and the daemon process's peak RSS, from the daemon's own session summary.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim.replay import ReplayOptions, replay

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(REPO / "missions" / "scenario3.yaml"))
    ap.add_argument("--speedup", type=float, default=10.0)
    args = ap.parse_args()
    report = replay(args.scenario, ReplayOptions(speedup=args.speedup),
                    progress=lambda m: print(m, file=sys.stderr, flush=True))
    summary = json.loads((Path(report.workdir) / "daemon-summary.json").read_text())
    c = summary["cycle_ms"]
    print(f"replay of {report.scenario} at x{args.speedup:g}: goal "
          f"{'reached' if report.reached_goal else 'NOT reached'}, P_h {report.p_h:.3f}, "
          f"{summary['cycles']} cycles, {c['count']} plans")
    print(f"  planning per cycle: p50 {c['p50']:.1f} ms, p99 {c['p99']:.1f} ms, "
          f"max {c['max']:.1f} ms (budget {summary['budget_ms']:.0f} ms); "
          f"{summary['over_budget_cycles']} over budget")
    print(f"  uploads {summary['uploads_ok']} ok / {summary['uploads_failed']} failed; "
          f"reports {summary['reports_accepted']} accepted / {summary['reports_rejected']} "
          "rejected")
    print(f"  daemon peak RSS: {summary['peak_rss_mb']} MiB")


if __name__ == "__main__":
    main()
