"""P_h of the flown track over SITL replays of the paper scenarios, per seed, in lock-step and
in real time.

Run: python benchmarks/bench_replay_safety.py [--seeds 20 | --runs 20] [--noise-m 100]
                                              [--clock both] [--speedup 4] [--busy N]
                                              [--keep DIR] [SCENARIO ...]

Each seed is one replay (vehicle, threat emitter and daemon as processes on 127.0.0.1). The
seed drives every random choice of the replay: here the emitter's sensor noise (each radar
reported off its position by a fixed N(0, --noise-m) offset east and north), so the seeds give
a distribution of flights. In lock-step (``--clock lockstep``, the replay's default) one seed
flies the same on any machine and at any load; in real time (``--clock realtime``, the daemon's
cycles on wall time x --speedup) it also moves with the machine's load. This prints each
replay's P_h (the issue's target is < 0.5) with the daemon's first decision and uploads after
each pop-up, then per scenario and clock: min, median, max of P_h, how many were below 0.5,
and the daemon's cycle times (the largest per-replay p99 and the cycles over the 200 ms
budget, summed; wall time, so in lock-step they say only how busy the machine was).
``--busy N`` keeps N other processes spinning on the CPU meanwhile. ``--keep DIR`` keeps every
replay's logs and files (the daemon's decisions, the flown track) in DIR/SCENARIO-CLOCK-sSEED,
so a real-time flight that went wrong can be read afterwards: it will not fly the same again.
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
    """``n`` processes spinning on the CPU while the block runs (stopped by their PIDs)."""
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
    ap.add_argument("--seeds", "--runs", dest="seeds", type=int, default=4,
                    help="replays per scenario and clock (seeds --first-seed onwards)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--noise-m", type=float, default=100.0,
                    help="sensor noise of the threat reports, m (what the seed draws)")
    ap.add_argument("--clock", choices=("lockstep", "realtime", "both"), default="both")
    ap.add_argument("--speedup", type=float, default=4.0, help="real time: the speed-up")
    ap.add_argument("--busy", type=int, default=0, help="CPU-bound processes alongside")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="keep each replay's logs in DIR/SCENARIO-CLOCK-sSEED")
    args = ap.parse_args()
    with busy(args.busy):
        run(args)


def run(args) -> None:
    clocks = ("lockstep", "realtime") if args.clock == "both" else (args.clock,)
    table = []
    for path in args.scenario:
        for clock in clocks:
            p_h, p99, over = [], [], 0
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                keep = (None if args.keep is None
                        else args.keep / f"{Path(path).stem}-{clock}-s{seed}")
                d = replay(path, ReplayOptions(speedup=args.speedup, clock=clock, seed=seed,
                                               noise_m=args.noise_m, workdir=keep)).to_dict()
                p_h.append(d["p_h"])
                p99.append(d["wall"]["cycle_ms"]["p99"] or 0.0)
                over += d["wall"]["over_budget_cycles"] or 0
                pops = "; ".join(
                    f"{p['id']} at {p['trigger_s']:.0f} s: "
                    f"{(p['first_decision'] or {}).get('decision')}, uploads "
                    f"[{', '.join(p['upload_reasons'])}], flown peak "
                    f"{p['peak_p_net_before_next'] or 0.0:.3f}" for p in d["popups"])
                w = d["wall"]
                print(f"{d['scenario']} {clock} seed {seed}: P_h {d['p_h']:.3f}, goal "
                      f"{'reached' if d['reached_goal'] else 'NOT reached'}, "
                      f"{len(d['violations'])} violations, {d['uploads_ok']} uploads, cycle "
                      f"p99 {w['cycle_ms']['p99'] or 0:.0f} ms, {w['elapsed_s']:.0f} s wall; "
                      f"{pops}", flush=True)
            table.append((Path(path).stem, clock, p_h, max(p99), over))
    print(f"\nP_h per scenario over seeds {args.first_seed}..{args.first_seed + args.seeds - 1} "
          f"(sensor noise {args.noise_m:g} m; real time at x{args.speedup:g}; {args.busy} "
          f"busy processes)")
    print(f"{'scenario':<12}{'clock':<10}{'n':>3}{'min':>8}{'median':>8}{'max':>8}"
          f"{'< 0.5':>7}{'p99 ms':>8}{'over':>6}")
    for name, clock, p_h, p99, over in table:
        print(f"{name:<12}{clock:<10}{len(p_h):>3}{min(p_h):>8.3f}"
              f"{statistics.median(p_h):>8.3f}{max(p_h):>8.3f}"
              f"{sum(v < 0.5 for v in p_h):>7}{p99:>8.0f}{over:>6}", flush=True)
    print("p99 ms: the largest of the replays' cycle p99; over: cycles over the 200 ms budget, "
          "all replays", flush=True)


if __name__ == "__main__":
    main()
