"""``stealth-onboard evaluate`` and ``plan``: their options, runs and text output."""

from __future__ import annotations

import sys

from .args import budget_ms, out_path, print_json


def _fmt_violations(violations) -> list[str]:
    return [f"  - {v['message']}" for v in violations] or ["  none"]


def print_evaluation_table(ev, out=None, max_rows: int | None = None) -> None:
    out = sys.stdout if out is None else out  # the stdout of now, not of import time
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
    from ..analysis.evaluate import evaluate_points, read_track_csv
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    xyz, heading, roll, t_s = read_track_csv(args.route)
    ev = evaluate_points(scenario, xyz, heading, roll, all_threats=args.all_threats, t_s=t_s)
    if args.json:
        print_json(ev.to_dict())
    else:
        print_evaluation_table(ev)
    return 0


def cmd_plan(args) -> int:
    from ..analysis.evaluate import write_route_csv
    from ..analysis.planned_route import plan_scenario
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out_path(args.out, "--out")
    out_path(args.export, "--export")
    if args.export:
        from ..mission.export import UnknownMissionFormat, mission_format

        try:  # a bad file name fails before any planning
            mission_format(args.export)
        except UnknownMissionFormat as exc:
            print(f"stealth-onboard: error: --export: {exc}", file=sys.stderr)
            return 2
    planner, termination = _plan_planner(args)
    planned = plan_scenario(scenario, args.algorithm, all_threats=args.all_threats,
                            planner=planner, termination=termination)
    result, ev = planned.result, planned.evaluation
    if args.out:
        write_route_csv(args.out, ev.xyz_km, ev.course_rad, ev.roll_rad)
    exported = None
    if args.export:
        from ..mission.export import export_mission

        threats = scenario.threats if args.all_threats else None
        exported = export_mission(args.export, result.waypoints_km, scenario, threats=threats)
    if args.json:
        print_json(planned.to_dict())
    else:
        print(f"{planned.algorithm}: {result.status.value} in {planned.runtime_s * 1000:.1f} "
              f"ms, {len(result.waypoints_km)} waypoints, cost {result.cost:.2f}")
        print(_refined_line(planned, args))
        if planned.rescue is not None:
            print(_rescue_line(planned.rescue))
        for i, p in enumerate(result.waypoints_km):
            print(f"  wp {i:>2}: ({p[0]:7.3f}, {p[1]:7.3f}, {p[2]:6.3f}) km")
        print_evaluation_table(ev, max_rows=0)
        note = _popup_note(scenario, ev, args)
        if note:
            print(note)
        if args.out:
            print(f"track written to {args.out} ({len(ev.t_s)} points every <= 0.1 km)")
        if exported is not None:
            print(f"mission written to {args.export}")
    return 0 if result.complete else 1


def _popup_note(scenario, ev, args) -> str | None:
    """What the printed P_h means when the scenario has pop-ups the plan did not know: the
    evaluation turns each one on from its trigger along the route (the route flown on without
    replanning), so the peak against the known threats alone is printed beside it."""
    import math

    pops = [th for th in scenario.threats if th.popup]
    if args.all_threats or not pops:
        return None
    met = [th.id for th, t in zip(scenario.threats, ev.trigger_s, strict=True)
           if th.popup and math.isfinite(t)]
    if not met:
        return (f"note: the pop-ups ({', '.join(th.id for th in pops)}) do not trigger along "
                "this route; P_h is against the known threats")
    # the same samples and attitudes, with the pop-ups off (an inactive radar neither detects
    # nor counts in eq. 9's M): the track as the plan saw it
    known = scenario.net.p_net(ev.xyz_km, ev.course_rad, ev.roll_rad,
                               active=~scenario.popup_mask)
    return (f"note: P_h counts the pop-ups {', '.join(met)} from their triggers along this "
            f"route, which the plan did not know (the route flown on without replanning); "
            f"against the known threats only P_h is {float(known.max()):.4f} (--all-threats plans "
            "with every pop-up known)")


