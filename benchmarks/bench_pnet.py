"""P_Net evaluations per second (radar-point pairs) for 13 radars and 10^5 points, one core.

Run: python benchmarks/bench_pnet.py   (prints the figure; the target is >= 1e7 pairs/s)
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import EllipsoidRcs


def main(points: int = 100_000, radars: int = 13, repeats: int = 7) -> None:
    rng = np.random.default_rng(0)
    sites = tuple(RadarSite(f"T{i}", *rng.uniform(0, 25, 2), 0.0, 1.5, c2_for_r50(1.0, 20e3))
                  for i in range(radars))
    net = NettedRadar(sites, EllipsoidRcs(0.3172, 0.1784, 1.003), scans=3)
    pts = np.c_[rng.uniform(0, 25, (points, 2)), rng.uniform(0, 3, points)]
    course = rng.uniform(-np.pi, np.pi, points)
    roll = rng.uniform(-0.8, 0.8, points)
    active = np.ones(radars, dtype=bool)
    active[-3:] = rng.random(3) < 0.5  # some pop-ups off: K0 from the active count
    net.p_net(pts[:1000], course[:1000], roll[:1000], active)  # warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        net.p_net(pts, course, roll, active)
        times.append(time.perf_counter() - t0)
    best, median = min(times), float(np.median(times))
    pairs = points * radars
    print(f"P_net: {radars} radars x {points} points = {pairs:.2e} radar-point pairs")
    print(f"  median {median * 1e3:.1f} ms -> {pairs / median:.3e} pairs/s "
          f"(best {pairs / best:.3e}); target >= 1.0e+07 pairs/s on one core")
    t0 = time.perf_counter()
    net.detail(pts, course, roll, active)
    dt = time.perf_counter() - t0
    print(f"  detailed chain (every intermediate kept, as evaluate uses): {pairs / dt:.3e} pairs/s")


if __name__ == "__main__":
    main()
