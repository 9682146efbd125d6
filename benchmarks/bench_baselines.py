"""Planning and replanning times of the two baselines (SAS, D*) beside the paper's MATLAB times.

    .venv/bin/python benchmarks/bench_baselines.py [--repeat 3] [--scenarios 1 2 3] [--midroute]

For each scenario: ``plan`` is the original plan (the threats known at t = 0); ``replan`` is the
paper's replanning situation, every pop-up active (``all_threats=True``), from the same start:
SAS searches anew, D* repairs its previous search (MODIFY-COST on the changed arcs, then
PROCESS-STATE until the start is settled). ``--midroute`` adds a replan from one third of the
way along the first route (D*'s repair is then also a move of the start). Times are the median
of ``--repeat`` runs (each D* run repeats its own plan first). Distance is the route's 3D
length; P_h the peak P_Net along the flown track (``sample_route`` every 0.1 km, banked in the
turns); ``P_h grid`` for D* the peak on its grid polyline at zero roll, what its cost model
sees; breaches are ``check_route`` violations (eq. 3-5 and region).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from stealth_onboard.physics.limits import check_route
from stealth_onboard.physics.trajectory import resample_polyline, sample_route
from stealth_onboard.planning.dstar import DStar
from stealth_onboard.planning.problem import PlanningProblem
from stealth_onboard.planning.sas import SparseAStar
from stealth_onboard.scenario import load_scenario, problem_from_scenario

ROOT = Path(__file__).resolve().parents[1]

# Tables 5, 7, 9: (distance km, P_h, run time s) per scenario, algorithm, situation
PAPER = {
    (1, "sas", "plan"): (32.21, 0.425, 8.94), (1, "sas", "replan"): (34.79, 0.437, 12.42),
    (2, "sas", "plan"): (36.68, 0.439, 11.49), (2, "sas", "replan"): (39.35, 0.466, 17.61),
    (3, "sas", "plan"): (37.98, 0.502, 26.69), (3, "sas", "replan"): (47.20, 0.539, 38.82),
    (1, "dstar", "plan"): (34.40, 0.439, 9.63), (1, "dstar", "replan"): (35.25, 0.449, 14.58),
    (2, "dstar", "plan"): (36.13, 0.464, 14.30), (2, "dstar", "replan"): (36.59, 0.503, 21.94),
    (3, "dstar", "plan"): (35.64, 0.574, 38.74), (3, "dstar", "replan"): (44.02, 0.671, 54.06),
}


def peak_p(problem: PlanningProblem, waypoints) -> float:
    tr = sample_route(waypoints, problem.limits, spacing_km=0.1,
                      start_course_rad=problem.start_course_rad)
    return float(problem.net.p_net(tr.xyz_km, tr.course_rad, tr.roll_rad, problem.active).max())


def peak_p_polyline(problem: PlanningProblem, waypoints) -> float:
    pts = resample_polyline(waypoints, 0.1)
    d = np.diff(pts, axis=0)
    course = np.arctan2(d[:, 1], d[:, 0])
    return float(problem.net.p_net(pts[:-1], course, 0.0, problem.active).max())


def point_along(waypoints, fraction: float):
    """The position and leg course ``fraction`` of the way along a polyline."""
    wp = np.asarray(waypoints, float)
    seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    s = fraction * seg.sum()
    i = int(np.searchsorted(np.cumsum(seg), s))
    i = min(i, len(seg) - 1)
    f = (s - seg[:i].sum()) / seg[i]
    p = wp[i] + f * (wp[i + 1] - wp[i])
    d = wp[i + 1] - wp[i]
    return p, float(np.arctan2(d[1], d[0]))


def timed(fn, repeat: int):
    times, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        times.append(time.perf_counter() - t0)
    return res, statistics.median(times)


def row(n, algo, situation, prob, res, seconds, extra=""):
    viol = check_route(res.waypoints_km, prob.limits, prob.region, prob.start_course_rad)
    kinds = sorted({v.kind for v in viol})
    paper = PAPER.get((n, algo, situation.split("@")[0]))
    ptxt = (f"{paper[2]:7.2f} {paper[0]:6.2f} {paper[1]:5.3f}" if paper and "@" not in
            situation else f"{'':7} {'':6} {'':5}")
    print(f"S{n} {algo:6} {situation:13} {res.status.value:11} {seconds:8.3f} {ptxt} | "
          f"{res.length_km:6.2f} {peak_p(prob, res.waypoints_km):5.3f} {extra:>6} "
          f"{len(viol):4d} {','.join(kinds) or '-':24} {res.stats.get('expansions', 0):7d}")
    sys.stdout.flush()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--scenarios", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--midroute", action="store_true")
    args = ap.parse_args(argv)
    print(f"{'':3} {'algo':6} {'situation':13} {'status':11} {'time s':>8} "
          f"{'paper s':>7} {'km':>6} {'P_h':>5} | {'km':>6} {'P_h':>5} {'Ph grid':>6} "
          f"{'brch':>4} {'breach kinds':24} {'expans':>7}")
    for n in args.scenarios:
        sc = load_scenario(ROOT / "missions" / f"scenario{n}.yaml")
        before = problem_from_scenario(sc)
        after = problem_from_scenario(sc, all_threats=True, picture_id=1)

        sas = SparseAStar()
        r, t = timed(lambda sas=sas, b=before: sas.plan(b), args.repeat)
        row(n, "sas", "plan", before, r, t)
        first_sas = r
        r, t = timed(lambda sas=sas, a=after: sas.replan(a), args.repeat)
        row(n, "sas", "replan", after, r, t)

        ds = DStar()
        r, t = timed(lambda ds=ds, b=before: ds.plan(b), args.repeat)
        row(n, "dstar", "plan", before, r, t, f"{peak_p_polyline(before, r.waypoints_km):.3f}")
        first_ds = r
        rep_times = []
        for _ in range(args.repeat):
            ds.plan(before)
            t0 = time.perf_counter()
            r = ds.replan(after)
            rep_times.append(time.perf_counter() - t0)
        row(n, "dstar", "replan", after, r, statistics.median(rep_times),
            f"{peak_p_polyline(after, r.waypoints_km):.3f}")
        print(f"{'':10} D* replan: {r.stats['arcs_changed']} arcs changed, "
              f"{r.stats['modify_cost_inserts']} MODIFY-COST inserts, pricing "
              f"{r.stats['pricing_s']:.3f} s, {r.stats['expansions']} PROCESS-STATE calls "
              f"(a fresh search: {DStar().plan(after).stats['expansions']})")

        if args.midroute:
            for algo, first in (("sas", first_sas), ("dstar", first_ds)):
                pos, crs = point_along(first.waypoints_km, 1 / 3)
                mid = after.moved_to(pos, crs)
                if algo == "sas":
                    r, t = timed(lambda m=mid: SparseAStar().replan(m), args.repeat)
                    row(n, algo, "replan@1/3", mid, r, t)
                else:
                    ds.plan(before)
                    t0 = time.perf_counter()
                    r = ds.replan(mid)
                    row(n, algo, "replan@1/3", mid, r, time.perf_counter() - t0,
                        f"{peak_p_polyline(mid, r.waypoints_km):.3f}")
    print("\npaper columns: Tables 5/7/9 (MATLAB 2017, Windows 10); ours: this machine, "
          "Python/numpy, one core")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
