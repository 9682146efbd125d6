"""P_h of the flown track over repeated SITL replays of the paper scenarios.

Run: python benchmarks/bench_replay_safety.py [--runs 4] [--speedup 4] [--busy N] [SCENARIO ...]
A replay runs the vehicle, the threat emitter and the daemon as processes on 127.0.0.1 with
the daemon's cycles on wall time, so where the vehicle is when a pop-up appears, and how far
it flies before the new mission takes effect, vary with the machine's load from run to run.
This prints each run's P_h (peak P_Net of the flown track, the issue's target is < 0.5), the
daemon's first decision, its uploads (by reason) and the flown peak after each pop-up, and a
summary per scenario. ``--busy N`` keeps N other processes spinning on the CPU meanwhile, to
show the figures on a loaded machine.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
from pathlib import Path

from sim.replay import ReplayOptions, replay

REPO = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def busy(n: int):
    """``n`` processes spinning on the CPU while the block runs."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="*", default=[str(REPO / "missions" / "scenario2.yaml"),
                                                     str(REPO / "missions" / "scenario3.yaml")])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--speedup", type=float, default=4.0)
    ap.add_argument("--busy", type=int, default=0, help="CPU-bound processes alongside")
    args = ap.parse_args()
    with busy(args.busy):
        run(args)


def run(args) -> None:
    for path in args.scenario:
        p_h = []
        for i in range(args.runs):
            d = replay(path, ReplayOptions(speedup=args.speedup)).to_dict()
            p_h.append(d["p_h"])
            pops = "; ".join(
                f"{p['id']} at {p['trigger_s']:.0f} s: "
                f"{(p['first_decision'] or {}).get('decision')}, uploads "
                f"[{', '.join(p['upload_reasons'])}], flown peak "
                f"{p['peak_p_net_before_next']:.3f}" for p in d["popups"])
            print(f"{d['scenario']} run {i + 1}: P_h {d['p_h']:.3f}, goal "
                  f"{'reached' if d['reached_goal'] else 'NOT reached'}, "
                  f"{d['uploads_ok']} uploads, cycle p99 {d['cycle_ms']['p99']:.0f} ms; {pops}",
                  flush=True)
        below = sum(v < 0.5 for v in p_h)
        print(f"{Path(path).stem} at x{args.speedup:g}, {args.busy} busy: P_h below 0.5 in "
              f"{below} of {len(p_h)} runs; median {statistics.median(p_h):.3f}, "
              f"max {max(p_h):.3f}", flush=True)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
