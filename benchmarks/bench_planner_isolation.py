"""How late the daemon's loop runs while the planner plans: in a thread or in its own process.

Run: python benchmarks/bench_planner_isolation.py [--scenario missions/scenario3.yaml]
     [--requests 20] [--budget-ms 200]
The daemon's main loop waits 20 ms for link traffic between its checks. Here a loop does the
same (sleep 20 ms, note how late it woke) while the configured planner (improved A* with
refinement) replans scenario 3 from successive starts, each request with the daemon's budget,
once with the planner in a thread of this process (``planner.isolation: thread``) and once in
a child process (``process``). Printed per isolation: the loop's lateness p50 / p99 / max (ms),
and the planning time per request. In a thread the planner holds the interpreter lock for
up to the switch interval (5 ms) at a time, and longer inside code that does not release it;
in a process it competes for a core only. Noisy on a loaded machine: say how loaded it was.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.planner_process import (
    ConfiguredPlanner,
    ProcessPlannerWorker,
    warm_up_kernel,
)
from stealth_onboard.daemon.planner_worker import PlannerWorker, PlanRequest
from stealth_onboard.scenario import load_scenario, problem_from_scenario

REPO = Path(__file__).resolve().parents[1]
TICK_S = 0.02


def run(worker, problems, budget_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Loop lateness (s) while ``worker`` plans each problem in turn; planning times (s)."""
    late, plans = [], []
    with worker as w:
        for i, p in enumerate(problems):
            w.submit(PlanRequest.of(p, cycle=i))
            end = time.monotonic() + 3.0 * budget_s
            out = None
            while out is None and time.monotonic() < end + 30.0:
                t = time.monotonic()
                time.sleep(TICK_S)
                late.append(time.monotonic() - t - TICK_S)
                out = w.poll()
            if out is not None:
                plans.append(out.elapsed_s)
            while time.monotonic() < end:  # the rest of the cycle: the loop alone
                t = time.monotonic()
                time.sleep(TICK_S)
                late.append(time.monotonic() - t - TICK_S)
    return np.array(late), np.array(plans)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(REPO / "missions" / "scenario3.yaml"))
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--budget-ms", type=float, default=200.0)
    args = ap.parse_args()
    cfg = load_config(REPO / "missions" / "daemon.example.yaml")
    sc = load_scenario(args.scenario)
    base = problem_from_scenario(sc, all_threats=True, weights=cfg.planner.weights)
    heading = base.goal_km - base.start_km
    step = heading / max(np.linalg.norm(heading), 1e-9) * 0.3  # 0.3 km on per request
    course = math.atan2(heading[1], heading[0])
    problems = [base.moved_to(base.start_km + i * step, base.start_course_rad if i == 0
                              else course) for i in range(args.requests)]
    budget_s = args.budget_ms / 1000.0
    factory = ConfiguredPlanner.of(cfg)
    warm_up_kernel()
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(f"{sc.name}: {args.requests} requests of {args.budget_ms:g} ms, loop tick "
          f"{TICK_S * 1000:.0f} ms" + (f"; load average {load[0]:.2f} ({os.cpu_count()} CPUs)"
                                        if load else ""))
    for name, worker in (
            ("thread", PlannerWorker(factory(), budget_s, deadline_fraction=0.7)),
            ("process", ProcessPlannerWorker(factory, budget_s, deadline_fraction=0.7))):
        late, plans = run(worker, problems, budget_s)
        ms = late * 1000.0
        print(f"  {name:7s}: loop late p50 {np.percentile(ms, 50):5.2f} ms, p99 "
              f"{np.percentile(ms, 99):6.2f} ms, max {ms.max():6.2f} ms over {ms.size} ticks; "
              f"planning p50 {np.percentile(plans, 50) * 1000:.0f} ms, max "
              f"{plans.max() * 1000:.0f} ms ({plans.size} answers)")


if __name__ == "__main__":
    main()
