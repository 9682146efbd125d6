"""The campaign's summary: per algorithm x situation x family, and the gap to the reference.

Pure functions of the rows (dicts with the store's columns). Per group:

- ``success``: share of rows that reached the goal with no limit breach (an error row is a
  failure; the denominator is every row of the group);
- P_h median, 90th percentile and share below 0.5, planning time (``runtime_s``) median and
  99th percentile: over the rows that flew (status ok or deadline), numpy's linear
  percentiles;
- how many rows ended past the stall-guard deadline and how many raised.

With reference rows (algorithm ``reference``), each planner row is paired with the
reference's of the same layout bytes, situation and seed when the reference flew a
successful route. ``dp = P_h - P_h(reference)``, ``ratio = distance / distance(reference)``:
``matched`` dp <= TOLERANCE at ratio <= 1 + LENGTH_SLACK (no worse: at most the tolerance
above at no more than 5 % more length), ``longer`` dp <= TOLERANCE at a longer route,
``behind`` dp > TOLERANCE, ``failed`` the planner's flight did not succeed; the gap figures are
dp's median, 90th percentile and maximum over the pairs where both succeeded. A layout is
flown through the net when the planner's P_h > FLY_THROUGH although the reference's is
below it (as benchmarks/bench_layouts.py counts).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from ..planning.registry import REFERENCE

FLY_THROUGH = 0.5
LENGTH_SLACK = 0.05
TOLERANCE = 0.01  # the reference's peak quantum: P_h closer than this counts as equal


def _pct(values, q: float) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def _share(flags) -> float | None:
    flags = list(flags)
    return float(np.mean(flags)) if flags else None


def group_summary(rows: list[dict]) -> list[dict]:
    """One dict per (algorithm, situation, family), sorted by those."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["algorithm"], r["situation"], r.get("family") or "?")].append(r)
    out = []
    for (alg, sit, fam), rs in sorted(groups.items()):
        flown = [r for r in rs if r["status"] in ("ok", "deadline")]
        ph = [r["p_h"] for r in flown]
        t = [r["runtime_s"] for r in flown]
        out.append({
            "algorithm": alg, "situation": sit, "family": fam, "n": len(rs),
            "success": _share(bool(r.get("success")) for r in rs),
            "p_h_median": _pct(ph, 50), "p_h_p90": _pct(ph, 90),
            "p_h_below_0_5": _share(p < FLY_THROUGH for p in ph if p is not None),
            "plan_s_median": _pct(t, 50), "plan_s_p99": _pct(t, 99),
            "n_deadline": sum(r["status"] == "deadline" for r in rs),
            "n_error": sum(r["status"] == "error" for r in rs),
        })
    return out


def reference_summary(rows: list[dict]) -> dict:
    """``{"gaps": [...per algorithm x situation], "fly_through": [...layouts]}`` (module
    docstring); empty lists without reference rows."""
    ref = {(r["layout_sha256"], r["situation"], r["seed"]): r for r in rows
           if r["algorithm"] == REFERENCE and r["status"] != "error"}
    per: dict[tuple, dict] = {}
    through = []
    for r in rows:
        if r["algorithm"] == REFERENCE:
            continue
        g = per.setdefault((r["algorithm"], r["situation"]), {
            "algorithm": r["algorithm"], "situation": r["situation"], "pairs": 0,
            "matched": 0, "longer": 0, "behind": 0, "failed": 0, "_dp": []})
        x = ref.get((r["layout_sha256"], r["situation"], r["seed"]))
        if x is None or not x.get("success"):
            continue
        g["pairs"] += 1
        if r["status"] != "error" and r["p_h"] is not None and r["p_h"] > FLY_THROUGH \
                and x["p_h"] < FLY_THROUGH:
            through.append({"algorithm": r["algorithm"], "situation": r["situation"],
                            "layout": r["layout"], "seed": r["seed"], "p_h": r["p_h"],
                            "p_h_reference": x["p_h"], "n_radars": r.get("n_radars"),
                            "speed_km_h": r.get("speed_km_h"), "bank_deg": r.get("bank_deg")})
        if not r.get("success"):
            g["failed"] += 1
            continue
        dp = r["p_h"] - x["p_h"]
        ratio = r["distance_km"] / x["distance_km"] if x["distance_km"] > 0 else math.inf
        g["_dp"].append(dp)
        if dp > TOLERANCE:
            g["behind"] += 1
        elif ratio <= 1.0 + LENGTH_SLACK:
            g["matched"] += 1
        else:
            g["longer"] += 1
    gaps = []
    for key in sorted(per):
        g = per[key]
        dp = g.pop("_dp")
        g.update(gap_median=_pct(dp, 50), gap_p90=_pct(dp, 90),
                 gap_max=max(dp) if dp else None,
                 fly_through=sum(1 for f in through if (f["algorithm"], f["situation"]) == key))
        gaps.append(g)
    through.sort(key=lambda f: (f["algorithm"], f["situation"], f["layout"], f["seed"]))
    return {"gaps": gaps if ref else [], "fly_through": through}


