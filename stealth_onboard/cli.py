"""Command line: argument parsing, logging set-up and exit codes -- nothing else.

Exit codes: 0 success, 2 bad input (a file, field or option at fault: the message names it),
1 the job ran but failed (for example a replay whose vehicle never reached the goal).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

from .validation import FieldError

log = logging.getLogger("stealth_onboard")


def _print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=None, separators=(",", ":"), allow_nan=False)
    sys.stdout.write("\n")


def _fmt_violations(violations) -> list[str]:
    return [f"  - {v['message']}" for v in violations] or ["  none"]


def print_evaluation_table(ev, out=sys.stdout, max_rows: int | None = None) -> None:
    d = ev.to_dict()
    sc = ev.scenario
    print(f"scenario {sc.name}: {len(sc.threats)} radars, RCS {d['rcs']['model']}, "
          f"s = {sc.scans} scans, K0 rule {d['fusion']['k0']}", file=out)
    print(f"{'#':>4} {'x_km':>8} {'y_km':>8} {'z_km':>6} {'t_s':>8} {'hdg':>7} {'pitch':>6} "
          f"{'roll':>6} {'M':>3} {'K0':>3} {'P_net':>7}", file=out)
    rows = d["points"]
    shown = rows if max_rows is None or len(rows) <= max_rows else rows[:max_rows]
    for i, p in enumerate(shown):
        m = sum(r["active"] for r in p["radars"])
        print(f"{i:>4} {p['x_km']:>8.3f} {p['y_km']:>8.3f} {p['z_km']:>6.3f} {p['t_s']:>8.1f} "
              f"{p['heading_deg']:>7.1f} {p['pitch_deg']:>6.1f} {p['roll_deg']:>6.1f} "
              f"{m:>3} {p['k0']:>3} {p['p_net']:>7.4f}", file=out)
    if len(shown) < len(rows):
        print(f"  ... {len(rows) - len(shown)} more points (use --json for all)", file=out)
    s = d["summary"]
    print(f"distance {s['distance_km']:.3f} km, P_h {s['p_h']:.4f} (peak P_net), "
          f"mean P_net {s['mean_p_net']:.4f}, {s['time_above_0_4_s']:.1f} s above 0.4", file=out)
    print("violations:", file=out)
    for line in _fmt_violations(s["violations"]):
        print(line, file=out)


def cmd_evaluate(args) -> int:
    from .evaluate import evaluate_points, read_route_csv
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    xyz, heading, roll = read_route_csv(args.route)
    ev = evaluate_points(scenario, xyz, heading, roll, all_threats=args.all_threats)
    if args.json:
        _print_json(ev.to_dict())
    else:
        print_evaluation_table(ev)
    return 0


def cmd_plan(args) -> int:
    from .evaluate import write_route_csv
    from .planning.runner import plan_scenario
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.export:
        from .mission.export import UnknownMissionFormat, mission_format

        try:  # a bad file name fails before any planning
            mission_format(args.export)
        except UnknownMissionFormat as exc:
            print(f"stealth-onboard: error: --export: {exc}", file=sys.stderr)
            return 2
    planned = plan_scenario(scenario, args.algorithm, all_threats=args.all_threats)
    result, ev = planned.result, planned.evaluation
    if args.out:
        write_route_csv(args.out, ev.xyz_km, ev.course_rad, ev.roll_rad)
    exported = None
    if args.export:
        from .mission.export import export_mission

        threats = scenario.threats if args.all_threats else None
        exported = export_mission(args.export, result.waypoints_km, scenario, threats=threats)
    if args.json:
        _print_json(planned.to_dict())
    else:
        print(f"{result.algorithm}: {result.status.value} in {planned.runtime_s * 1000:.1f} ms, "
              f"{len(result.waypoints_km)} waypoints, cost {result.cost:.2f}")
        for i, p in enumerate(result.waypoints_km):
            print(f"  wp {i:>2}: ({p[0]:7.3f}, {p[1]:7.3f}, {p[2]:6.3f}) km")
        print_evaluation_table(ev, max_rows=0)
        if args.out:
            print(f"track written to {args.out} ({len(ev.t_s)} points every <= 0.1 km)")
        if exported is not None:
            print(f"mission written to {args.export}")
    return 0 if result.complete else 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stealth-onboard",
        description="Real-time penetration path replanning for a stealth fixed-wing UAV.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    e = sub.add_parser("evaluate", help="detection figures of a route CSV (eq. 1-12)",
                       description="Evaluate each row of a route CSV (x_km,y_km,z_km and "
                       "optionally heading_deg,roll_deg) against a scenario's radar net.")
    e.add_argument("scenario", help="scenario YAML file")
    e.add_argument("route", help="route CSV: x_km,y_km,z_km[,heading_deg,roll_deg]")
    e.add_argument("--all-threats", action="store_true",
                   help="every pop-up active from the start (default: from its trigger on)")
    e.add_argument("--json", action="store_true", help="one JSON object on stdout")
    e.set_defaults(func=cmd_evaluate)

    from .planning.registry import ALGORITHMS, DEFAULT_ALGORITHM

    pl = sub.add_parser("plan", help="plan a route through a scenario and evaluate it",
                        description="Plan from the scenario's start to its goal against the "
                        "threats known at the start, then evaluate the flown track (sampled "
                        "every 0.1 km) as evaluate does.")
    pl.add_argument("scenario", help="scenario YAML file")
    pl.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM)
    pl.add_argument("--all-threats", action="store_true",
                    help="plan and evaluate as if every pop-up were known from the start")
    pl.add_argument("--out", metavar="ROUTE.csv",
                    help="write the evaluated track (x,y,z,heading,roll every <= 0.1 km)")
    pl.add_argument("--export", metavar="FILE",
                    help="write the mission for a ground station: .plan (QGroundControl) or "
                    ".waypoints (QGC WPL 110)")
    pl.add_argument("--json", action="store_true", help="one JSON object on stdout")
    pl.set_defaults(func=cmd_plan)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return p


def _register_compare(sub) -> None:
    from .compare import register_compare

    register_compare(sub)


_EXTRA_COMMANDS: list = [_register_compare]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except FieldError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