def _plan_planner(args):
    """The planner and termination of ``plan``: the named search wrapped in route refinement
    as the daemon builds it (config.refined_planner, the default ``planner.refine``) unless
    --no-refine; with --budget-ms the daemon worker's deadline, ``cycle.deadline_fraction``
    of the budget (the search gets ``plan_share`` of it, the refinement the rest)."""
    from ..daemon.config import CycleConfig, refined_planner
    from ..planning.registry import make_planner
    from ..planning.termination import Deadline

    planner = make_planner(args.algorithm)
    if not args.no_refine:
        planner = refined_planner(planner)
    termination = None
    if args.budget_ms is not None:
        termination = Deadline(CycleConfig().deadline_fraction * args.budget_ms / 1000.0)
    return planner, termination


def _rescue_line(info: dict) -> str:
    """``rescue: ...``: the improved A*'s rescue search, when the trials' route was flown
    through the net."""
    head = (f"rescue: the trials' best route is flown at {info['before']:.3f}, above "
            f"{info['level']:g}; ")
    if info["status"] == "SKIPPED":
        return head + "the rescue search was not started: the budget left too little"
    found = ("no route" if info["flown_peak"] is None
             else f"a route flown at {info['flown_peak']:.3f}")
    return (head + f"the rescue search ended {info['status'].lower()} after "
            f"{info['expansions']} states in {info['elapsed_s'] * 1000:.0f} ms with {found}, "
            f"{'taken' if info['taken'] else 'not taken'}")


def _refined_line(planned, args) -> str:
    """``refined: yes (search X ms, refinement Y ms ...)`` or why not."""
    info = planned.refinement
    if args.no_refine:
        return "refined: no (--no-refine: the search's route)"
    if info is None:
        return (f"refined: no (the search ended {planned.result.status.value}: no complete "
                "route to refine)")
    what = ("the search's route kept: refinement found none better" if info["kept_input"]
            else f"priced peak P_net {info['peak_before']:.3f} -> {info['peak_after']:.3f} "
            f"(pop-up margin {info['popup_margin']:g}), cost "
            f"{info['cost_before']:.2f} -> {info['cost_after']:.2f}")
    return (f"refined: yes (search {info['search_s'] * 1000:.0f} ms, refinement "
            f"{info['elapsed_s'] * 1000:.0f} ms; {what})")


def register_evaluate(sub) -> None:
    e = sub.add_parser("evaluate", help="detection figures of a route CSV (eq. 1-12)",
                       description="Evaluate each row of a route CSV (x_km,y_km,z_km and "
                       "optionally heading_deg,roll_deg,t_s), or of a replay's "
                       "flown-track.csv, against a scenario's radar net. Breaches of the "
                       "limits or the region are reported as violations, not refused.")
    e.add_argument("scenario", help="scenario YAML file")
    e.add_argument("route", help="route CSV: x_km,y_km,z_km[,heading_deg,roll_deg,t_s], or "
                   "a replay's flown-track.csv")
    e.add_argument("--all-threats", action="store_true",
                   help="every pop-up active from the start (default: from its trigger on)")
    e.add_argument("--json", action="store_true", help="one JSON object on stdout")
    e.set_defaults(func=cmd_evaluate)


def register_plan(sub) -> None:
    from ..planning.registry import ALGORITHMS, DEFAULT_ALGORITHM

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
    pl.add_argument("--no-refine", action="store_true",
                    help="the bare search's route (default: refined as the daemon refines "
                    "every route, docs/planners.md 'Route refinement')")
    pl.add_argument("--budget-ms", type=budget_ms, metavar="MS",
                    help="plan within one daemon cycle's budget (the search and refinement "
                    "stop at cycle.deadline_fraction of MS, as in the daemon); default: no "
                    "limit, the search to its end, then refinement until it converges")
    pl.add_argument("--json", action="store_true", help="one JSON object on stdout")
    pl.set_defaults(func=cmd_plan)
