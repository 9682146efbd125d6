"""``stealth-onboard layouts`` and ``calibrate``: generated threat layouts, and this
machine's planning work rate measured on them."""

from __future__ import annotations

import json
import sys


def cmd_layouts(args) -> int:
    from ..layouts import LayoutError, generate, write_layouts

    try:
        scenarios = generate(args.family, args.count, args.seed)
    except LayoutError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    try:
        paths = write_layouts(args.out, scenarios,
                              header=f"stealth-onboard layouts --family {args.family} "
                              f"--count {args.count} --seed {args.seed}")
    except OSError as exc:
        print(f"stealth-onboard: error: --out {args.out}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    print(f"{len(paths)} {args.family} layouts (seed {args.seed}) written to {args.out}")
    return 0


def register_layouts(sub) -> None:
    from ..layouts import FAMILIES

    r = sub.add_parser("layouts", help="write random threat layouts as scenario files",
                       description="Generate scenario files of one layout family "
                       "(docs/scenarios.md, 'Generated layouts'); the same seed gives the "
                       "same files.")
    r.add_argument("--family", required=True, choices=FAMILIES)
    r.add_argument("--count", type=int, default=10, help="number of layouts (default 10)")
    r.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    r.add_argument("--out", required=True, metavar="DIR", help="directory for the YAML files")
    r.set_defaults(func=cmd_layouts)


def cmd_calibrate(args) -> int:
    from ..calibrate import calibrate
    from ..layouts import LayoutError

    try:
        cal = calibrate(args.family, args.layouts, args.seed, args.budget_ms)
    except LayoutError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    d = cal.to_dict()
    if args.json:
        print(json.dumps(d))
        return 0
    print(f"work units per ms of planning on this machine: {d['work_units_per_ms']:.0f} "
          f"(median of {d['calls']} planning calls on {d['layouts']} {d['family']} layouts, "
          f"seed {d['seed']}, {d['budget_ms']:g} ms each)")
    print(f"  spread: p10 {d['p10']:.0f}, p90 {d['p90']:.0f} ({d['spread_pct']:.0f} % of the "
          f"median), min {d['min']:.0f}, max {d['max']:.0f}")
    print(f"  a budget of B ms on this machine: cycle.budget_work: B x "
          f"{d['work_units_per_ms']:.0f}, cycle.work_units_per_ms: "
          f"{d['work_units_per_ms']:.0f}")
    return 0


def register_calibrate(sub) -> None:
    from ..layouts import FAMILIES

    r = sub.add_parser("calibrate", help="planning work units per millisecond on this machine",
                       description="Plan generated layouts with the daemon's default planner "
                       "and print how many work units (P_Net point-radar pairs, what "
                       "cycle.budget_work counts) this machine does per ms of planning: the "
                       "median and spread over the planning calls (docs/configuration.md).")
    r.add_argument("--family", choices=FAMILIES, default="paper")
    r.add_argument("--layouts", type=int, default=4, help="layouts planned (default 4)")
    r.add_argument("--seed", type=int, default=1, help="layouts' seed (default 1)")
    r.add_argument("--budget-ms", type=float, default=140.0,
                   help="deadline of each planning call (default 140: the daemon's 0.7 x 200)")
    r.add_argument("--json", action="store_true", help="one JSON object on stdout")
    r.set_defaults(func=cmd_calibrate)