def summarize(rows: list[dict], total: int | None = None) -> dict:
    """The whole summary: groups, and the reference comparison when there are reference
    rows. ``total``: the campaign's number of tasks (the rows may be fewer if it stopped)."""
    s = {"tasks": len(rows) if total is None else total, "rows": len(rows),
         "groups": group_summary(rows)}
    if any(r["algorithm"] == REFERENCE for r in rows):
        s["reference"] = reference_summary(rows)
    return s


def _f(v, spec=".3f", width=7) -> str:
    return ("-" if v is None else format(v, spec)).rjust(width)


def _pc(v, width=7) -> str:
    return f"{'-':>{width}}" if v is None else f"{100 * v:>{width - 1}.0f}%"


def format_summary(s: dict) -> str:
    lines = []
    if s["rows"] < s["tasks"]:
        lines.append(f"note: {s['tasks'] - s['rows']} of {s['tasks']} tasks have no result yet "
                     "(run the same command again to finish them)")
    aw = max([9, *(len(g["algorithm"]) for g in s["groups"])])
    lines.append(f"{'algorithm':<{aw}} {'situation':<10} {'family':<7} {'n':>5} {'success':>7} "
                 f"{'P_h med':>7} {'P_h p90':>7} {'P_h<0.5':>7} {'plan med':>8} "
                 f"{'plan p99':>8} {'deadl.':>6} {'error':>5}")
    for g in s["groups"]:
        lines.append(f"{g['algorithm']:<{aw}} {g['situation']:<10} {g['family']:<7} "
                     f"{g['n']:>5} {_pc(g['success'])} {_f(g['p_h_median'])} "
                     f"{_f(g['p_h_p90'])} {_pc(g['p_h_below_0_5'])} "
                     f"{_f(g['plan_s_median'], '.2f', 7)}s {_f(g['plan_s_p99'], '.2f', 7)}s "
                     f"{g['n_deadline']:>6} {g['n_error']:>5}")
    lines.append("success: goal reached, no limit breach; P_h: peak P_Net along the flown "
                 "track; plan: planner time per flight (wall time, machine-dependent)")
    ref = s.get("reference")
    if ref is not None:
        lines.append("")
        lines.append(f"gap to the reference (pairs: layouts where the reference flew a "
                     f"successful route; matched: P_h at most {TOLERANCE:g} above it at no "
                     f"more than {100 * LENGTH_SLACK:.0f} % more length)")
        lines.append(f"{'algorithm':<{aw}} {'situation':<10} {'pairs':>5} {'matched':>7} "
                     f"{'longer':>6} {'behind':>6} {'failed':>6} {'gap med':>7} "
                     f"{'gap p90':>7} {'gap max':>7} {'fly-thru':>8}")
        for g in ref["gaps"]:
            lines.append(f"{g['algorithm']:<{aw}} {g['situation']:<10} {g['pairs']:>5} "
                         f"{g['matched']:>7} {g['longer']:>6} {g['behind']:>6} "
                         f"{g['failed']:>6} {_f(g['gap_median'], '+.3f')} "
                         f"{_f(g['gap_p90'], '+.3f')} {_f(g['gap_max'], '+.3f')} "
                         f"{g['fly_through']:>8}")
        if ref["fly_through"]:
            lines.append(f"flown through the net (P_h > {FLY_THROUGH:g}) where the reference "
                         f"stayed below {FLY_THROUGH:g}:")
            for f in ref["fly_through"]:
                seed = f" seed {f['seed']}" if f["seed"] else ""
                lines.append(f"  {f['algorithm']} {f['situation']}: {f['layout']}{seed} P_h "
                             f"{f['p_h']:.3f}, reference {f['p_h_reference']:.3f} "
                             f"({f['n_radars']} radars, {f['speed_km_h']:.0f} km/h, "
                             f"{f['bank_deg']:g} deg bank)")
        else:
            lines.append(f"no layout flown through the net where the reference stayed below "
                         f"{FLY_THROUGH:g}")
    return "\n".join(lines)
