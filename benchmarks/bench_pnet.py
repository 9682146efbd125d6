"""P_Net throughput (radar-point pairs per second) on one core: numpy path and compiled kernel.

Run: ``python benchmarks/bench_pnet.py [--points 100000] [--repeats 7]``.

Prints, for scenario 3's net (missions/scenario3.yaml: all 13 radars, its RCS, scans and
fusion rule) and for a 40-radar net over a 40 km region: the median pairs per second of
``NettedRadar.p_net`` with ``backend="numpy"`` and ``backend="numba"``, and the largest
relative difference between the two; then the cost of ``kernel.warm_up()`` in a fresh process
with an empty numba cache (compilation), in a fresh process with that cache filled (loading),
and called again in the same process. The target (>= 1e8 pairs/s compiled for scenario 3's
radars) is printed, never asserted. Timings on a shared machine are noisy: run it twice.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from stealth_onboard.physics import kernel
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1e8  # pairs/s, compiled, scenario 3's radars
_WARM_CHILD = ("import time; t = time.perf_counter(); "
               "from stealth_onboard.physics import kernel; t1 = time.perf_counter(); "
               "w = kernel.warm_up(); print('WARM', t1 - t, w)")


def one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity)"


def net_40(rcs, scans, fusion, seed: int = 0) -> NettedRadar:
    rng = np.random.default_rng(seed)
    sites = tuple(RadarSite(f"R{i}", *rng.uniform(0, 40, 2), 0.0, 2.0, c2_for_r50(1.0, 12e3))
                  for i in range(40))
    return NettedRadar(sites, rcs, scans, fusion)


def samples(region, n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    lo, hi = region
    pts = np.column_stack([rng.uniform(lo[k], hi[k], n) for k in range(3)])
    return pts, rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.8, 0.8, n)


def rate(net, pts, course, roll, backend: str, repeats: int) -> float:
    net.p_net(pts[:1000], course[:1000], roll[:1000], backend=backend)  # warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        net.p_net(pts, course, roll, backend=backend)
        times.append(time.perf_counter() - t0)
    return len(pts) * len(net) / statistics.median(times)


def max_rel(net, pts, course, roll) -> float:
    a = net.p_net(pts, course, roll, backend="numpy")
    b = net.p_net(pts, course, roll, backend="numba")
    return float(np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)))


def warm_up_costs() -> tuple[float, float, float, float]:
    """(import s, warm_up s) with an empty cache, then with that cache filled; both in fresh
    processes, pinned to this one's CPU."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", _WARM_CHILD], env=env, cwd=ROOT,
                               capture_output=True, text=True, check=True)
            line = [x for x in r.stdout.splitlines() if x.startswith("WARM ")][-1]
            out.extend(float(x) for x in line.split()[1:])
    return tuple(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print(f"P_Net throughput, one core ({one_core()}); numba "
          f"{'available' if kernel.available() else 'NOT importable'}")
    t0 = time.perf_counter()
    kernel.warm_up()
    print(f"warm_up() in this process: {time.perf_counter() - t0:.3f} s "
          f"(again: {kernel.warm_up() * 1e6:.0f} us)")
    sc = load_scenario(ROOT / "missions" / "scenario3.yaml")
    region = (sc.region.lo, sc.region.hi)
    nets = [("scenario 3 (13 radars)", sc.net, region),
            ("40 radars, 40 km", net_40(sc.net.rcs, sc.net.scans, sc.net.fusion),
             (np.array([0.0, 0.0, 0.0]), np.array([40.0, 40.0, 3.0])))]
    print(f"{'net':24} {'numpy pairs/s':>14} {'compiled':>10} {'x':>5} {'max rel diff':>13}")
    for name, net, reg in nets:
        pts, course, roll = samples(reg, args.points)
        r_np = rate(net, pts, course, roll, "numpy", args.repeats)
        r_nb = rate(net, pts, course, roll, "numba", args.repeats)
        print(f"{name:24} {r_np:14.3e} {r_nb:10.3e} {r_nb / r_np:5.1f} "
              f"{max_rel(net, pts, course, roll):13.2e}")
    print(f"target: >= {TARGET:.0e} pairs/s compiled for scenario 3's radars; compiled and "
          "numpy equal to 1e-12 relative (medians; a shared machine is noisy)")
    imp0, w0, imp1, w1 = warm_up_costs()
    print(f"warm_up() in a fresh process: empty numba cache {w0:.2f} s (compiling), cache "
          f"filled {w1:.2f} s (loading); import of the kernel module {imp0:.2f} / {imp1:.2f} s")


if __name__ == "__main__":
    main()
